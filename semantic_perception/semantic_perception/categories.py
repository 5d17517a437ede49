"""Category files: the names of a classifier's outputs, in output order.

Accepted layouts (detected per file, CRLF or LF line ends, ``#`` comments and blank lines
ignored):

* ``/k/kitchen 108`` -- the Places205 ``categoryIndex_places205.csv`` and Places365
  ``categories_places365.txt`` releases (space separated despite the ``.csv``). The leading
  ``/<letter>/`` is dropped, deeper levels are kept: ``/p/parking_garage/indoor 255`` is
  ``parking_garage/indoor``. Indices must be exactly 0..n-1 (any order).
* ``n01440764 tench, Tinca tinca`` -- ImageNet ``synset_words.txt``: the name is the WordNet id,
  the rest of the line is kept as the description.
* one bare name per line, in output order.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from functools import cached_property
from importlib import resources
from pathlib import Path

_INDEXED = re.compile(r'^(?P<name>\S+)\s+(?P<index>\d+)$')
_SYNSET = re.compile(r'^(?P<wnid>n\d{8})\s+(?P<desc>.+)$')
_PLACES_PREFIX = re.compile(r'^/[a-z]/')

#: Category files shipped with the package (see ``data/SOURCE.md``).
SHIPPED = {
    'places205': 'categoryIndex_places205.txt',
    'places365': 'categories_places365.txt',
}


class CategoryFileError(ValueError):
    """A category file cannot be read or is inconsistent."""

    def __init__(self, source: str | os.PathLike, problem: str, line: int | None = None):
        where = f'{source}, line {line}' if line is not None else str(source)
        super().__init__(f'{where}: {problem}')
        self.source = str(source)
        self.line = line


@dataclass(frozen=True)
class CategoryList:
    """Output names of a classifier; ``names[i]`` labels output ``i``."""

    names: tuple[str, ...]
    descriptions: tuple[str, ...]
    source: str

    def __len__(self) -> int:
        return len(self.names)

    def index(self, name: str) -> int:
        try:
            return self._lookup[name]
        except KeyError:
            raise KeyError(f'{name!r} is not a category of {self.source}') from None

    def __contains__(self, name: object) -> bool:
        return name in self._lookup

    @cached_property
    def _lookup(self) -> dict[str, int]:
        return {n: i for i, n in enumerate(self.names)}


def parse_category_text(text: str, source: str = '<string>') -> CategoryList:
    """Parse the text of a category file (see module docstring for layouts)."""
    entries: list[tuple[int, str]] = []
    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if line and not line.startswith('#'):
            entries.append((number, line))
    if not entries:
        raise CategoryFileError(source, 'no categories in file')

    first = entries[0][1]
    if _SYNSET.match(first):
        layout = 'synset'
    elif _INDEXED.match(first):
        layout = 'indexed'
    else:
        layout = 'plain'

    names: list[str] = []
    descriptions: list[str] = []
    indices: list[int] = []
    for number, line in entries:
        if layout == 'synset':
            m = _SYNSET.match(line)
            if not m:
                raise CategoryFileError(source, f'expected "nXXXXXXXX description", got {line!r}',
                                        number)
            names.append(m['wnid'])
            descriptions.append(m['desc'].strip())
        elif layout == 'indexed':
            m = _INDEXED.match(line)
            if not m:
                raise CategoryFileError(source, f'expected "/x/name index", got {line!r}', number)
            name = _PLACES_PREFIX.sub('', m['name'])
            names.append(name)
            descriptions.append(m['name'])
            indices.append(int(m['index']))
        else:
            if len(line.split()) != 1:
                raise CategoryFileError(source, f'expected one name per line, got {line!r}',
                                        number)
            names.append(line)
            descriptions.append(line)

    if layout == 'indexed':
        if sorted(indices) != list(range(len(indices))):
            missing = sorted(set(range(len(indices))) - set(indices))
            raise CategoryFileError(
                source, f'indices must be 0..{len(indices) - 1} exactly once; '
                f'missing {missing[:5]}{"..." if len(missing) > 5 else ""}')
        order = sorted(range(len(indices)), key=indices.__getitem__)
        names = [names[i] for i in order]
        descriptions = [descriptions[i] for i in order]

    seen: dict[str, int] = {}
    for i, name in enumerate(names):
        if name in seen:
            raise CategoryFileError(source, f'category {name!r} appears twice '
                                    f'(outputs {seen[name]} and {i})')
        seen[name] = i
    return CategoryList(tuple(names), tuple(descriptions), str(source))


def load_category_file(path: str | os.PathLike) -> CategoryList:
    """Read a category file; errors name the file (and line)."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise CategoryFileError(path, f'cannot read: {exc.strerror or exc}') from exc
    try:
        text = raw.decode('utf-8')
    except UnicodeDecodeError as exc:
        raise CategoryFileError(path, f'not UTF-8 text (byte {exc.start})') from exc
    return parse_category_text(text, str(path))


def shipped_categories(vocabulary: str) -> CategoryList:
    """The category list shipped with the package for ``'places205'`` or ``'places365'``."""
    try:
        filename = SHIPPED[vocabulary]
    except KeyError:
        raise KeyError(f'no shipped category list for {vocabulary!r}; '
                       f'known: {", ".join(SHIPPED)}') from None
    ref = resources.files('semantic_perception') / 'data' / filename
    return parse_category_text(ref.read_text(encoding='utf-8'), f'<shipped {filename}>')
