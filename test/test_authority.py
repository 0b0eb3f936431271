"""Command authority (core, no ROS): one locked writer, in-order messages; the pump node's hold."""

import time

import pytest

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


def test_a_command_from_a_writer_not_named_yet_is_pending_until_the_graph_names_it():
    """The controller's first command can beat its node's name to the pump.

    Seen in a launch: the command was refused, and the lockstep loop waited 15 s for it.
    """
    a = CommandAuthority('controller', '/rhc')
    a.observe([Writer(UNKNOWN_NODE, '/', CTRL.gid)])
    v = a.check(CTRL.gid, 1)
    assert v.pending and not v.accepted and not v.alarm and a.ignored == 0
    a.observe([CTRL])
    v = a.check(CTRL.gid, 1)                     # judged again: the locked controller's
    assert v.accepted and not v.pending and a.last_seq == 1


def test_a_pending_writer_named_as_a_stranger_is_refused_and_one_never_named_gives_up():
    a = CommandAuthority('controller', '/rhc')
    a.observe([CTRL])
    assert a.check(ROGUE.gid, 1).pending         # not named yet: no verdict
    assert a.observe([CTRL, ROGUE])              # now it is: a second publisher, alarmed
    v = a.check(ROGUE.gid, 2)
    assert not v.accepted and not v.pending
    v = a.give_up(IMPOSTOR.gid, 2.0)             # never named within the hold
    assert not v.accepted and v.alarm and 'within 2 s' in v.reason
    assert a.check(CTRL.gid, 3).accepted         # the lock is untouched by either
    a.observe([])                                # the controller's node left the graph:
    assert a.check(CTRL.gid, 4).accepted         # its late message is still its own


@pytest.mark.ros
def test_the_pump_node_holds_a_command_until_the_graph_names_its_writer(tmp_path, monkeypatch):
    """The node around the authority: held, then obeyed once named; given up after its hold.

    The ROS graph's view of the command topic is played by the test (``guarded.writers``).
    """
    import rclpy
    from rosutil import fresh_domain, params_file
    from std_msgs.msg import Float64

    from fluid_ros.nodes import guarded
    from fluid_ros.nodes import pump as pump_node
    view = [Writer(UNKNOWN_NODE, '/', CTRL.gid)]
    monkeypatch.setattr(guarded, 'writers', lambda node, topic: list(view))
    pf = params_file(tmp_path, pump__command_source='controller', graph__mode='paced')
    rclpy.init(args=['--ros-args', '--params-file', str(pf), '-r', '__ns:=/rhc'],
               domain_id=fresh_domain())       # the default context: the node's own
    try:
        node = pump_node.PumpNode()
        node.trigger_configure()
        node.trigger_activate()

        node.listen_for_commands()
        g = node.commands

        def command(rate: float, seq: int, gid: bytes = CTRL.gid) -> None:
            g._on_message(Float64(data=rate), {'publisher_gid': {'data': list(gid)},
                                               'publication_sequence_number': seq})

        command(12.0, 1)
        assert [h[1] for h in g.held] == [CTRL.gid]
        assert not node.commanded_once and node.rate == 0.0 and g.authority.ignored == 0
        view[:] = [CTRL]                                     # the graph names it now
        g.tick()
        assert g.held == [] and node.commanded_rate == pytest.approx(12.0, abs=0.1)
        assert node.rate == node.commanded_rate
        command(30.0, 2, ROGUE.gid)                          # a stranger, not named yet
        assert [h[1] for h in g.held] == [ROGUE.gid]
        msg, gid, seq, _ = g.held.pop()
        g.judge(msg, gid, seq, time.monotonic() - g.hold_s)  # its hold is over
        assert g.held == [] and g.authority.ignored == 1
        assert node.intrusions == 1       # the controller was locked: a stranger's, alarmed
        assert node.rate == pytest.approx(12.0, abs=0.1)     # still the controller's dose
        node.trigger_deactivate()
        node.destroy_node()
    finally:
        rclpy.shutdown()
