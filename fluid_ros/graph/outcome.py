"""What a launch's nodes ended as: failures, warnings, the tail of a failed node's log.

No rclpy here: it reads exit statuses (graph/processes.py's ``Graph``) and log files.
"""

from __future__ import annotations

import os
import re
import signal
from pathlib import Path
from typing import TYPE_CHECKING

from fluid_ros import graph
from fluid_ros.graph import shm

if TYPE_CHECKING:
    from fluid_ros.graph.processes import Graph


def failures(g: Graph) -> list[str]:
    """Nodes that failed: non-zero exit, or needed more than SIGINT to stop.

    An exit by SIGINT, or by ``graph.TEARDOWN_HUNG_SIGNAL`` (a clean finish whose DDS
    teardown hung: :func:`warnings`), is not a failure; a node still running is.

    Parameters
    ----------
    g : Graph
        The launch's graph, its processes ended.

    Returns
    -------
    list of str
        One line per failed node: its name and what it ended as (exit status and log, and
        the log's tail: :func:`log_tail`); empty if none failed.
    """
    bad = []
    for p in g.procs:
        rc = p.popen.returncode
        if rc is None:
            bad.append(f'{p.name}: still running')
        elif rc not in (0, -signal.SIGINT, -graph.TEARDOWN_HUNG_SIGNAL) \
                and not (p.stopped_by_us and rc == 0):
            why = ' (it refused an intrusion: see the ERROR "intrusion refused" lines)' \
                if rc == INTRUSION_STATUS else ''
            bad.append(f'{p.name}: exit status {rc}{why} (log: {p.log})' + log_tail(p.log))
    return bad


def warnings(g: Graph) -> list[str]:
    """What ended cleanly but not wholly: hung DDS teardowns, segments left behind.

    A node whose work ended cleanly but whose teardown hung (nodes/process.run); the
    shared-memory segments of nodes that ended without destroying their participant,
    removed by :func:`stop` (graph/shm.py).

    Parameters
    ----------
    g : Graph
        The launch's graph, its processes ended.

    Returns
    -------
    list of str
        One line per hung teardown, then one for the reclaimed segments if any; empty if
        there is nothing to warn of.
    """
    hung = [f'{p.name}: its DDS teardown hung after a clean finish; ended without it '
            f'(stacks in {p.log})' for p in g.procs
            if p.popen.returncode == -graph.TEARDOWN_HUNG_SIGNAL]
    left = [f'{len(g.reclaimed)} Fast DDS shared-memory segment(s) left in {shm.SHM_DIR} '
            f'by nodes that ended without destroying their participant: removed '
            f'({", ".join(g.reclaimed)})'] if g.reclaimed else []
    return hung + left


INTRUSION_STATUS = 4    # nodes/common.EXIT_INTRUSION (no rclpy here)
LOG_TAIL_LINES = 60     # a failed node's stacks (faulthandler) fit, so CI output shows them


def log_tail(path: Path, lines: int = LOG_TAIL_LINES) -> str:
    """The last ``lines`` of a node's log, each on its own indented line ('' if none).

    Parameters
    ----------
    path : Path
        The log file.
    lines : int, optional
        How many lines, at most (only the last ``200 * lines`` bytes are read). Default
        ``LOG_TAIL_LINES``.

    Returns
    -------
    str
        Each line on a new line, indented as ``    | line``; ``''`` if the log is empty or
        cannot be read.
    """
    try:
        with open(path, 'rb') as f:
            f.seek(0, os.SEEK_END)
            f.seek(max(0, f.tell() - 200 * lines))
            tail = f.read().decode('utf-8', 'replace').splitlines()[-lines:]
    except OSError:
        return ''
    return ''.join(f'\n    | {line}' for line in tail)


def first_error(path: Path) -> str | None:
    """The first ERROR line of a node's log (rclpy's ``[ERROR] [t] [ns.node]: message``).

    For a node that failed before the launcher's monitor heard it on /diagnostics (its
    writer had not matched yet): ``node: message``, or None if the log has none.

    Parameters
    ----------
    path : Path
        The node's log file.

    Returns
    -------
    str or None
        ``node: message`` of the first ERROR line, or None.
    """
    try:
        with open(path, encoding='utf-8', errors='replace') as f:
            for line in f:
                m = re.match(r'\[ERROR\] \[[^]]*\] \[(?:[^].]*\.)?([^]]*)\]: (.*)', line)
                if m:
                    return f'{m.group(1)}: {m.group(2).strip()}'
    except OSError:
        return None
    return None
