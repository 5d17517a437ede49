"""``semantic-perception`` command line: parses arguments and calls the pure core.

Sub-commands:
  labels    print a domain's label set (classes, prior, colours, network categories)
  classify  classify image files, folders or a rosbag2 image topic (CSV of ML and MAP labels)
  learn     learn a new place class: a one-vs-all forest on fc7 features
"""

from __future__ import annotations

import argparse
import sys

from semantic_perception.categories import CategoryFileError
from semantic_perception.common.config import ConfigError
from semantic_perception.common.labels import LabelSet, list_domains, load_label_set
from semantic_perception.perception_cli import (
    PerceptionCliError,
    add_classify_parser,
    add_learn_parser,
)


def format_label_set(labels: LabelSet) -> str:
    """A human-readable table of ``labels``."""
    vocabularies = sorted(labels.vocabularies())
    lines = [f'domain {labels.domain!r} from {labels.source}: {len(labels)} classes']
    if labels.description:
        lines.append(f'  {labels.description}')
    header = f'  {"#":>2}  {"class":<18} {"prior":>6}  {"colour":<13}'
    header += ''.join(f' {v:<34}' for v in vocabularies) + ' forest'
    lines.append(header)
    for i, (cls, prior) in enumerate(zip(labels.classes, labels.prior, strict=True)):
        colour = '#{:02x}{:02x}{:02x}'.format(*cls.colour)
        row = f'  {i:>2}  {cls.name:<18} {prior:>6.3f}  {colour:<13}'
        for v in vocabularies:
            row += f' {",".join(cls.categories.get(v, ())) or "-":<34}'
        row += f' {cls.forest or "-"}'
        lines.append(row)
    return '\n'.join(lines)


def _cmd_labels(args: argparse.Namespace) -> int:
    if args.list:
        for name in list_domains(args.config):
            print(name)
        return 0
    print(format_label_set(load_label_set(args.config, args.domain)))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='semantic-perception',
        description='Place categorization: label sets, classification, learning new classes.')
    sub = parser.add_subparsers(dest='command', required=True)

    labels = sub.add_parser('labels', help="print a domain's label set")
    labels.add_argument('--config', help='places YAML (default: the shipped config/places.yaml)')
    labels.add_argument('--domain', help='domain name (default: the file\'s default_domain)')
    labels.add_argument('--list', action='store_true', help='list the domains and exit')
    labels.set_defaults(func=_cmd_labels)
    add_classify_parser(sub)
    add_learn_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (ConfigError, CategoryFileError, FileNotFoundError, PerceptionCliError) as exc:
        print(f'semantic-perception: error: {exc}', file=sys.stderr)
        return 2


if __name__ == '__main__':
    sys.exit(main())
