"""Lint runs as a test (ruff with ament_flake8/ament_pep257-equivalent rules, ruff.toml)."""

import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_ruff_clean():
    ruff = shutil.which('ruff') or str(Path(sys.executable).parent / 'ruff')
    r = subprocess.run([ruff, 'check', '--no-cache', str(ROOT)], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr


def test_core_does_not_import_rclpy():
    core = [p for p in (ROOT / 'fluid_ros').glob('*.py')]
    assert core
    for p in core:
        text = p.read_text(encoding='utf-8')
        assert 'import rclpy' not in text and 'from rclpy' not in text, p.name
