"""Command authority (core, no ROS): one locked writer, in-order messages."""

from fluid_ros.pump.authority import UNKNOWN_NODE, CommandAuthority, Writer

CTRL = Writer('controller', '/rhc', b'\x01' * 16)
ROGUE = Writer('rogue', '/rhc', b'\x02' * 16)
IMPOSTOR = Writer('controller', '/rhc', b'\x03' * 16)
OTHER_NS = Writer('controller', '/pid', b'\x04' * 16)


def test_locks_the_expected_writer_and_ignores_every_other():
    a = CommandAuthority('controller', '/rhc')
    assert not a.check(CTRL.gid, 1).accepted                 # nothing locked yet
    alarms = a.observe([CTRL, ROGUE, OTHER_NS])
    assert a.locked == CTRL.gid
    assert len(alarms) == 2 and all('second publisher' in m for m in alarms)
    assert a.observe([CTRL, ROGUE, OTHER_NS]) == []           # each alarm once
    assert a.check(CTRL.gid, 1).accepted and a.check(CTRL.gid, 2).accepted
    v = a.check(ROGUE.gid, 3)
    assert not v.accepted and v.alarm
    assert not a.check(ROGUE.gid, 4).alarm                   # repeated: ignored quietly
    assert not a.check(None, 5).accepted                     # no identity: never obeyed


def test_replayed_or_out_of_order_commands_are_refused_with_an_alarm():
    a = CommandAuthority('controller', '/rhc')
    a.observe([CTRL])
    assert a.check(CTRL.gid, 10).accepted
    for seq in (10, 9, 1):
        v = a.check(CTRL.gid, seq)
        assert not v.accepted and v.alarm and 'out-of-order' in v.reason
    assert a.check(CTRL.gid, 11).accepted


def test_an_impostor_present_at_lock_time_means_no_lock():
    a = CommandAuthority('controller', '/rhc')
    alarms = a.observe([CTRL, IMPOSTOR])
    assert a.locked is None and alarms and 'claim to be /rhc/controller' in alarms[0]
    assert not a.check(CTRL.gid, 1).accepted


def test_an_impostor_arriving_later_is_foreign_and_the_lock_holds_until_released():
    a = CommandAuthority('controller', '/rhc')
    a.observe([CTRL])
    assert a.observe([CTRL, IMPOSTOR])                        # alarm
    assert a.locked == CTRL.gid and not a.check(IMPOSTOR.gid, 1).accepted
    a.observe([IMPOSTOR])                                     # the real one is gone
    assert a.locked == CTRL.gid                              # not re-locked by a message
    a.release()                                              # only a lifecycle transition
    a.observe([IMPOSTOR])
    assert a.locked == IMPOSTOR.gid


def test_undiscovered_writers_are_judged_once_their_node_is_known():
    a = CommandAuthority('controller', '/rhc')
    assert a.observe([Writer(UNKNOWN_NODE, '/', CTRL.gid)]) == []
    assert a.locked is None
    a.observe([CTRL])
    assert a.locked == CTRL.gid
