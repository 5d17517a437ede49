"""The pure-core rule, checked statically (AST) and dynamically (import with ROS blocked)."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from import_rule import PACKAGES, core_files, imported_modules, is_forbidden, violations

REPO = Path(__file__).resolve().parents[1]


def test_core_modules_do_not_import_ros():
    problems = violations(REPO)
    assert not problems, '\n'.join(map(str, problems))


def test_every_package_has_a_core_and_a_node_layer():
    for pkg in PACKAGES:
        assert core_files(REPO / pkg / pkg), f'{pkg} has no core modules'
        assert (REPO / pkg / pkg / 'ros' / '__init__.py').is_file(), f'{pkg} has no ros/ layer'


@pytest.mark.parametrize('module, forbidden', [
    ('rclpy', True), ('rclpy.node', True), ('sensor_msgs.msg', True), ('std_srvs.srv', True),
    ('builtin_interfaces.msg', True), ('rcl_interfaces.msg', True), ('tf2_ros', True),
    ('semantic_perception.ros.conversions', True), ('semantic_nav.ros', True),
    ('numpy', False), ('gtsam', False), ('semantic_perception.common.labels', False),
    ('ament_index_python.packages', False), ('rosbags.rosbag2', False),
])
def test_rule_classifies_modules(module, forbidden):
    assert is_forbidden(module) is forbidden


def test_scanner_catches_a_core_module_that_imports_rclpy(tmp_path):
    """The rule must fail when a core module imports rclpy (directly or via importlib)."""
    pkg = tmp_path / 'semantic_nav' / 'semantic_nav'
    (pkg / 'ros').mkdir(parents=True)
    (pkg / '__init__.py').write_text('')
    (pkg / 'ros' / '__init__.py').write_text('import rclpy\n')  # allowed: node layer
    (pkg / 'grid.py').write_text('import numpy as np\nfrom rclpy.node import Node\n')
    (pkg / 'lazy.py').write_text(
        'import importlib\n\ndef f():\n    return importlib.import_module("nav_msgs.msg")\n')
    (pkg / 'sneaky.py').write_text('from semantic_perception.ros import conversions\n')
    found = violations(tmp_path, ('semantic_nav',))
    assert {(v.path.name, v.module) for v in found} >= {
        ('grid.py', 'rclpy.node'), ('lazy.py', 'nav_msgs.msg'),
        ('sneaky.py', 'semantic_perception.ros')}
    assert all(v.path.name != '__init__.py' or 'ros' not in v.path.parts for v in found)


def test_imported_modules_sees_from_imports():
    src = 'from sensor_msgs.msg import LaserScan\nimport os, rclpy\n'
    assert (1, 'sensor_msgs.msg') in imported_modules(src)
    assert (2, 'rclpy') in imported_modules(src)


_BLOCKER = textwrap.dedent('''
    import importlib, importlib.abc, pkgutil, sys
    sys.path.insert(0, {test_dir!r})
    from import_rule import is_forbidden, PACKAGES

    class Block(importlib.abc.MetaPathFinder):
        def find_spec(self, name, path, target=None):
            if is_forbidden(name):
                raise ImportError('core imported ' + name)
            return None

    sys.meta_path.insert(0, Block())
    count = 0
    for pkg in PACKAGES:
        root = importlib.import_module(pkg)
        for info in pkgutil.walk_packages(root.__path__, pkg + '.'):
            if info.name.split('.')[1] == 'ros':
                continue
            importlib.import_module(info.name)
            count += 1
    print(count)
''')


def test_core_modules_import_without_ros_available():
    """Dynamic check: every core module imports even when ROS modules cannot be imported,
    so no indirect import (through a helper or third-party module) slipped through."""
    code = _BLOCKER.format(test_dir=str(Path(__file__).parent))
    result = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                            timeout=300)
    assert result.returncode == 0, result.stderr[-3000:]
    assert int(result.stdout.strip().splitlines()[-1]) >= 1
