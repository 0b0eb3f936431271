"""Single-threaded BLAS everywhere (fluid_ros/blas.py), checked with threadpoolctl's own view."""

import os
import subprocess
import sys

import pytest

PROBE = """
import numpy, sys
from threadpoolctl import threadpool_info
def n(): return max(i['num_threads'] for i in threadpool_info() if i['user_api'] == 'blas')
before = n()
{call}
print(before, n())
"""


def _run(call: str, **env_over: str) -> tuple[int, int]:
    env = {k: v for k, v in os.environ.items() if k not in
           ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', 'MKL_NUM_THREADS')}
    env.update(env_over)
    r = subprocess.run([sys.executable, '-c', PROBE.format(call=call)], env=env,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    before, after = map(int, r.stdout.split()[-2:])      # after anything the call printed
    return before, after


def test_single_thread_limits_an_already_loaded_blas():
    before, after = _run('from fluid_ros import blas; blas.single_thread()')
    if before == 1:
        pytest.skip('this machine has one core: BLAS is single-threaded anyway')
    assert after == 1


def test_the_cli_entry_point_limits_blas():
    before, after = _run('from fluid_ros import cli\ntry:\n    cli.main(["--help"])\n'
                         'except SystemExit:\n    pass')
    assert after == 1


def test_an_explicit_user_setting_wins():
    _, after = _run('from fluid_ros import blas; blas.single_thread()',
                    OPENBLAS_NUM_THREADS='2', OMP_NUM_THREADS='2')
    assert after == 2
