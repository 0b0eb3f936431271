"""Single-threaded BLAS in every fluid_ros process: CLI, nodes, trial workers, tests, benchmarks.

Our linear algebra is tiny (N ≈ 24). On a small shared machine BLAS worker threads only
spin against each other and the DDS threads: measured, the RHC loop's lockstep session
took 3.0 s with them and 0.37 s without, and `fluid-ros simulate` 10.9–16.7 s against
3.1–3.3 s. Environment variables act only before numpy loads its BLAS, so
:func:`single_thread` also limits an already-loaded BLAS through threadpoolctl. A value
the user set explicitly (``OPENBLAS_NUM_THREADS`` …) wins.
"""

from __future__ import annotations

import os
from typing import MutableMapping

VARS = ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', 'MKL_NUM_THREADS')
_limited = False


def set_env(env: MutableMapping[str, str] | None = None) -> None:
    """One BLAS thread for processes started with ``env`` (default: this one's children).

    Sets each of ``VARS`` to ``'1'`` unless it is already set (a value the user set wins).

    Parameters
    ----------
    env : MutableMapping[str, str] or None, optional
        The environment to change in place, e.g. one passed to a subprocess. Default
        None: ``os.environ``, which this process's children inherit.
    """
    env = os.environ if env is None else env
    for var in VARS:
        env.setdefault(var, '1')


def single_thread() -> None:
    """Limit this process's BLAS to the configured thread count (1 unless the user set one).

    Idempotent and cheap after the first call (a trial worker calls it per patient).
    """
    global _limited
    if _limited:
        return
    set_env()
    from threadpoolctl import threadpool_limits
    try:
        n = max(1, int(os.environ['OPENBLAS_NUM_THREADS']))
    except ValueError:
        n = 1
    threadpool_limits(limits=n, user_api='blas')
    _limited = True
