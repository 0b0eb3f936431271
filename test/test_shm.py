"""graph/shm.py: leftover Fast DDS segments are found by their lock, and only those go."""

from __future__ import annotations

import os
import signal
import subprocess
import sys

import pytest
from rosutil import env_for, fresh_domain, ros_context

from fluid_ros.graph import shm


def _segment(d, name, lock=True):
    (d / name).write_bytes(b'\0' * 64)
    if lock:
        (d / f'{name}_el').write_bytes(b'')


@pytest.mark.skipif(not sys.platform.startswith('linux'), reason='flock(1) is util-linux')
def test_only_new_segments_whose_lock_nobody_holds_are_removed(tmp_path):
    old, held, dead, unlocked = ('fastdds_' + c * 16 for c in 'abcd')
    _segment(tmp_path, old)
    before = shm.segments(str(tmp_path))
    _segment(tmp_path, held)
    _segment(tmp_path, dead)
    _segment(tmp_path, unlocked, lock=False)     # no lock file at all: no owner either
    (tmp_path / 'fastdds_port7411').write_bytes(b'')    # a port: reused, never touched
    # the owner: another process holding the lock, as Fast DDS's participant does
    holder = subprocess.Popen(['flock', '--exclusive', str(tmp_path / f'{held}_el'),
                               sys.executable, '-c', 'import sys; print(1, flush=True); '
                               'sys.stdin.read()'],
                              stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == '1'      # it has the lock now
        assert shm.owned(held, str(tmp_path)) and not shm.owned(dead, str(tmp_path))
        assert shm.reclaim(before, str(tmp_path)) == sorted([dead, unlocked])
        left = set(os.listdir(tmp_path))
        assert left == {old, f'{old}_el', held, f'{held}_el', 'fastdds_port7411'}
        assert shm.owned(held, str(tmp_path))    # our probe did not keep the lock
    finally:
        holder.communicate('')
    assert not shm.owned(held, str(tmp_path))    # the owner ended: now it is a leftover
    assert shm.reclaim(before, str(tmp_path)) == [held]


@pytest.mark.ros
@pytest.mark.skipif(not os.path.isdir(shm.SHM_DIR), reason='no /dev/shm')
def test_a_killed_participants_segment_is_reclaimed_a_live_ones_is_not():
    d = fresh_domain()
    before = shm.segments()
    with ros_context(d):
        mine = shm.segments() - before                  # this process's participant
        child = subprocess.Popen(
            [sys.executable, '-c', 'import rclpy, sys; rclpy.init(); '
             'n = rclpy.create_node("doomed"); print(1, flush=True); sys.stdin.read()'],
            env=env_for(d), stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        assert child.stdout.readline().strip() == '1'
        theirs = shm.segments() - before - mine
        child.send_signal(signal.SIGKILL)            # no teardown: its segment stays
        child.wait()
        assert mine and theirs, (mine, theirs)
        assert theirs <= shm.segments()
        assert set(shm.reclaim(before)) == theirs
        assert mine <= shm.segments() and not theirs & shm.segments()


@pytest.mark.ros
@pytest.mark.skipif(not os.path.isdir(shm.SHM_DIR), reason='no /dev/shm')
def test_the_launcher_reclaims_what_a_node_it_had_to_kill_left_and_says_so(tmp_path):
    from fluid_ros.graph import outcome, processes
    d = fresh_domain()
    g = processes.Graph(tmp_path)                  # its snapshot: before the node starts
    # a node that ignores SIGINT, SIGTERM (and SIGUSR1, the launcher's "your stacks,
    # please"): the launcher's stop ends in SIGKILL
    node = subprocess.Popen(
        [sys.executable, '-c', 'import rclpy, signal, sys; '
         '[signal.signal(s, signal.SIG_IGN) for s in '
         '(signal.SIGINT, signal.SIGTERM, signal.SIGUSR1)]; rclpy.init(); '
         'n = rclpy.create_node("stubborn"); print(1, flush=True); sys.stdin.read()'],
        env=env_for(d), stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    g.procs.append(processes.Proc('x/patient', node, tmp_path / 'x_patient.log'))
    assert node.stdout.readline().strip() == '1'
    theirs = shm.segments() - g.shm_before
    assert theirs
    processes.stop(g, grace_s=0.5)
    assert node.returncode == -signal.SIGKILL
    assert set(g.reclaimed) == theirs and not theirs & shm.segments()
    [w] = [w for w in outcome.warnings(g) if 'shared-memory' in w]
    assert all(name in w for name in theirs), w
