"""Who may command the pump: one locked publisher, in-order messages (no ROS here).

The pump executes a command only if it comes from *its* controller. Identity is the
DDS writer GID that rclpy hands to a subscription callback (``MessageInfo``), matched
against the graph: the node named ``expected_node`` in the pump's namespace. The first
such writer the pump sees while active is **locked**; from then on

* a message from any other writer is ignored and raises an alarm (a second publisher,
  an impostor with the controller's name, ``fluid-ros replay``);
* a message whose DDS publication sequence number is not above the last accepted one
  is ignored and raises an alarm (replayed or out of order);
* the lock is released only by the pump's lifecycle (deactivate → activate), never by
  a message: a restarted controller is a new writer and must be admitted on purpose.

A message can arrive before the graph names its writer (DDS matches writer and reader
before the writer's node information reaches the pump): its verdict is *pending* — not
obeyed, judged again once the graph has named the writer (:meth:`CommandAuthority.check`),
for at most a short hold (the pump node's); then it is ignored with an alarm
(:meth:`CommandAuthority.give_up`). Without this, the loop's first command could be lost
to that race, and a lockstep loop would wait for it until its timeout.

Without DDS security anyone can *claim* a name; what this catches is every publisher
that is not the one locked, and every impostor that exists when the lock is taken (two
writers with the expected name → no lock, alarm, the pump stays safe).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable

# What the ROS graph reports for an endpoint whose node is not discovered yet.
UNKNOWN_NODE = '_NODE_NAME_UNKNOWN_'


@dataclass(frozen=True)
class Writer:
    """A publisher on the command topic, as the graph reports it."""

    node_name: str
    namespace: str
    gid: bytes


@dataclass(frozen=True)
class Verdict:
    """Whether one command may reach the pump; ``alarm`` is set for a new violation."""

    accepted: bool
    reason: str = ''
    alarm: bool = False
    pending: bool = False       # the graph has not named the writer yet: judge it again


class CommandAuthority:
    """Locks the pump to one writer and checks every command against it.

    Parameters
    ----------
    expected_node : str
        The controller node's name (``pump.command_source``): the only writer obeyed is
        the one of that name in ``namespace``.
    namespace : str
        The pump's namespace, e.g. ``'/rhc'``.

    Raises
    ------
    ValueError
        When ``expected_node`` is empty.
    """

    def __init__(self, expected_node: str, namespace: str) -> None:
        if not expected_node:
            raise ValueError('pump.command_source: must name the controller node')
        self.expected_node = expected_node
        self.namespace = namespace
        self.locked: bytes | None = None
        self.last_seq: int | None = None
        self.ignored = 0
        self.named: set[bytes] = set()      # the writers the graph named at the last observe
        self._alarmed: set[tuple[bytes, str]] = set()

    @property
    def who(self) -> str:
        return f"{self.namespace.rstrip('/')}/{self.expected_node}"

    def release(self) -> None:
        """Forget the lock (the pump was deactivated)."""
        self.locked, self.last_seq = None, None

    def observe(self, writers: Iterable[Writer]) -> list[str]:
        """Look at the writers on the command topic: lock if possible; new alarms.

        Returns one message per writer that is not (or cannot be) the locked one, the
        first time it is seen.
        """
        # a writer whose node is not discovered yet is judged once it is (its messages are
        # pending meanwhile: check)
        writers = [w for w in writers if w.node_name != UNKNOWN_NODE]
        self.named = {w.gid for w in writers}
        expected = [w for w in writers
                    if w.node_name == self.expected_node and w.namespace == self.namespace]
        alarms = []
        if self.locked is None:
            if len(expected) == 1:
                self.locked = expected[0].gid
            elif len(expected) > 1:
                for w in expected:
                    alarms += self._alarm(w.gid, 'ambiguous', f'{len(expected)} writers '
                                          f'claim to be {self.who}: none is obeyed')
        for w in writers:
            if w.gid != self.locked and not (self.locked is None and w in expected):
                name = f"{w.namespace.rstrip('/')}/{w.node_name}"
                alarms += self._alarm(w.gid, 'foreign', f'second publisher on the topic: {name} '
                                      + ('(an impostor: only the locked writer of that name is '
                                         'obeyed)' if w in expected else
                                         f'(only {self.who} is obeyed)'))
        return alarms

    def check(self, gid: bytes | None, seq: int | None) -> Verdict:
        """Whether a command from writer ``gid`` with sequence number ``seq`` is obeyed.

        Pending (not obeyed, not counted, no alarm) while the graph has not named ``gid``.
        """
        if gid is not None and gid != self.locked and gid not in self.named:
            return Verdict(False, 'writer not named by the ROS graph yet', pending=True)
        if self.locked is None:
            return self._ignore(gid, 'unlocked', f'no controller locked yet ({self.who} '
                                'not seen alone on the topic)')
        if gid != self.locked:
            return self._ignore(gid, 'command', f'command from a writer other than {self.who}')
        if seq is not None:
            if self.last_seq is not None and seq <= self.last_seq:
                return self._ignore(gid, f'seq{seq}', f'replayed or out-of-order command '
                                    f'(sequence {seq} after {self.last_seq})', always=True)
            self.last_seq = seq
        return Verdict(True)

    def give_up(self, gid: bytes | None, held_s: float) -> Verdict:
        """A pending command whose writer the graph did not name within ``held_s``: ignored."""
        return self._ignore(gid, 'unnamed', f'writer not named by the ROS graph within '
                            f'{held_s:g} s')

    def _ignore(self, gid: bytes | None, kind: str, reason: str,
                always: bool = False) -> Verdict:
        self.ignored += 1
        alarm = always or (gid or b'', kind) not in self._alarmed
        self._alarmed.add((gid or b'', kind))
        return Verdict(False, reason, alarm)

    def _alarm(self, gid: bytes, kind: str, message: str) -> list[str]:
        if (gid, kind) in self._alarmed:
            return []
        self._alarmed.add((gid, kind))
        return [message]


def controller_alive(locked: bytes | None, alive_count: int,
                     leased: set[bytes]) -> bool | None:
    """Whether the locked command writer is alive, from what DDS and the graph tell.

    DDS reports only how many matched writers are alive (``alive_count``), never which;
    the graph lists the writers with a lease (``leased``, GIDs). False: none is alive, or
    the locked one has left the graph (a clean exit). True: more writers are alive than
    there are strangers, so the locked one is among them. None: as many alive as
    strangers, so a lapse cannot be attributed (the command watchdog guards then).

    Parameters
    ----------
    locked : bytes or None
        The locked writer's GID (:class:`CommandAuthority`), None if none is locked.
    alive_count : int
        How many matched command writers DDS reports alive.
    leased : set of bytes
        The GIDs of the writers with a lease that the graph lists.

    Returns
    -------
    bool or None
        True, False or None as above; None also while no writer is locked.
    """
    if locked is None:
        return None
    if alive_count <= 0 or locked not in leased:
        return False
    if alive_count > len(leased - {locked}):
        return True
    return None
