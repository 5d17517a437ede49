"""Typed, validated configuration: YAML loading, a checked view on mappings, config lookup.

Every configuration file of the project is read once through :class:`ConfigNode`, which turns
the raw YAML into plain Python values and fails with a :class:`ConfigError` that names the
file, the key (as a dotted path such as ``domains.office.classes.kitchen.colour``) and what is
wrong. Typos are errors too: :meth:`ConfigNode.reject_unknown` refuses keys nobody reads.

:func:`find_config` locates a shipped file (``places.yaml``, ...) in, in order: the directory
named by ``$SEMANTIC_NAV_CONFIG_DIR``, the ``config/`` folder of a source checkout, and the
``share/<package>/config`` directory of an ament (colcon) or pip install.
"""

from __future__ import annotations

import math
import os
import re
import sys
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any

import yaml

CONFIG_DIR_ENV = 'SEMANTIC_NAV_CONFIG_DIR'
PROJECT_PACKAGES = ('semantic_perception', 'semantic_nav', 'object_boost')

_REQUIRED = object()


class ConfigError(ValueError):
    """A configuration value is missing, malformed or out of range."""

    def __init__(self, source: str | os.PathLike, key: str, problem: str):
        self.source = str(source)
        self.key = key
        self.problem = problem
        where = f'{self.source}: {key}' if key else self.source
        super().__init__(f'{where}: {problem}')


# libyaml's scanner and parser (PyYAML's C extension, in every PyYAML wheel) read a config
# much faster than the pure-Python ones; the constructors, and so the safety, are the same
_SafeBase = getattr(yaml, 'CSafeLoader', yaml.SafeLoader)


class _StrictLoader(_SafeBase):
    """SafeLoader (libyaml's when PyYAML has it) that refuses duplicate mapping keys (PyYAML
    silently keeps the last one)."""


def _construct_mapping(loader: _StrictLoader, node: yaml.MappingNode, deep: bool = False):
    loader.flatten_mapping(node)
    mapping = {}
    for key_node, value_node in node.value:
        key = loader.construct_object(key_node, deep=deep)
        try:
            hash(key)
        except TypeError as exc:
            raise yaml.constructor.ConstructorError(
                'while constructing a mapping', node.start_mark,
                'found an unhashable key', key_node.start_mark) from exc
        if key in mapping:
            raise yaml.constructor.ConstructorError(
                'while constructing a mapping', node.start_mark,
                f'found duplicate key {key!r}', key_node.start_mark)
        mapping[key] = loader.construct_object(value_node, deep=deep)
    return mapping


_StrictLoader.add_constructor(
    yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)


def parse_yaml(text: str, source: str | os.PathLike = '<string>') -> Any:
    """Parse YAML text safely; duplicate keys and syntax errors raise :class:`ConfigError`."""
    try:
        return yaml.load(text, Loader=_StrictLoader)
    except yaml.YAMLError as exc:
        mark = getattr(exc, 'problem_mark', None)
        where = f'line {mark.line + 1}, column {mark.column + 1}' if mark else 'unknown position'
        problem = getattr(exc, 'problem', None) or str(exc)
        raise ConfigError(source, '', f'invalid YAML at {where}: {problem}') from exc


def load_yaml(path: str | os.PathLike) -> Any:
    """Read and parse one YAML file; any failure raises :class:`ConfigError` naming the file."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except FileNotFoundError as exc:
        raise ConfigError(path, '', 'file not found') from exc
    except OSError as exc:
        raise ConfigError(path, '', f'cannot read file: {exc.strerror or exc}') from exc
    try:
        text = raw.decode('utf-8')
    except UnicodeDecodeError as exc:
        raise ConfigError(path, '', f'not UTF-8 text (byte {exc.start})') from exc
    return parse_yaml(text, path)


def load_config_file(path: str | os.PathLike) -> ConfigNode:
    """Load a YAML file whose top level must be a mapping and wrap it in a :class:`ConfigNode`."""
    data = load_yaml(path)
    if data is None:
        raise ConfigError(path, '', 'file is empty')
    return ConfigNode(data, str(path)).require_mapping()


def _type_name(value: Any) -> str:
    if value is None:
        return 'null'
    return {bool: 'boolean', int: 'integer', float: 'number', str: 'string',
            list: 'list', dict: 'mapping'}.get(type(value), type(value).__name__)


class ConfigNode:
    """A read-only view on one YAML value that knows its file and key path.

    The ``get_*`` accessors read a child of a mapping, check its type and range and return a
    plain Python value; ``default`` makes a key optional. Every failure is a
    :class:`ConfigError` with the full key path.
    """

    def __init__(self, value: Any, source: str, path: str = ''):
        self.value = value
        self.source = source
        self.path = path

    # -- structure --------------------------------------------------------------------------
    def error(self, problem: str, key: str | None = None) -> ConfigError:
        """Build the error for this node, or for its child ``key``."""
        return ConfigError(self.source, self._child_path(key) if key is not None else self.path,
                           problem)

    def _child_path(self, key: str | int) -> str:
        if isinstance(key, int):
            return f'{self.path}[{key}]'
        return f'{self.path}.{key}' if self.path else str(key)

    def require_mapping(self) -> ConfigNode:
        if not isinstance(self.value, dict):
            where = self.path or 'top level'
            raise ConfigError(self.source, self.path,
                              f'expected a mapping at {where}, got {_type_name(self.value)}')
        for key in self.value:
            if not isinstance(key, str):
                raise self.error(f'keys must be strings, got {_type_name(key)} {key!r}')
        return self

    def has(self, key: str) -> bool:
        return isinstance(self.value, dict) and key in self.value

    def keys(self) -> list[str]:
        self.require_mapping()
        return list(self.value)

    def child(self, key: str, required: bool = True) -> ConfigNode | None:
        """The child ``key`` of this mapping (``None`` if absent and not required)."""
        self.require_mapping()
        if key not in self.value:
            if required:
                raise self.error('required key is missing', key)
            return None
        return ConfigNode(self.value[key], self.source, self._child_path(key))

    def mapping(self, key: str, required: bool = True) -> ConfigNode | None:
        node = self.child(key, required)
        return node.require_mapping() if node is not None else None

    def items(self) -> Iterator[tuple[str, ConfigNode]]:
        """Iterate ``(key, child)`` pairs of this mapping in file order."""
        self.require_mapping()
        for key, value in self.value.items():
            yield key, ConfigNode(value, self.source, self._child_path(key))

    def elements(self) -> list[ConfigNode]:
        """The elements of this list as nodes."""
        if not isinstance(self.value, list):
            raise self.error(f'expected a list, got {_type_name(self.value)}')
        return [ConfigNode(v, self.source, self._child_path(i)) for i, v in enumerate(self.value)]

    def reject_unknown(self, allowed: Iterable[str]) -> None:
        """Fail on keys this reader does not understand (most often typos)."""
        allowed = list(allowed)
        for key in self.keys():
            if key not in allowed:
                raise self.error(f'unknown key (allowed: {", ".join(allowed)})', key)

    # -- scalars ----------------------------------------------------------------------------
    def _raw(self, key: str, default: Any) -> tuple[bool, Any]:
        self.require_mapping()
        if key not in self.value or (self.value[key] is None and default is not _REQUIRED):
            if default is _REQUIRED:
                raise self.error('required key is missing', key)
            return False, default
        return True, self.value[key]

    def get_str(self, key: str, default: Any = _REQUIRED, choices: Sequence[str] | None = None,
                pattern: str | None = None) -> str:
        present, value = self._raw(key, default)
        if not present:
            return value
        if not isinstance(value, str):
            raise self.error(f'expected a string, got {_type_name(value)} {value!r}', key)
        if choices is not None and value not in choices:
            raise self.error(f'{value!r} is not one of: {", ".join(choices)}', key)
        if pattern is not None and not re.fullmatch(pattern, value):
            raise self.error(f'{value!r} does not match the pattern {pattern}', key)
        return value

    def get_bool(self, key: str, default: Any = _REQUIRED) -> bool:
        present, value = self._raw(key, default)
        if present and not isinstance(value, bool):
            raise self.error(f'expected true or false, got {_type_name(value)} {value!r}', key)
        return value

    def get_float(self, key: str, default: Any = _REQUIRED, min: float | None = None,
                  max: float | None = None, min_inclusive: bool = True,
                  max_inclusive: bool = True) -> float:
        present, value = self._raw(key, default)
        if not present:
            return value
        return self._check_number(value, key, float, min, max, min_inclusive, max_inclusive)

    def get_int(self, key: str, default: Any = _REQUIRED, min: int | None = None,
                max: int | None = None) -> int:
        present, value = self._raw(key, default)
        if not present:
            return value
        return self._check_number(value, key, int, min, max, True, True)

    def _check_number(self, value, key, kind, lo, hi, lo_incl, hi_incl):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.error(f'expected a number, got {_type_name(value)} {value!r}', key)
        if kind is int and not isinstance(value, int):
            raise self.error(f'expected an integer, got {value!r}', key)
        if not math.isfinite(value):
            raise self.error(f'expected a finite number, got {value!r}', key)
        below = lo is not None and (value < lo if lo_incl else value <= lo)
        above = hi is not None and (value > hi if hi_incl else value >= hi)
        if below or above:
            raise self.error(f'{value!r} is out of range {_range_text(lo, hi, lo_incl, hi_incl)}',
                             key)
        return kind(value)

    def get_str_list(self, key: str, default: Any = _REQUIRED, allow_empty: bool = True,
                     unique: bool = True) -> list[str]:
        present, value = self._raw(key, default)
        if not present:
            return list(value)
        if not isinstance(value, list):
            raise self.error(f'expected a list of strings, got {_type_name(value)}', key)
        for i, item in enumerate(value):
            if not isinstance(item, str):
                raise self.error(f'element {i}: expected a string, got {_type_name(item)}', key)
        if not allow_empty and not value:
            raise self.error('the list must not be empty', key)
        if unique and len(set(value)) != len(value):
            dup = sorted({v for v in value if value.count(v) > 1})
            raise self.error(f'duplicate entries: {", ".join(dup)}', key)
        return list(value)

    def get_float_list(self, key: str, default: Any = _REQUIRED, length: int | None = None,
                       min: float | None = None, max: float | None = None) -> list[float]:
        present, value = self._raw(key, default)
        if not present:
            return list(value)
        if not isinstance(value, list):
            raise self.error(f'expected a list of numbers, got {_type_name(value)}', key)
        if length is not None and len(value) != length:
            raise self.error(f'expected {length} numbers, got {len(value)}', key)
        out = []
        for item in value:
            if isinstance(item, bool) or not isinstance(item, (int, float)) \
                    or not math.isfinite(item):
                raise self.error(f'expected finite numbers, got {item!r} in {value!r}', key)
            if (min is not None and item < min) or (max is not None and item > max):
                raise self.error(f'{item!r} in {value!r} is out of range '
                                 f'{_range_text(min, max, True, True)}', key)
            out.append(float(item))
        return out


def _range_text(lo, hi, lo_incl, hi_incl) -> str:
    left = ('[' if lo_incl else '(') + ('-inf' if lo is None else f'{lo:g}')
    right = ('inf' if hi is None else f'{hi:g}') + (']' if hi_incl else ')')
    return f'{left}, {right}'


# -- locating shipped configuration ---------------------------------------------------------

def source_tree_config_dir() -> Path | None:
    """``<checkout>/config`` when this module is imported from a source checkout, else None."""
    root = Path(__file__).resolve().parents[3]
    config = root / 'config'
    marker = root / 'semantic_perception' / 'package.xml'
    if (config / 'places.yaml').is_file() and marker.is_file():
        return config
    return None


def _ament_share_config_dirs() -> list[Path]:
    """``share/<pkg>/config`` of every project package found in an ament prefix."""
    dirs: list[Path] = []
    try:  # the ament index is the ROS way; it needs AMENT_PREFIX_PATH (set by a colcon setup)
        from ament_index_python.packages import (
            PackageNotFoundError,
            get_package_share_directory,
        )
    except ImportError:
        get_package_share_directory = None
    for package in PROJECT_PACKAGES:
        if get_package_share_directory is not None and os.environ.get('AMENT_PREFIX_PATH'):
            try:
                dirs.append(Path(get_package_share_directory(package)) / 'config')
                continue
            except (PackageNotFoundError, OSError, ValueError):
                pass
        # A pip (non-editable) install into a venv puts the same tree under sys.prefix.
        marker = Path(sys.prefix) / 'share' / 'ament_index' / 'resource_index' / 'packages'
        if (marker / package).is_file():
            dirs.append(Path(sys.prefix) / 'share' / package / 'config')
    return dirs


def config_search_dirs() -> list[Path]:
    """Directories searched by :func:`find_config`, in order."""
    dirs: list[Path] = []
    env = os.environ.get(CONFIG_DIR_ENV)
    if env:
        dirs.append(Path(env))
    src = source_tree_config_dir()
    if src is not None:
        dirs.append(src)
    dirs.extend(_ament_share_config_dirs())
    unique: list[Path] = []
    for d in dirs:
        if d not in unique:
            unique.append(d)
    return unique


def find_config(name: str) -> Path:
    """Path of the shipped configuration file ``name`` (e.g. ``'places.yaml'``).

    Raises FileNotFoundError that lists every directory searched.
    """
    searched = config_search_dirs()
    for directory in searched:
        candidate = directory / name
        if candidate.is_file():
            return candidate
    listing = ', '.join(str(d) for d in searched) or '(none)'
    raise FileNotFoundError(
        f'configuration file {name!r} not found; searched: {listing}. Set ${CONFIG_DIR_ENV} '
        'or pass an explicit path.')
