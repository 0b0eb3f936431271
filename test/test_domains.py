"""Domain ids reserved per host (fluid_ros/graph/domains.py): exclusive across processes.

The other holder is always a separate process (a ``python -c`` child), the situation of two
suites on one host. Each test points the lock directory at its own tmp_path (TMPDIR for the
children, tempfile.tempdir here), so the host's real reservations are never touched.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

from fluid_ros.graph import domains

# A child that reserves one id of [lo, hi], prints it, and holds it until its stdin closes.
HOLDER = ('import sys\n'
          'from fluid_ros.graph import domains\n'
          'r = domains.reserve(int(sys.argv[1]), int(sys.argv[2]), timeout_s=0)\n'
          'print(r.domain_id, flush=True)\n'
          'sys.stdin.read()\n'
          'r.release()\n')


@pytest.fixture
def lock_tmp(tmp_path, monkeypatch) -> Path:
    monkeypatch.setattr(tempfile, 'tempdir', str(tmp_path))    # gettempdir() here
    monkeypatch.setenv('TMPDIR', str(tmp_path))                 # ... and in the children
    return tmp_path


def holder(lo: int, hi: int) -> tuple[subprocess.Popen, int]:
    """A child holding an id of [lo, hi]: (its process, the id), once it holds it."""
    p = subprocess.Popen([sys.executable, '-c', HOLDER, str(lo), str(hi)],
                         stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    line = p.stdout.readline()              # the event: the child says it holds the id
    assert line.strip().isdigit(), (line, p.wait(60))
    return p, int(line)


def test_the_lock_files_live_under_the_temp_dir(lock_tmp):
    with domains.reserve(7, 7, timeout_s=0) as r:
        assert r.domain_id == 7 and r.held
        assert (lock_tmp / 'fluid_ros_domains' / '7.lock').exists()
    assert not r.held


def test_two_processes_never_hold_the_same_id(lock_tmp):
    child, got = holder(5, 5)
    try:
        assert got == 5
        with pytest.raises(domains.NoFreeDomain, match=r'\[5, 5\]'):
            domains.reserve(5, 5, timeout_s=0)
        for _ in range(20):                 # with 5 held, [4, 5] always gives 4
            with domains.reserve(4, 5, timeout_s=0) as r:
                assert r.domain_id == 4
        # nor a second process (the lock is not per process but per open file: this one
        # refuses too, and so does a second child)
        second = subprocess.run([sys.executable, '-c', HOLDER, '5', '5'], input='',
                                capture_output=True, text=True, timeout=60)
        assert second.returncode != 0 and 'NoFreeDomain' in second.stderr, second.stderr
    finally:
        child.stdin.close()                 # the child releases and ends
        assert child.wait(60) == 0
    with domains.reserve(5, 5, timeout_s=0) as r:        # free again after its release
        assert r.domain_id == 5


def test_an_id_is_free_again_once_its_holder_is_killed(lock_tmp):
    child, got = holder(9, 9)
    with pytest.raises(domains.NoFreeDomain):
        domains.reserve(9, 9, timeout_s=0)
    child.send_signal(signal.SIGKILL)       # no release, no exit handler: the kernel's part
    assert child.wait(60) == -signal.SIGKILL
    child.stdin.close()
    child.stdout.close()
    with domains.reserve(9, 9, timeout_s=0) as r:        # a single attempt: no waiting
        assert r.domain_id == got == 9


def test_a_second_reservation_in_the_same_process_is_refused(lock_tmp):
    with domains.reserve(3, 3, timeout_s=0):
        with pytest.raises(domains.NoFreeDomain):
            domains.reserve(3, 3, timeout_s=0)


def test_all_ids_taken_raises_a_clear_error_after_the_timeout(lock_tmp):
    held = [domains.reserve(2, 3, timeout_s=0) for _ in range(2)]
    assert sorted(r.domain_id for r in held) == [2, 3]
    t0 = time.monotonic()
    with pytest.raises(domains.NoFreeDomain) as err:
        domains.reserve(2, 3, timeout_s=0.3)
    # a lower bound only: reserve cannot give up before its deadline, whatever the load
    assert time.monotonic() - t0 >= 0.3
    msg = str(err.value)
    assert '[2, 3]' in msg and '0.3 s' in msg and str(lock_tmp / 'fluid_ros_domains') in msg
    assert '--domain-id' in msg                  # the remedy
    for r in held:
        r.release()


def test_reserve_waits_until_another_process_frees_an_id(lock_tmp, monkeypatch):
    """Every id taken: reserve polls and takes the first one freed.

    Deterministic: the other holder lets go during reserve's first pause, not at some
    wall-clock moment.
    """
    child, got = holder(11, 11)
    mine = domains.reserve(12, 12, timeout_s=0)
    pauses = []

    def pause(seconds: float) -> None:
        pauses.append(seconds)
        if child.poll() is None:
            child.stdin.close()
            assert child.wait(60) == 0

    monkeypatch.setattr(domains, '_pause', pause)
    try:
        with domains.reserve(11, 12, timeout_s=600) as r:
            assert r.domain_id == got == 11
        assert len(pauses) == 1                     # it waited once, then got the freed id
    finally:
        mine.release()
        if child.poll() is None:
            child.kill()


def test_bad_ranges_are_refused(lock_tmp):
    with pytest.raises(ValueError, match='no ROS domain id to reserve'):
        domains.reserve(5, 4)
    with pytest.raises(ValueError, match='no ROS domain id to reserve'):
        domains.reserve(5, 5, exclude=(5,))
    with domains.reserve(5, 6, exclude=(5,), timeout_s=0) as r:
        assert r.domain_id == 6


@pytest.mark.ros
def test_fresh_domain_holds_its_id_for_the_test(lock_tmp):
    """rosutil.fresh_domain reserves through graph/domains.py (here in the test's lock dir).

    Held while the test runs; conftest's autouse fixture releases it at the end.
    """
    import rosutil
    mark = len(rosutil.HELD)
    d = rosutil.fresh_domain()
    r = rosutil.HELD[-1]
    assert r.domain_id == d and r.held
    probe = subprocess.run([sys.executable, '-c', HOLDER, str(d), str(d)], input='',
                           capture_output=True, text=True, timeout=60)
    assert probe.returncode != 0 and 'NoFreeDomain' in probe.stderr
    rosutil.release_since(mark)                 # what the fixture does at teardown
    assert not r.held
    with domains.reserve(d, d, timeout_s=0):
        pass


def test_random_domain_id_keeps_its_reservation_for_the_process(lock_tmp):
    """The launcher's id (no ROS_DOMAIN_ID given) stays reserved while the process lives."""
    code = ('import sys\n'
            'from fluid_ros import graph\n'
            'print(graph.random_domain_id(lo=100), flush=True)\n'
            'sys.stdin.read()\n')
    p = subprocess.Popen([sys.executable, '-c', code], stdin=subprocess.PIPE,
                         stdout=subprocess.PIPE, text=True)
    try:
        d = int(p.stdout.readline())
        assert d in (100, 101)
        with pytest.raises(domains.NoFreeDomain):
            domains.reserve(d, d, timeout_s=0)
    finally:
        p.stdin.close()
        assert p.wait(60) == 0
    with domains.reserve(d, d, timeout_s=0):                 # freed when the process ended
        pass
