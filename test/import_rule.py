"""The pure-core rule: outside ``<pkg>/ros/`` no module may import rclpy or message packages.

Used by test_import_rule.py; kept as a module so the rule can also be checked by hand:
``python test/import_rule.py``.
"""

from __future__ import annotations

import ast
import re
import sys
from dataclasses import dataclass
from pathlib import Path

PACKAGES = ('semantic_perception', 'semantic_nav', 'object_boost')
NODE_LAYER = 'ros'
_FORBIDDEN = re.compile(
    r'^(rclpy|rmw\w*|rosidl\w*|rcl_interfaces|builtin_interfaces|message_filters|tf2\w*|'
    r'launch\w*|\w+_msgs|\w+_srvs|\w+_actions)$')


@dataclass(frozen=True)
class Violation:
    path: Path
    line: int
    module: str

    def __str__(self) -> str:
        return f'{self.path}:{self.line}: core module imports {self.module!r}'


def is_forbidden(module: str) -> bool:
    """True for ROS runtime/message modules and for any project node layer (``pkg.ros``)."""
    parts = module.split('.')
    if _FORBIDDEN.match(parts[0]):
        return True
    return parts[0] in PACKAGES and len(parts) > 1 and parts[1] == NODE_LAYER


def imported_modules(source: str, filename: str = '<string>') -> list[tuple[int, str]]:
    """(line, module) of every import, including ``importlib.import_module('x')`` calls."""
    tree = ast.parse(source, filename)
    found: list[tuple[int, str]] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.extend((node.lineno, alias.name) for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found.append((node.lineno, node.module))
            found.extend((node.lineno, f'{node.module}.{alias.name}') for alias in node.names)
        elif isinstance(node, ast.Call) and node.args and isinstance(node.args[0], ast.Constant) \
                and isinstance(node.args[0].value, str):
            func = node.func
            name = func.attr if isinstance(func, ast.Attribute) else getattr(func, 'id', '')
            if name in ('import_module', '__import__'):
                found.append((node.lineno, node.args[0].value))
    return found


def core_files(package_dir: Path) -> list[Path]:
    """Python files of one package's import tree that are not in its node layer."""
    return sorted(p for p in package_dir.rglob('*.py')
                  if NODE_LAYER not in p.relative_to(package_dir).parts[:-1])


def violations(repo_root: Path, packages: tuple[str, ...] = PACKAGES) -> list[Violation]:
    found: list[Violation] = []
    for pkg in packages:
        package_dir = repo_root / pkg / pkg
        for path in core_files(package_dir):
            for line, module in imported_modules(path.read_text(encoding='utf-8'), str(path)):
                if is_forbidden(module):
                    found.append(Violation(path.relative_to(repo_root), line, module))
    return found


if __name__ == '__main__':
    root = Path(__file__).resolve().parents[1]
    problems = violations(root)
    for v in problems:
        print(v)
    sys.exit(1 if problems else 0)
