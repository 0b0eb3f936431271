"""Reserve a ROS domain id on this host: one exclusive lock file per id (no ROS).

Two runs on one host that use the same ROS_DOMAIN_ID see each other's nodes (two test
suites, a suite and a launch). As ROS's ``domain_coordinator`` reserves its ids, a holder
keeps an exclusive ``fcntl.flock`` on ``<tempdir>/fluid_ros_domains/<id>.lock`` for as long
as it uses the id. The kernel drops the lock when the holder closes the file or its process
ends, SIGKILL included, so a crashed run never keeps an id. A flock belongs to the open
file, not the process: a second reservation of the same id in one process is refused too.

Owns ``reserve`` and ``Reservation``; imports only ``fluid_ros.errors``.
"""

from __future__ import annotations

import fcntl
import os
import random
import tempfile
import time
from pathlib import Path
from typing import Iterable

from fluid_ros.errors import ParameterError

LOCK_DIR_NAME = 'fluid_ros_domains'     # under tempfile.gettempdir()
POLL_S = 0.1                            # every id taken: the retry period [s]
DEFAULT_TIMEOUT_S = 30.0                # every id taken: how long to wait for one [s]


class NoFreeDomain(ParameterError):
    """Every id of the range stayed held by other runs for the whole timeout.

    A ParameterError: the remedy is an input (a domain id named explicitly), and the
    command line reports it as one line.
    """


def lock_dir() -> Path:
    """The directory of the per-id lock files (shared by every user of the host).

    Returns
    -------
    Path
        ``<tempdir>/fluid_ros_domains`` (``tempfile.gettempdir()``; not created here).
    """
    return Path(tempfile.gettempdir()) / LOCK_DIR_NAME


class Reservation:
    """One held domain id: its open, locked file. Freed by ``release()``, ``with``, or exit.

    Parameters
    ----------
    domain_id : int
        The reserved ROS domain id.
    fd : int
        The descriptor of its lock file, locked exclusively; the reservation owns it
        (``release()`` closes it).
    """

    def __init__(self, domain_id: int, fd: int) -> None:
        self.domain_id = domain_id
        self._fd: int | None = fd

    @property
    def held(self) -> bool:
        return self._fd is not None

    def release(self) -> None:
        """Free the id (closing the file drops the lock); a second call does nothing."""
        fd, self._fd = self._fd, None
        if fd is not None:
            os.close(fd)

    def __enter__(self) -> Reservation:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()

    def __repr__(self) -> str:
        return f'Reservation({self.domain_id}, {"held" if self.held else "released"})'


def _try_lock(path: Path) -> int | None:
    """The fd of ``path`` locked exclusively, or None if another open file holds it."""
    # read-only is enough for flock, and opens a file another user created (mode 0644)
    fd = os.open(path, os.O_RDONLY | os.O_CREAT | os.O_CLOEXEC, 0o666)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        return None
    except BaseException:
        os.close(fd)
        raise
    return fd


def _pause(seconds: float) -> None:
    """Wait between rounds while every id is taken (a seam for the tests)."""
    time.sleep(seconds)


def _make_lock_dir() -> Path:
    d = lock_dir()
    if not d.is_dir():
        d.mkdir(mode=0o1777, exist_ok=True)
        try:
            d.chmod(0o1777)         # every user may add ids (umask narrowed the mode)
        except OSError:
            pass                    # another user's directory: it set its own mode
    return d


def reserve(lo: int = 1, hi: int = 101, exclude: Iterable[int] = (),
            timeout_s: float = DEFAULT_TIMEOUT_S) -> Reservation:
    """Reserve a free domain id in [lo, hi] (not in ``exclude``), tried in random order.

    Non-blocking per id; while every id is held elsewhere, retries every ``POLL_S`` until
    ``timeout_s`` [s] has passed, then raises ``NoFreeDomain``. Random order, so that
    concurrent runs seldom race for the same id (the lock settles any race).

    Parameters
    ----------
    lo, hi : int, optional
        The range of ids, both included. Default [1, 101].
    exclude : Iterable[int], optional
        Ids not to reserve. Default none.
    timeout_s : float, optional
        How long [s] to retry while every id is held. Default ``DEFAULT_TIMEOUT_S``.

    Returns
    -------
    Reservation
        The held id.

    Raises
    ------
    ParameterError
        When no id is left in [lo, hi] once ``exclude`` is taken out.
    NoFreeDomain
        When every id stayed held by other runs for ``timeout_s``.
    """
    skip = set(exclude)
    ids = [i for i in range(lo, hi + 1) if i not in skip]
    if not ids:
        raise ParameterError(f'no ROS domain id to reserve in [{lo}, {hi}] '
                             f'without {sorted(skip)}')
    d = _make_lock_dir()
    rng = random.SystemRandom()
    deadline = time.monotonic() + timeout_s
    while True:
        rng.shuffle(ids)
        for i in ids:
            fd = _try_lock(d / f'{i}.lock')
            if fd is not None:
                return Reservation(i, fd)
        if time.monotonic() >= deadline:
            raise NoFreeDomain(f'no free ROS domain id in [{lo}, {hi}] on this host after '
                               f'{timeout_s:g} s: every one is held by another run (lock '
                               f'files in {d}); name one with --domain-id or ROS_DOMAIN_ID')
        _pause(POLL_S)
