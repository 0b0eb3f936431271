"""Shared fixtures; also makes test/reference.py importable."""

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from fluid_ros import blas  # noqa: E402
from fluid_ros.run import factory, scenarios

blas.single_thread()        # tests run single-threaded BLAS like everything else


@pytest.fixture(autouse=True)
def _release_the_tests_domains():
    """Release the ROS domain ids this test reserved (rosutil.fresh_domain) at its end.

    Session and module fixtures are set up before this one, so ids they reserved are older
    than the mark and stay held. rosutil imports rclpy: it is looked up, never imported, so
    the core tests run without ROS.
    """
    rosutil = sys.modules.get('rosutil')
    mark = len(rosutil.HELD) if rosutil is not None else 0
    yield
    rosutil = sys.modules.get('rosutil')
    if rosutil is not None:
        rosutil.release_since(mark)


@pytest.fixture(scope='session')
def paper() -> dict:
    return scenarios.load('paper')


@pytest.fixture(scope='session')
def paper_noise() -> dict:
    return scenarios.load('paper-noise')


@pytest.fixture(scope='session')
def model(paper):
    return factory.controller_model(paper)


def wait_until(cond, timeout_s: float, poll_s: float = 0.05) -> bool:
    """Poll ``cond`` until it holds; ``timeout_s`` is only the failure bound. Returns cond().

    For a state no message announces here: a file's line, a socket, the process table.
    """
    import time
    deadline = time.monotonic() + timeout_s
    while not cond():
        if time.monotonic() >= deadline:
            return bool(cond())
        time.sleep(poll_s)
    return True


def fluid_ros_command() -> list[str]:
    """The ``fluid-ros`` console script of this interpreter, or the module if not installed."""
    exe = Path(sys.executable).parent / 'fluid-ros'
    return [str(exe)] if exe.exists() else [sys.executable, '-m', 'fluid_ros.cli']


def fluid_ros_cli(args, env=None, timeout=300):
    """Run the ``fluid-ros`` console script (or the module) and capture its output."""
    import subprocess
    return subprocess.run(fluid_ros_command() + list(args), env=env, capture_output=True,
                          text=True, timeout=timeout)


@pytest.fixture(scope='session')
def lockstep_run(tmp_path_factory):
    """One graph run of paper-noise, both loops, lockstep (shared by graph and bag tests)."""
    from rosutil import env_for, fresh_domain
    out = tmp_path_factory.mktemp('launch')
    d = fresh_domain()
    r = fluid_ros_cli(['launch', '--scenario', 'paper-noise', '--controllers', 'rhc,pid',
                       '--mode', 'lockstep', '--out', str(out), '--domain-id', str(d)],
                      env_for(d))
    return r, out
