"""Lint runs as a test (ruff with ament_flake8/ament_pep257-equivalent rules, ruff.toml).

Where rclpy may be imported is test_layers.py's check (every module, lazy imports too).
"""

import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_ruff_clean():
    ruff = shutil.which('ruff') or str(Path(sys.executable).parent / 'ruff')
    r = subprocess.run([ruff, 'check', '--no-cache', str(ROOT)], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr

