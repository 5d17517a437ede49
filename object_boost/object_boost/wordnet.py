"""NYU object names -> ImageNet-1000 classes through WordNet, with reviewed exceptions.

For each NYU name (the 894-name vocabulary of NYU Depth V2):

1. its WordNet synset comes from the ScanNet label table (``nyuClass`` -> ``wnsynsetid``;
   see :func:`read_scannet_synsets` for how one synset is chosen) unless the exceptions file
   replaces it;
2. its ImageNet classes are the ILSVRC-2012 synsets at or below that synset in the WordNet
   ``is_a`` hierarchy (``wordnet.is_a.txt``);
3. the exceptions file then removes classes WordNet relates wrongly for this purpose (a *car
   mirror* is a mirror, but no wall mirror looks like ImageNet's car-mirror photos) and adds the
   ones WordNet files elsewhere (a *washbasin* is filed under basin, not under sink).

A 40-class NYU class keeps the classes of each of its member names (``nyu894_names_to_40.tsv``).
"""

from __future__ import annotations

import csv
import io
import os
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from semantic_perception.common.config import ConfigNode, load_config_file

WNID_PATTERN = r'n\d{8}'
_WNID = re.compile(WNID_PATTERN)


class MappingError(ValueError):
    """A WordNet, ScanNet or exceptions input is malformed or inconsistent."""


class WordNetHierarchy:
    """The ``is_a`` relation: parent synset -> child synsets."""

    def __init__(self, children: Mapping[str, Sequence[str]], source: str = '<memory>'):
        self._children = {p: tuple(c) for p, c in children.items()}
        self._known = set(self._children) | {c for cs in self._children.values() for c in cs}
        self.source = source

    def __contains__(self, wnid: object) -> bool:
        return wnid in self._known

    def descendants(self, wnid: str, within: Iterable[str] | None = None) -> set[str]:
        """``wnid`` and every synset below it; only those in ``within`` if given."""
        seen = {wnid}
        stack = [wnid]
        while stack:
            for child in self._children.get(stack.pop(), ()):
                if child not in seen:
                    seen.add(child)
                    stack.append(child)
        if within is None:
            return seen
        return seen & set(within)


def read_is_a(path: str | os.PathLike) -> WordNetHierarchy:
    """``wordnet.is_a.txt`` (one ``parent child`` pair of wnids per line)."""
    path = Path(path)
    try:
        text = path.read_text(encoding='ascii')
    except (OSError, UnicodeDecodeError) as exc:
        raise MappingError(f'{path}: cannot read: {exc}') from exc
    children: dict[str, list[str]] = {}
    for number, line in enumerate(text.splitlines(), start=1):
        parts = line.split()
        if not parts:
            continue
        if len(parts) != 2 or not all(_WNID.fullmatch(p) for p in parts):
            raise MappingError(f'{path}, line {number}: expected "nXXXXXXXX nXXXXXXXX", '
                               f'got {line!r}')
        children.setdefault(parts[0], []).append(parts[1])
    if not children:
        raise MappingError(f'{path}: no edges')
    return WordNetHierarchy(children, str(path))


@dataclass(frozen=True)
class ScanNetSynset:
    """The WordNet synset the ScanNet table gives an NYU name."""

    name: str
    wnid: str
    key: str
    """WordNet sense key as ScanNet writes it (``chair.n.01``), may be empty."""
    count: int
    """ScanNet instance count behind this choice."""


def read_scannet_synsets(path: str | os.PathLike) -> dict[str, ScanNetSynset]:
    """One WordNet synset per NYU name from ``scannetv2-labels.combined.tsv``.

    ScanNet rows are raw categories; each carries an NYU name (``nyuClass``) and the synset of
    the *raw* category (``wnsynsetid``). Per NYU name we take the rows whose cleaned ``category``
    equals the NYU name if there are any, else all its rows, and choose the synset with the
    largest summed ``count`` (ties: the smaller wnid). Names without any synset are absent.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding='utf-8')
    except (OSError, UnicodeDecodeError) as exc:
        raise MappingError(f'{path}: cannot read: {exc}') from exc
    rows = list(csv.DictReader(io.StringIO(text), delimiter='\t'))
    needed = ('category', 'count', 'nyuClass', 'wnsynsetid', 'wnsynsetkey')
    if not rows or any(c not in rows[0] for c in needed):
        raise MappingError(f'{path}: expected the ScanNet columns {", ".join(needed)}')
    direct: dict[str, dict[str, int]] = {}
    every: dict[str, dict[str, int]] = {}
    keys: dict[str, str] = {}
    for number, row in enumerate(rows, start=2):
        name, wnid = row['nyuClass'].strip(), row['wnsynsetid'].strip()
        if not name or not wnid:
            continue
        if not _WNID.fullmatch(wnid):
            raise MappingError(f'{path}, line {number}: bad wnsynsetid {wnid!r}')
        try:
            count = int(row['count'])
        except ValueError:
            raise MappingError(f'{path}, line {number}: bad count {row["count"]!r}') from None
        keys.setdefault(wnid, row['wnsynsetkey'].strip())
        every.setdefault(name, {}).setdefault(wnid, 0)
        every[name][wnid] += count
        if row['category'].strip() == name:
            direct.setdefault(name, {}).setdefault(wnid, 0)
            direct[name][wnid] += count
    out = {}
    for name, candidates in every.items():
        pool = direct.get(name) or candidates
        wnid = min(pool, key=lambda w: (-pool[w], w))
        out[name] = ScanNetSynset(name, wnid, keys.get(wnid, ''), pool[wnid])
    return out


@dataclass(frozen=True)
class MappingException:
    """A reviewed correction of one NYU name's WordNet mapping."""

    name: str
    reason: str
    synset: str | None = None
    """Replacement synset ('' = none: map the name to nothing but ``add``)."""
    replace_synset: bool = False
    add: tuple[str, ...] = ()
    remove: tuple[str, ...] = ()


def load_exceptions(path: str | os.PathLike, vocabulary: Iterable[str],
                    imagenet: Iterable[str], hierarchy: WordNetHierarchy
                    ) -> dict[str, MappingException]:
    """Read and check the exceptions YAML.

    Layout: ``version: 1`` and ``exceptions: {<NYU name>: {reason, synset?, add?, remove?}}``.
    Every name must be in ``vocabulary``, every added/removed wnid an ImageNet class, every
    replacement synset known to the hierarchy, and every entry needs a ``reason``.
    """
    root = load_config_file(path)
    root.reject_unknown(('version', 'exceptions'))
    if root.get_int('version', 1) != 1:
        raise root.error('unsupported version (this release reads version 1)', 'version')
    vocabulary = set(vocabulary)
    imagenet = set(imagenet)
    out: dict[str, MappingException] = {}
    entries = root.mapping('exceptions')
    for name, node in entries.items():
        node.require_mapping()
        node.reject_unknown(('reason', 'synset', 'add', 'remove'))
        if name not in vocabulary:
            raise node.error(f'{name!r} is not an NYU object name')
        reason = node.get_str('reason')
        if len(reason.strip()) < 10:
            raise node.error('a reviewed exception needs a reason', 'reason')
        replace = node.has('synset')
        synset = None
        if replace:
            synset = node.get_str('synset', '', pattern=f'({WNID_PATTERN})?') or ''
            if synset and synset not in hierarchy:
                raise node.error(f'{synset} is not in the WordNet hierarchy', 'synset')
        add = _wnids(node, 'add', imagenet)
        remove = _wnids(node, 'remove', imagenet)
        if set(add) & set(remove):
            raise node.error('a class cannot be both added and removed')
        if not (replace or add or remove):
            raise node.error('an exception must set synset, add or remove')
        out[name] = MappingException(name, reason.strip(), synset, replace, add, remove)
    return out


def _wnids(node: ConfigNode, key: str, imagenet: set[str]) -> tuple[str, ...]:
    values = node.get_str_list(key, [])
    for wnid in values:
        if wnid not in imagenet:
            raise node.error(f'{wnid!r} is not one of the ImageNet classes', key)
    return tuple(values)


@dataclass(frozen=True)
class NameMapping:
    """The ImageNet classes of one NYU name and how they were found."""

    name: str
    synset: str | None
    synset_source: str
    """``scannet``, ``exception`` or ``none``."""
    wordnet: tuple[str, ...]
    """ImageNet classes at or below the synset (before the exception's add/remove)."""
    imagenet: tuple[str, ...]
    """The final ImageNet classes, sorted."""
    exception: MappingException | None = None


def map_names(names: Iterable[str], scannet: Mapping[str, ScanNetSynset],
              hierarchy: WordNetHierarchy, imagenet: Sequence[str],
              exceptions: Mapping[str, MappingException]) -> dict[str, NameMapping]:
    """Map each NYU name to its ImageNet classes (see the module docstring)."""
    imagenet_set = frozenset(imagenet)
    out: dict[str, NameMapping] = {}
    for name in names:
        exc = exceptions.get(name)
        if exc is not None and exc.replace_synset:
            synset, source = exc.synset or None, 'exception'
        elif name in scannet:
            synset, source = scannet[name].wnid, 'scannet'
        else:
            synset, source = None, 'none'
        found = hierarchy.descendants(synset, imagenet_set) if synset else set()
        final = set(found)
        if exc is not None:
            stale = [w for w in exc.remove if w not in found]
            if stale:
                raise MappingError(f'exception for {name!r} removes {", ".join(stale)}, which '
                                   'WordNet does not map it to (stale exception?)')
            redundant = [w for w in exc.add if w in found]
            if redundant:
                raise MappingError(f'exception for {name!r} adds {", ".join(redundant)}, which '
                                   'WordNet already maps it to')
            final = (final - set(exc.remove)) | set(exc.add)
        out[name] = NameMapping(name, synset, source, tuple(sorted(found)),
                                tuple(sorted(final)), exc)
    return out


def group_mapping(name_mappings: Mapping[str, NameMapping], group_of: Mapping[str, str],
                  groups: Sequence[str]) -> dict[str, dict[str, tuple[str, ...]]]:
    """Group the name mappings into coarser classes (e.g. the 40 NYU classes).

    Returns group -> {member name: its ImageNet classes} for the members that have any.
    """
    out: dict[str, dict[str, tuple[str, ...]]] = {g: {} for g in groups}
    for name, mapping in name_mappings.items():
        group = group_of.get(name)
        if group is None:
            raise MappingError(f'NYU name {name!r} has no coarse class')
        if group not in out:
            raise MappingError(f'NYU name {name!r} maps to unknown class {group!r}')
        if mapping.imagenet:
            out[group][name] = mapping.imagenet
    return out
