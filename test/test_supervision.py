"""The pump supervisor's decisions (pump/supervision.py) on a stand-in pump, time passed in."""

from __future__ import annotations

import re
from pathlib import Path

from fluid_ros.pump import supervision
from fluid_ros.pump.supervision import RETRY_S, Outcome, Phase, Supervision

ROOT = Path(__file__).resolve().parents[1]


class Pump:
    """A lifecycle pump whose answers the test sets; it counts what it was asked."""

    def __init__(self, configures: bool = True, activates: bool = True) -> None:
        self.configures, self.activates = configures, activates
        self.active, self.gone, self.stopped = False, False, None
        self.asked: list[str] = []

    def is_active(self) -> bool:
        return self.active

    def left_lifecycle(self) -> bool:
        return self.gone

    def configure(self) -> bool:
        self.asked.append('configure')
        return self.configures

    def activate(self) -> bool:
        self.asked.append('activate')
        self.active = self.activates
        return self.activates


def ticks(s: Supervision, pump: Pump, t0: float, t1: float, dt: float = 0.1) -> list:
    """Tick every ``dt`` over [t0, t1): what happened, in order."""
    out = []
    for i in range(round((t1 - t0) / dt)):
        t = round(t0 + i * dt, 9)
        r = s.tick(pump, t)
        if r is not None:
            out.append((round(t, 3), r[0]))
    return out


def test_a_healthy_pump_is_configured_then_activated():
    s, pump = Supervision(30.0, True, 0.0), Pump()
    assert ticks(s, pump, 0.0, 1.0) == [(0.0, Outcome.CONFIGURED), (0.1, Outcome.ACTIVATED)]
    assert s.phase is Phase.ACTIVE and pump.asked == ['configure', 'activate']


def test_a_pump_that_never_activates_is_retried_each_second_then_fails_at_the_timeout():
    s, pump = Supervision(5.0, True, 0.0), Pump(activates=False)
    got = ticks(s, pump, 0.0, 10.0)
    assert got[-1] == (5.1, Outcome.TIMEOUT) and s.phase is Phase.FAILED
    tries = [t for t, o in got if o is Outcome.ACTIVATE_REFUSED]
    assert len(tries) == 5 and all(abs(b - a - RETRY_S) < 0.11 for a, b in zip(tries, tries[1:]))
    assert s.tick(pump, 11.0) is None                  # failed is terminal: nothing more asked
    assert s.message(Outcome.TIMEOUT) == 'pump not active after 5 s'


def test_a_pump_that_refuses_to_configure_fails_at_once():
    s, pump = Supervision(30.0, True, 0.0), Pump(configures=False)
    assert ticks(s, pump, 0.0, 2.0) == [(0.0, Outcome.CONFIGURE_REFUSED)]
    assert s.phase is Phase.FAILED and pump.asked == ['configure']


def test_a_device_fault_is_resumed_once_healthy_and_never_times_out():
    s, pump = Supervision(5.0, True, 0.0), Pump()
    ticks(s, pump, 0.0, 0.5)
    pump.active, pump.activates = False, False          # a device fault at t = 0.5
    got = ticks(s, pump, 0.5, 20.0)
    assert got[0] == (0.5, Outcome.FAULT_RESUME) and s.faults == 1
    assert Outcome.TIMEOUT not in [o for _, o in got]   # the start-up timeout is start-up's
    pump.activates = True
    assert ticks(s, pump, 20.0, 21.5)[-1][1] is Outcome.ACTIVATED and s.phase is Phase.ACTIVE


def test_a_fault_without_resume_holds_the_pump_and_asks_nothing_more():
    s, pump = Supervision(5.0, False, 0.0), Pump()
    ticks(s, pump, 0.0, 0.5)
    pump.active = False
    assert ticks(s, pump, 0.5, 10.0) == [(0.5, Outcome.FAULT_HOLD)]
    assert s.phase is Phase.HELD and pump.asked == ['configure', 'activate']


def test_a_pump_stopped_on_its_stop_topic_is_never_reactivated():
    s, pump = Supervision(30.0, True, 0.0), Pump(activates=False)
    ticks(s, pump, 0.0, 0.5)
    pump.stopped = 'pump/stop'
    got = ticks(s, pump, 0.5, 40.0)
    assert got == [(1.1, Outcome.STOPPED)] and s.phase is Phase.HELD


def test_a_pump_that_leaves_the_lifecycle_fails_the_supervisor():
    s, pump = Supervision(30.0, True, 0.0), Pump()
    ticks(s, pump, 0.0, 0.5)
    pump.active, pump.gone = False, True
    assert ticks(s, pump, 0.5, 1.0) == [(0.5, Outcome.LEFT_LIFECYCLE)]
    assert s.phase is Phase.FAILED


def test_the_pumps_doc_holds_the_supervisors_table():
    text = (ROOT / 'msg_docs' / 'architecture.md').read_text(encoding='utf-8')
    section = text.split('### The pump supervisor', 1)[1].split('\n### ', 1)[0]
    doc = {(m[0], m[1]): m[2] for m in
           re.findall(r'^\| `(\w+)` \| `([a-z ,]+)` \| `(\w+)` \|', section, flags=re.M)}
    assert doc == {(p.name, o.value): n.name for (p, o), n in supervision.TRANSITIONS.items()}
