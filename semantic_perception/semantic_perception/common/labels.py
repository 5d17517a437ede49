"""The place label set: classes, their network categories, display colours and domain prior.

A *domain* (``office``, ``campus``, ...) in ``config/places.yaml`` lists the place classes a
robot can meet there. Each class aggregates one or more categories of a network vocabulary
(``places205``, ``places365``) and/or the output of a learned one-vs-all classifier
(``forest``). Its ``prior`` weight is the domain prior of the paper's eq. (4): 0 marks a class
that is impossible in this domain, positive weights are normalised to sum to 1.

The order of ``LabelSet.classes`` is the order of every probability vector, map layer and
colour table in the project.
"""

from __future__ import annotations

import os
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np

from semantic_perception.common.config import (
    ConfigError,
    ConfigNode,
    find_config,
    load_config_file,
)

#: Class names become ROS topic name tokens (``semantic_map/layer/<name>``).
CLASS_NAME_PATTERN = r'[a-z][a-z0-9_]*'
VOCABULARY_PATTERN = r'[a-z][a-z0-9_]*'
UNKNOWN_LABEL = 'unknown'
_CLASS_KEYS = ('display_name', 'colour', 'prior', 'categories', 'forest', 'description')


@dataclass(frozen=True)
class PlaceClass:
    """One place class of a domain."""

    name: str
    display_name: str
    colour: tuple[int, int, int]
    """Display colour, RGB 0-255."""
    prior: float
    """Unnormalised domain-prior weight; 0 = impossible in this domain."""
    categories: Mapping[str, tuple[str, ...]] = field(default_factory=dict)
    """Network vocabulary -> category names whose probabilities are summed for this class."""
    forest: str | None = None
    """Name of the one-vs-all classifier that provides this class, if any."""
    description: str = ''


@dataclass(frozen=True)
class LabelSet:
    """The ordered place classes of one domain."""

    domain: str
    classes: tuple[PlaceClass, ...]
    unknown_colour: tuple[int, int, int]
    source: str
    description: str = ''

    def __len__(self) -> int:
        return len(self.classes)

    @cached_property
    def names(self) -> tuple[str, ...]:
        return tuple(c.name for c in self.classes)

    @cached_property
    def _index(self) -> dict[str, int]:
        return {c.name: i for i, c in enumerate(self.classes)}

    def index(self, name: str) -> int:
        """Position of class ``name``; KeyError naming the domain if unknown."""
        try:
            return self._index[name]
        except KeyError:
            raise KeyError(f'{name!r} is not a class of domain {self.domain!r} '
                           f'({", ".join(self.names)})') from None

    def __contains__(self, name: object) -> bool:
        return name in self._index

    def __getitem__(self, name: str) -> PlaceClass:
        return self.classes[self.index(name)]

    @cached_property
    def prior(self) -> np.ndarray:
        """Normalised domain prior, shape (K,), sums to 1; impossible classes are 0."""
        weights = np.array([c.prior for c in self.classes], dtype=np.float64)
        out = weights / weights.sum()
        out.setflags(write=False)
        return out

    @cached_property
    def colours(self) -> np.ndarray:
        """Display colours, shape (K, 3), uint8 RGB."""
        out = np.array([c.colour for c in self.classes], dtype=np.uint8).reshape(-1, 3)
        out.setflags(write=False)
        return out

    @cached_property
    def possible(self) -> np.ndarray:
        """Boolean mask (K,) of classes with non-zero prior."""
        out = self.prior > 0
        out.setflags(write=False)
        return out

    def vocabularies(self) -> set[str]:
        return {v for c in self.classes for v in c.categories}

    def category_map(self, vocabulary: str) -> dict[str, tuple[str, ...]]:
        """Class name -> category names of ``vocabulary`` (classes without any are omitted)."""
        return {c.name: c.categories[vocabulary] for c in self.classes
                if c.categories.get(vocabulary)}


def _colour(node: ConfigNode, key: str) -> tuple[int, int, int]:
    child = node.child(key)
    value = child.value
    if not (isinstance(value, list) and len(value) == 3
            and all(isinstance(v, int) and not isinstance(v, bool) and 0 <= v <= 255
                    for v in value)):
        raise child.error(f'expected [R, G, B] with integers 0-255, got {value!r}')
    return (value[0], value[1], value[2])


def _parse_class(name: str, node: ConfigNode,
                 vocab_names: Mapping[str, frozenset[str]]) -> PlaceClass:
    if not re.fullmatch(CLASS_NAME_PATTERN, name):
        raise node.error(f'class name {name!r} must match {CLASS_NAME_PATTERN} '
                         '(it is used in ROS topic names)')
    if name == UNKNOWN_LABEL:
        raise node.error(f'{UNKNOWN_LABEL!r} is reserved for cells no class is confident about')
    node.require_mapping()
    node.reject_unknown(_CLASS_KEYS)
    categories: dict[str, tuple[str, ...]] = {}
    cat_node = node.mapping('categories', required=False)
    if cat_node is not None:
        for vocab, _ in cat_node.items():
            if not re.fullmatch(VOCABULARY_PATTERN, vocab):
                raise cat_node.error(f'vocabulary name must match {VOCABULARY_PATTERN}', vocab)
            names = cat_node.get_str_list(vocab)
            known = vocab_names.get(vocab)
            if known is not None:
                for category in names:
                    if category not in known:
                        raise cat_node.error(
                            f'{category!r} is not a {vocab} category (see the shipped '
                            f'category list; names drop the leading "/x/")', vocab)
            categories[vocab] = tuple(names)
    forest = node.get_str('forest', None, pattern=CLASS_NAME_PATTERN)
    if not any(categories.values()) and forest is None:
        raise node.error('class has neither network categories nor a forest; '
                         'nothing could ever observe it')
    return PlaceClass(
        name=name,
        display_name=node.get_str('display_name', name.replace('_', ' ')),
        colour=_colour(node, 'colour'),
        prior=node.get_float('prior', 1.0, min=0.0),
        categories=categories,
        forest=forest,
        description=node.get_str('description', ''),
    )


def _known_vocabularies() -> dict[str, frozenset[str]]:
    from semantic_perception.categories import SHIPPED, shipped_categories
    return {v: frozenset(shipped_categories(v).names) for v in SHIPPED}


def parse_label_set(root: ConfigNode, domain: str | None = None,
                    vocabularies: Mapping[str, frozenset[str]] | None = None) -> LabelSet:
    """Build the :class:`LabelSet` of ``domain`` (default: ``default_domain``) from a config tree.

    ``vocabularies`` maps a vocabulary to its valid category names; by default the shipped
    Places205/Places365 lists. Category names of other vocabularies are not checked.
    """
    root.require_mapping()
    root.reject_unknown(('version', 'default_domain', 'unknown_colour', 'domains'))
    version = root.get_int('version', 1)
    if version != 1:
        raise root.error(f'unsupported version {version} (this release reads version 1)',
                         'version')
    domains = root.mapping('domains')
    if not domains.keys():
        raise domains.error('no domains defined')
    chosen = domain or root.get_str('default_domain', domains.keys()[0])
    if chosen not in domains.value:
        key = 'default_domain' if domain is None else 'domains'
        raise root.error(f'domain {chosen!r} is not defined (defined: '
                         f'{", ".join(domains.keys())})', key)
    vocab_names = _known_vocabularies() if vocabularies is None else vocabularies
    dom = domains.mapping(chosen)
    dom.reject_unknown(('description', 'classes'))
    class_nodes = dom.mapping('classes')
    classes = tuple(_parse_class(name, node, vocab_names) for name, node in class_nodes.items())
    if not classes:
        raise class_nodes.error('a domain needs at least one class')
    if not any(c.prior > 0 for c in classes):
        raise class_nodes.error('every class has prior 0; at least one must be possible')
    # A network category may feed only one class, or its probability would be counted twice.
    for vocab in {v for c in classes for v in c.categories}:
        owner: dict[str, str] = {}
        for c in classes:
            for category in c.categories.get(vocab, ()):
                if category in owner:
                    raise class_nodes.error(
                        f'{vocab} category {category!r} is claimed by both {owner[category]!r} '
                        f'and {c.name!r}', f'{c.name}.categories.{vocab}')
                owner[category] = c.name
    forests = [c.forest for c in classes if c.forest]
    if len(forests) != len(set(forests)):
        raise class_nodes.error('two classes name the same forest')
    return LabelSet(
        domain=chosen,
        classes=classes,
        unknown_colour=_colour(root, 'unknown_colour') if root.has('unknown_colour')
        else (128, 128, 128),
        source=root.source,
        description=dom.get_str('description', ''),
    )


def load_label_set(path: str | os.PathLike | None = None, domain: str | None = None,
                   vocabularies: Mapping[str, frozenset[str]] | None = None) -> LabelSet:
    """Load one domain's label set from ``path`` (default: the shipped ``places.yaml``)."""
    path = Path(path) if path is not None else find_config('places.yaml')
    return parse_label_set(load_config_file(path), domain, vocabularies)


def list_domains(path: str | os.PathLike | None = None) -> list[str]:
    """Names of the domains defined in ``path`` (default: the shipped ``places.yaml``)."""
    path = Path(path) if path is not None else find_config('places.yaml')
    root = load_config_file(path)
    return root.mapping('domains').keys()


__all__ = ['UNKNOWN_LABEL', 'ConfigError', 'LabelSet', 'PlaceClass', 'list_domains',
           'load_label_set', 'parse_label_set']
