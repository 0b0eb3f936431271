"""Fast DDS shared-memory segments a launch leaves behind, reclaimed (Linux; no rclpy).

Under ``LOCALHOST`` discovery rmw_fastrtps gives each DDS participant a segment
``/dev/shm/fastdds_<16 hex>`` and a lock file ``<segment>_el``. The participant takes an
exclusive ``flock`` on the lock file before it creates the segment, and holds it for as
long as its process lives; it removes both when it is destroyed. A node that ends
without destroying its participant (its DDS teardown hung and it ended by
``graph.TEARDOWN_HUNG_SIGNAL``, or the launcher had to SIGKILL it) leaves both for good,
each time: a bench that launches all day fills ``/dev/shm``. A segment whose lock file
nobody holds has no owner alive (the test Fast DDS's own ``fastdds shm clean`` applies);
the launcher removes those that appeared while it ran, once its nodes have ended.
"""

from __future__ import annotations

import errno
import fcntl
import os
import re

SHM_DIR = '/dev/shm'
_SEGMENT = re.compile(r'^fastdds_[0-9a-z]{16}$')    # not fastdds_port*: ports are reused


def segments(shm_dir: str = SHM_DIR) -> frozenset[str]:
    """The participants' segment names in ``shm_dir`` (empty where there is none).

    Parameters
    ----------
    shm_dir : str, optional
        The shared-memory directory. Default ``SHM_DIR``.

    Returns
    -------
    frozenset of str
        The names ``fastdds_<16 hex>`` in it; empty if it cannot be listed.
    """
    try:
        return frozenset(f for f in os.listdir(shm_dir) if _SEGMENT.match(f))
    except OSError:
        return frozenset()


def owned(name: str, shm_dir: str = SHM_DIR) -> bool:
    """Whether a live process holds the lock of segment ``name`` (a missing lock: no).

    Parameters
    ----------
    name : str
        The segment's name (its lock file is ``<name>_el``).
    shm_dir : str, optional
        The shared-memory directory. Default ``SHM_DIR``.

    Returns
    -------
    bool
        True if the lock file is locked by another open file; False if it is missing or
        free (taken and dropped again at once).

    Raises
    ------
    OSError
        When the lock file cannot be opened other than for being missing, or ``flock``
        fails other than for the lock being held.
    """
    try:
        fd = os.open(os.path.join(shm_dir, name + '_el'), os.O_RDONLY)
    except FileNotFoundError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError as exc:
        if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN):
            return True
        raise
    finally:
        os.close(fd)            # and with it our lock, if we got it
    return False


def reclaim(before: frozenset[str], shm_dir: str = SHM_DIR) -> list[str]:
    """Remove the segments new since ``before`` that no live process owns; their names.

    A participant locks before it creates its segment, so one being created is never
    taken for a leftover; one being destroyed right now may be removed twice (harmless).

    Parameters
    ----------
    before : frozenset of str
        The segments there were before the launch (:func:`segments`).
    shm_dir : str, optional
        The shared-memory directory. Default ``SHM_DIR``.

    Returns
    -------
    list of str
        The removed segments' names, sorted (each with its lock file).
    """
    gone = []
    for name in sorted(segments(shm_dir) - before):
        if owned(name, shm_dir):
            continue
        for f in (name, name + '_el'):
            try:
                os.remove(os.path.join(shm_dir, f))
            except FileNotFoundError:
                pass
        gone.append(name)
    return gone
