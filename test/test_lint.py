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



# Words of a development narrative (how the code got here), not of a user's manual: the
# README tells what the software does and its current figures; history is in the commits.
NARRATIVE = ('this stop', 'previous code', 'loaded phase', 'quiet phase', 'earlier stop',
             'the default since', 'now computes', 'was measured with', 'before the fast path',
             'an earlier, faster machine', 'loaded and an hour later')


def history_in(text: str) -> list[str]:
    """The narrative phrases in ``text`` (case-insensitive), one line each."""
    low = text.lower()
    return [w for w in NARRATIVE if w in low]


def test_the_readme_tells_no_history():
    assert not history_in((ROOT / 'README.md').read_text(encoding='utf-8'))


def test_the_history_check_can_fail():
    assert history_in('This table was measured with qpOASES; DAQP, the default since, …') \
        == ['the default since', 'was measured with']
