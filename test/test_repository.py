"""Repository conventions that CI and users rely on."""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
from import_rule import PACKAGES

REPO = Path(__file__).resolve().parents[1]


def test_fixed_top_level_layout():
    for name in (*PACKAGES, 'config', 'test', 'docs', 'bench', '.ci'):
        assert (REPO / name).is_dir(), name
    assert (REPO / 'docs' / 'architecture.md').is_file()
    assert (REPO / 'docs' / 'interfaces.md').is_file()


def test_ci_runs_the_readme_test_command():
    readme = (REPO / 'README.md').read_text(encoding='utf-8')
    match = re.search(r'^(make test)\s+#', readme, re.MULTILINE)
    assert match, 'README names its test command'
    ci = (REPO / '.ci' / 'run').read_text(encoding='utf-8')
    commands = [line.strip() for line in ci.splitlines()
                if line.strip() and not line.lstrip().startswith(('#', 'set ', 'cd '))]
    assert commands == [match.group(1)]


@pytest.mark.parametrize('package', PACKAGES)
def test_package_xml_is_format_3_and_matches_setup(package):
    root = ET.parse(REPO / package / 'package.xml').getroot()
    assert root.get('format') == '3'
    assert root.findtext('name') == package
    assert root.find('export/build_type').text == 'ament_python'
    setup_py = (REPO / package / 'setup.py').read_text(encoding='utf-8')
    assert f"PACKAGE = '{package}'" in setup_py
    assert root.findtext('version') in setup_py
    assert (REPO / package / 'resource' / package).is_file()
    cfg = (REPO / package / 'setup.cfg').read_text(encoding='utf-8')
    assert f'script_dir=$base/lib/{package}' in cfg
    assert f'install_scripts=$base/lib/{package}' in cfg


def test_installed_config_files_exist():
    """Every config file a setup.py installs is in config/ (a typo breaks colcon builds)."""
    for package in PACKAGES:
        setup_py = (REPO / package / 'setup.py').read_text(encoding='utf-8')
        for rel in re.findall(r"'\.\./config/([^']+)'", setup_py):
            assert (REPO / 'config' / rel).is_file(), f'{package}: config/{rel}'
