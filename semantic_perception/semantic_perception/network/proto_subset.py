"""Message classes from a small ``.proto`` file, built at run time with the protobuf package.

The project ships ``caffe_subset.proto`` (the part of Caffe's schema needed to read weights) and
turns it into real protobuf message classes here, so reading a ``.caffemodel`` uses protobuf's
own parser (the C ``upb`` implementation) without a ``protoc`` build step or generated code.

Only the proto2 constructs that file uses are understood: ``syntax``, ``package``, top-level and
nested ``message`` and ``enum`` declarations, ``optional``/``repeated`` scalar, enum and message
fields, and the ``[default = ...]`` / ``[packed = ...]`` options. Anything else is an error that
names the line.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from functools import lru_cache
from importlib import resources
from types import SimpleNamespace

from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

_FDP = descriptor_pb2.FieldDescriptorProto
_SCALARS = {
    'double': _FDP.TYPE_DOUBLE, 'float': _FDP.TYPE_FLOAT, 'int64': _FDP.TYPE_INT64,
    'uint64': _FDP.TYPE_UINT64, 'int32': _FDP.TYPE_INT32, 'uint32': _FDP.TYPE_UINT32,
    'bool': _FDP.TYPE_BOOL, 'string': _FDP.TYPE_STRING, 'bytes': _FDP.TYPE_BYTES,
    'sint32': _FDP.TYPE_SINT32, 'sint64': _FDP.TYPE_SINT64, 'fixed32': _FDP.TYPE_FIXED32,
    'fixed64': _FDP.TYPE_FIXED64,
}
_LABELS = {'optional': _FDP.LABEL_OPTIONAL, 'repeated': _FDP.LABEL_REPEATED,
           'required': _FDP.LABEL_REQUIRED}
_TOKEN = re.compile(r'\s*(?:(?P<comment>//[^\n]*)|(?P<string>"(?:[^"\\]|\\.)*"|\'[^\']*\')|'
                    r'(?P<word>[A-Za-z_][A-Za-z0-9_.]*)|(?P<number>[-+]?[0-9][0-9.eE+-]*)|'
                    r'(?P<symbol>[{}=;\[\],]))')


class ProtoSyntaxError(ValueError):
    """The ``.proto`` text uses something this subset reader does not understand."""


@dataclass
class _Field:
    label: str
    type_name: str
    name: str
    number: int
    options: dict[str, str]
    line: int


@dataclass
class _Message:
    name: str
    fields: list[_Field] = field(default_factory=list)
    messages: list[_Message] = field(default_factory=list)
    enums: list[tuple[str, list[tuple[str, int]]]] = field(default_factory=list)


def _tokens(text: str) -> list[tuple[str, int]]:
    out: list[tuple[str, int]] = []
    pos, line = 0, 1
    while pos < len(text):
        if text[pos:].strip() == '':
            break
        m = _TOKEN.match(text, pos)
        if not m or m.end() == pos:
            raise ProtoSyntaxError(f'line {line}: unexpected text {text[pos:pos + 20]!r}')
        line += text.count('\n', pos, m.start(m.lastgroup))
        if m.lastgroup != 'comment':
            out.append((m.group(m.lastgroup), line))
        line += text.count('\n', m.start(m.lastgroup), m.end())
        pos = m.end()
    return out


class _Parser:
    def __init__(self, text: str):
        self.toks = _tokens(text)
        self.i = 0

    def peek(self) -> str | None:
        return self.toks[self.i][0] if self.i < len(self.toks) else None

    def line(self) -> int:
        return self.toks[min(self.i, len(self.toks) - 1)][1] if self.toks else 0

    def take(self, expected: str | None = None) -> str:
        if self.i >= len(self.toks):
            raise ProtoSyntaxError(f'unexpected end of file (expected {expected or "more"})')
        tok = self.toks[self.i][0]
        if expected is not None and tok != expected:
            raise ProtoSyntaxError(f'line {self.line()}: expected {expected!r}, got {tok!r}')
        self.i += 1
        return tok

    def parse_file(self) -> tuple[str, list[_Message], list]:
        package, messages, enums = '', [], []
        while self.peek() is not None:
            word = self.take()
            if word == 'syntax':
                self.take('=')
                syntax = self.take().strip('"\'')
                if syntax != 'proto2':
                    raise ProtoSyntaxError(f'only proto2 is supported, got {syntax!r}')
                self.take(';')
            elif word == 'package':
                package = self.take()
                self.take(';')
            elif word == 'message':
                messages.append(self.parse_message())
            elif word == 'enum':
                enums.append(self.parse_enum())
            else:
                raise ProtoSyntaxError(f'line {self.line()}: unsupported statement {word!r}')
        return package, messages, enums

    def parse_enum(self) -> tuple[str, list[tuple[str, int]]]:
        name = self.take()
        self.take('{')
        values = []
        while self.peek() != '}':
            value_name = self.take()
            self.take('=')
            values.append((value_name, int(self.take())))
            self.take(';')
        self.take('}')
        return name, values

    def parse_message(self) -> _Message:
        msg = _Message(self.take())
        self.take('{')
        while self.peek() != '}':
            word = self.take()
            if word == 'message':
                msg.messages.append(self.parse_message())
            elif word == 'enum':
                msg.enums.append(self.parse_enum())
            elif word in _LABELS:
                line = self.line()
                type_name, name = self.take(), self.take()
                self.take('=')
                number = int(self.take())
                options: dict[str, str] = {}
                if self.peek() == '[':
                    self.take('[')
                    while True:
                        key = self.take()
                        self.take('=')
                        options[key] = self.take()
                        if self.peek() == ',':
                            self.take(',')
                            continue
                        break
                    self.take(']')
                self.take(';')
                msg.fields.append(_Field(word, type_name, name, number, options, line))
            else:
                raise ProtoSyntaxError(f'line {self.line()}: unsupported field syntax {word!r}')
        self.take('}')
        return msg


def _collect_names(package: str, messages: list[_Message], enums: list) -> dict[str, str]:
    """Fully qualified name -> 'message' | 'enum' for every declared type."""
    kinds: dict[str, str] = {}
    for name, _ in enums:
        kinds[f'{package}.{name}'] = 'enum'

    def visit(msg: _Message, scope: str) -> None:
        full = f'{scope}.{msg.name}'
        kinds[full] = 'message'
        for enum_name, _ in msg.enums:
            kinds[f'{full}.{enum_name}'] = 'enum'
        for nested in msg.messages:
            visit(nested, full)

    for msg in messages:
        visit(msg, package)
    return kinds


def _resolve(type_name: str, scope: str, kinds: dict[str, str], line: int) -> tuple[str, str]:
    """Protobuf scoping: search the innermost enclosing scope first."""
    parts = scope.split('.')
    for depth in range(len(parts), 0, -1):
        candidate = '.'.join(parts[:depth] + [type_name])
        if candidate in kinds:
            return candidate, kinds[candidate]
    raise ProtoSyntaxError(f'line {line}: unknown type {type_name!r}')


def _build_message(msg: _Message, scope: str, kinds: dict[str, str], packed: bool | None
                   ) -> descriptor_pb2.DescriptorProto:
    full = f'{scope}.{msg.name}'
    proto = descriptor_pb2.DescriptorProto(name=msg.name)
    for enum_name, values in msg.enums:
        enum = proto.enum_type.add(name=enum_name)
        for value_name, number in values:
            enum.value.add(name=value_name, number=number)
    for nested in msg.messages:
        proto.nested_type.append(_build_message(nested, full, kinds, packed))
    for f in msg.fields:
        fp = proto.field.add(name=f.name, number=f.number, label=_LABELS[f.label])
        if f.type_name in _SCALARS:
            fp.type = _SCALARS[f.type_name]
        else:
            resolved, kind = _resolve(f.type_name, full, kinds, f.line)
            fp.type = _FDP.TYPE_ENUM if kind == 'enum' else _FDP.TYPE_MESSAGE
            fp.type_name = '.' + resolved
        for key, value in f.options.items():
            if key == 'default':
                fp.default_value = value.strip('"\'') if fp.type == _FDP.TYPE_STRING else value
            elif key == 'packed':
                fp.options.packed = value == 'true'
            else:
                raise ProtoSyntaxError(f'line {f.line}: unsupported option {key!r}')
        if packed is not None and f.options.get('packed') is not None:
            fp.options.packed = packed
    return proto


def build_messages(text: str, filename: str = 'subset.proto',
                   packed: bool | None = None) -> SimpleNamespace:
    """Message classes of every top-level message in ``text``, as attributes by name.

    ``packed`` overrides the declared ``[packed = ...]`` options (True/False) -- both encodings
    are valid on the wire and every reader must accept both; writers pick one.
    """
    package, messages, enums = _Parser(text).parse_file()
    kinds = _collect_names(package, messages, enums)
    file_proto = descriptor_pb2.FileDescriptorProto(name=filename, package=package,
                                                    syntax='proto2')
    for enum_name, values in enums:
        enum = file_proto.enum_type.add(name=enum_name)
        for value_name, number in values:
            enum.value.add(name=value_name, number=number)
    for msg in messages:
        file_proto.message_type.append(_build_message(msg, package, kinds, packed))
    pool = descriptor_pool.DescriptorPool()
    pool.Add(file_proto)
    classes = {msg.name: message_factory.GetMessageClass(
        pool.FindMessageTypeByName(f'{package}.{msg.name}')) for msg in messages}
    return SimpleNamespace(**classes)


@lru_cache(maxsize=2)
def caffe_messages(packed: bool | None = None) -> SimpleNamespace:
    """Caffe message classes (``NetParameter``, ``BlobProto``, ...) from ``caffe_subset.proto``."""
    text = (resources.files('semantic_perception.network') / 'caffe_subset.proto').read_text(
        encoding='utf-8')
    return build_messages(text, 'semantic_perception/caffe_subset.proto', packed)
