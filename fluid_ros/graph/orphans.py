"""No orphans: a node process ends when the process that started it dies (Linux; no rclpy).

The kernel sends a chosen signal to a process when its parent dies (``prctl`` with
``PR_SET_PDEATHSIG``), SIGKILL of the parent included. The chain of a launch:

* exec-spawned nodes are children of the launcher: each asks for SIGTERM at the launcher's
  death when it starts (:func:`die_with_launcher`, from ``nodes.process.run``);
* the fork server is a child of the launcher: it asks for SIGTERM when it imports this
  module (its preload, ``graph.PRELOAD_MODULES``), if the environment names its parent;
* forked nodes are children of the fork server: each asks for SIGTERM at its death
  (:func:`die_with_parent`, from ``spawn._forked_node``).

SIGTERM ends a node as ``fluid-ros launch`` would: its last words (the pump's stop) said.
Elsewhere than Linux these are no-ops.
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys

PR_SET_PDEATHSIG = 1
ENV = 'FLUID_ROS_LAUNCHER_PID'       # the launcher's pid, in every node's environment


def die_with_parent(sig: int = signal.SIGTERM, parent: int | None = None) -> bool:
    """Have the kernel send ``sig`` to this process when its parent dies; True if set.

    Parameters
    ----------
    sig : int, optional
        The signal to receive. Default SIGTERM.
    parent : int, optional
        The pid the parent must have; if it is no longer the parent once the request is in
        force (it died before), ``sig`` is sent at once. Default None: not checked.

    Returns
    -------
    bool
        True if the request is in force; False elsewhere than Linux or if ``prctl``
        refused it.
    """
    if not sys.platform.startswith('linux'):
        return False
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.prctl(PR_SET_PDEATHSIG, int(sig), 0, 0, 0) != 0:
        return False
    if parent is not None and os.getppid() != parent:
        os.kill(os.getpid(), sig)
    return True


def die_with_launcher(sig: int = signal.SIGTERM) -> bool:
    """:func:`die_with_parent` if this process was started by the launcher named in ``ENV``.

    Parameters
    ----------
    sig : int, optional
        The signal to receive at the launcher's death. Default SIGTERM.

    Returns
    -------
    bool
        True if the request is in force; False if ``ENV`` does not name this process's
        parent, or :func:`die_with_parent` could not set it.
    """
    launcher = os.environ.get(ENV, '')
    if not launcher.isdigit() or int(launcher) != os.getppid():
        return False
    return die_with_parent(sig, int(launcher))


die_with_launcher()    # the fork server (a child of the launcher) imports this module
