"""A launch's node processes: the running graph, and how it is stopped (pumps first).

No rclpy here: processes, signals and exit statuses. ``Graph`` is what
``graph.launcher.start`` returns; :func:`stop` ends a loop or the whole graph.
"""

from __future__ import annotations

import signal
import subprocess
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

from fluid_ros import graph
from fluid_ros.graph import shm
from fluid_ros.graph.spawn import POLL_S, Forked


@dataclass
class Proc:
    """One node process."""

    name: str
    popen: subprocess.Popen | Forked
    log: Path
    stopped_by_us: bool = False

    @property
    def loop(self) -> str:
        """The loop (controller name) this node belongs to."""
        return self.name.split('/', 1)[0]

    @property
    def role(self) -> str:
        """The process's name in its loop (graph.loop_processes), e.g. ``pump``."""
        return self.name.split('/', 1)[-1]


@dataclass
class Graph:
    """A running graph."""

    out: Path
    procs: list[Proc] = field(default_factory=list)
    stoppers: list[threading.Thread] = field(default_factory=list)   # stop_in_background
    shm_before: frozenset[str] = field(default_factory=shm.segments)   # graph/shm.py
    reclaimed: list[str] = field(default_factory=list)    # segments its nodes left behind

    def alive(self, names: Sequence[str] | None = None) -> list[Proc]:
        return [p for p in self.procs if (names is None or p.name in names)
                and p.popen.poll() is None]

    def loops(self) -> list[str]:
        """The control loops (a live view is not one: it ends with the last loop)."""
        return list(dict.fromkeys(p.loop for p in self.procs
                                  if p.role == graph.PATIENT))


RECORDER_DRAIN_TIMEOUT_S = 15.0


def stop(g: Graph, grace_s: float = 5.0, loop: str | None = None,
         drain: bool = False) -> None:
    """SIGINT, then SIGTERM, then SIGKILL whatever still runs (of ``loop``); the pumps first.

    The actuator stops first (its last words are STP), so nothing after the session —
    e.g. the pump's safe state when its controller exits — is dosed or recorded. The
    recorders go last; with ``drain`` (the session ended) each is first given time to
    finish on its own, once its queue is drained. Stopping the whole graph first waits for
    the loops already being stopped (:func:`stop_in_background`).

    Parameters
    ----------
    g : Graph
        The running graph.
    grace_s : float, optional
        How long [s] the pumps, then the other nodes, then the recorders each get after
        SIGINT before SIGTERM (then 3 s before SIGKILL). Default 5.0.
    loop : str, optional
        The loop to stop; None (the default): the whole graph, whose shared-memory
        segments left behind are then reclaimed (``g.reclaimed``, graph/shm.py).
    drain : bool, optional
        Whether the session ended: each recorder is first given up to
        ``RECORDER_DRAIN_TIMEOUT_S`` [s] to end on its own. Default False.
    """
    if loop is None:
        for t in g.stoppers:
            t.join()
    mine = [p for p in g.procs if loop is None or p.loop == loop]
    pumps = [p.name for p in mine if p.role == graph.PUMP]
    recorders = [p.name for p in mine if p.role == graph.RECORDER]
    others = [p.name for p in mine if p.name not in pumps and p.name not in recorders]
    _stop(g, pumps, grace_s)
    _stop(g, others, grace_s)
    # a recorder ends itself once the session end is in and its queue is drained
    # (nodes/recorder.py); only one that does not is stopped
    deadline = time.monotonic() + (RECORDER_DRAIN_TIMEOUT_S if drain else 0.0)
    while g.alive(recorders) and time.monotonic() < deadline:
        time.sleep(POLL_S)
    _stop(g, recorders, grace_s)
    if loop is None and not g.alive():
        g.reclaimed += shm.reclaim(g.shm_before)


def stop_in_background(g: Graph, loop: str, drain: bool = True) -> None:
    """Stop one loop (:func:`stop`) in a thread of its own.

    Its nodes' teardown takes a few tenths of a second; meanwhile the launcher goes on
    watching the other loops, and reads the finished bags. The thread is kept in
    ``g.stoppers``, so that stopping the whole graph waits for it.

    Parameters
    ----------
    g : Graph
        The running graph.
    loop : str
        The loop to stop.
    drain : bool, optional
        Whether its session ended (:func:`stop`). Default True.
    """
    t = threading.Thread(target=stop, args=(g,), kwargs={'loop': loop, 'drain': drain},
                         name=f'stop {loop}')
    t.start()
    g.stoppers.append(t)


def _stop(g: Graph, names: Sequence[str] | None, grace_s: float) -> None:
    for sig, wait in ((signal.SIGINT, grace_s), (signal.SIGTERM, 3.0), (signal.SIGKILL, 2.0)):
        live = g.alive(names)
        if not live:
            return
        if sig != signal.SIGINT:    # they ignored SIGINT: their stacks into their logs first
            _signal(live, signal.SIGUSR1)           # (faulthandler, nodes/process.py)
            time.sleep(0.2)
        _signal(live, sig)
        deadline = time.monotonic() + wait
        while g.alive(names) and time.monotonic() < deadline:
            time.sleep(POLL_S)


def _signal(procs: Sequence[Proc], sig: int) -> None:
    for p in procs:
        p.stopped_by_us = True
        try:
            p.popen.send_signal(sig)
        except ProcessLookupError:
            pass
