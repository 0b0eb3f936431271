"""Dense convex QPs, solved and verified: DAQP's own API on the hot path, CasADi's plugins.

A transcription hands over H, g, the constraint matrix A and the stacked bounds of [x; Ax]
(``lo``, ``hi``); :class:`VerifiedQp` solves, warm-started from the previous answer, and
verifies every answer independently of the solver (success flag, finiteness, every
constraint). On failure it retries cold, then with IPOPT (interior point: no working set);
if that fails too it raises ``SolverFailure`` and the controller takes its documented
fallback. May import ``ocp.problem`` only.
"""

from __future__ import annotations

import contextlib
import os
import sys
from collections import OrderedDict
from typing import Any, Iterator

import casadi as ca
import daqp
import numpy as np
from numpy.typing import NDArray

from fluid_ros.ocp.problem import SolverFailure

FloatArray = NDArray[np.float64]
# 'daqp': DAQP's own Python API (the hot path); the others are CasADi conic plugins
QP_SOLVERS: tuple[str, ...] = ('daqp', 'qpoases', 'osqp', 'hpipm', 'qrqp', 'proxqp')
SOLVERS: tuple[str, ...] = QP_SOLVERS + ('ipopt',)
VIOLATION_TOL = 1e-6     # constraint violation a verified answer may have (scaled units)


@contextlib.contextmanager
def quiet_stdout() -> Iterator[None]:
    """Silence C-level stdout (fd 1): solver banners must not corrupt JSON output.

    A context manager: flushes Python's stdout, points fd 1 at ``os.devnull`` for the
    body and restores it after. Without an fd 1 (e.g. closed) it does nothing.

    Yields
    ------
    None
        Control returns to the ``with`` body while fd 1 is silenced.
    """
    sys.stdout.flush()
    try:
        saved = os.dup(1)
    except OSError:          # no fd 1 (e.g. closed): nothing to silence
        yield
        return
    try:
        with open(os.devnull, 'w') as null:
            os.dup2(null.fileno(), 1)
            yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)


_DAQP_EXIT = {1: 'optimal', 2: 'soft optimal', -1: 'infeasible', -2: 'cycling',
              -3: 'unbounded', -4: 'iteration limit', -5: 'non-convex', -6: 'overdetermined'}


class Workspace:
    """One DAQP workspace (factorised H) and what its solves need to know of it.

    Parameters
    ----------
    model : daqp.Model
        The DAQP model, set up (H factorised).
    eq : bytes
        Which rows of the stacked bounds are equalities (``lo == hi``), as the mask's
        bytes: a workspace serves only solves with the same pattern.
    sense : NDArray[np.int32]
        DAQP's constraint types without an active set (equality rows marked).
    offset : NDArray[np.intp]
        Each row's offset into ``DaqpSolver._SENSE`` (3 on equality rows, else 0).
    """

    __slots__ = ('model', 'eq', 'sense', 'offset', 'solved', 'user')

    def __init__(self, model: Any, eq: bytes, sense: NDArray[np.int32],
                 offset: NDArray[np.intp]) -> None:
        self.model, self.eq, self.sense, self.offset = model, eq, sense, offset
        self.solved = False          # has solved since its set-up
        self.user: object = None     # the solver (its token) that solved in it last


class WorkspacePool:
    """DAQP workspaces by key (bounded LRU), for one constraint matrix A.

    Shared by every :class:`DaqpSolver` of the same QP structure (e.g. every RHC of a
    cohort whose controllers believe the same model: transcription.py), so a factorisation
    is paid once per process, not once per controller. A workspace keeps no state between
    solves that a solve does not reset: each update hands DAQP the constraint types, which
    rebuilds the working set from them (DAQP's update_ldp), so what it solved before for
    another controller does not change an answer.
    """

    MAX_MODELS = 256

    def __init__(self) -> None:
        self.entries: OrderedDict[Any, Workspace] = OrderedDict()
        self.a: FloatArray | None = None

    def adopt(self, a: FloatArray) -> None:
        """Workspaces belong to one A: another A empties the pool."""
        if a is not self.a:
            self.entries.clear()
            self.a = a

    def add(self, key: Any, ws: Workspace) -> None:
        self.entries[key] = ws
        if len(self.entries) > self.MAX_MODELS:
            self.entries.popitem(last=False)


class DaqpSolver:
    """DAQP's own dense API behind the call signature of a CasADi conic function.

    DAQP factorises H at set-up (most of its time), and a receding horizon sees the
    same H again at the same horizon, target and urgency (``key``): one workspace is
    kept per key (a :class:`WorkspacePool`, possibly shared), and each solve only updates f
    and the bounds. The warm start is the previous solve's active set, whatever its key: a
    workspace this solver solved in last still holds it (DAQP's own hot start); another one
    is handed it as ``sense`` flags (1 active, +2 at the lower bound, 5 equality). A call
    without ``x0`` (a controller's first solve) starts from no active set; the cold retry
    after a failure (``fresh``) also from a new workspace for its key.

    The warm start matters where the active set persists: on the 180-min mismatch
    scenario cold starts take 3.8× as many iterations (bench/bench_core.py counts both);
    on the paper scenario the active set changes at every early step and it makes no
    difference.

    Parameters
    ----------
    n : int
        The number of unknowns: the first n multipliers DAQP returns are the bounds' on x
        (``lam_x``), the rest those of Ax (``lam_a``).
    pool : WorkspacePool or None, optional
        Where the workspaces are kept, possibly shared with other solvers of the same A.
        Default None: a pool of its own.
    """

    ACTIVE, LOWER, EQUALITY = 1, 2, 5
    # The warm start's constraint types in two table look-ups: a multiplier's sign class
    # (0: < 0, 1: 0 or −0, 2: > 0 or NaN; searchsorted on these edges) plus 3 on equality rows
    # indexes ``_SENSE``: inactive, active, active at the lower bound, or an equality.
    _SIGN_EDGES = np.array([0.0, np.nextafter(0.0, 1.0)])
    _SENSE = np.array([ACTIVE + LOWER, 0, ACTIVE] + [EQUALITY] * 3, dtype=np.int32)

    def __init__(self, n: int, pool: WorkspacePool | None = None) -> None:
        self.n = n
        self._pool = pool if pool is not None else WorkspacePool()
        self._token = object()                      # marks the workspaces it solved in last
        self._a: FloatArray | None = None
        self._lam: FloatArray | None = None         # the last solve's multipliers
        self._last_key: Any = None
        self._stats: dict[str, Any] = {}

    def __call__(self, h: FloatArray, g: FloatArray, a: FloatArray, lba: FloatArray,
                 uba: FloatArray, lbx: FloatArray, ubx: FloatArray,
                 x0: FloatArray | None = None, key: Any = None,
                 **_warm: Any) -> dict[str, Any]:
        """CasADi's conic signature; :meth:`solve_stacked` with the bounds stacked."""
        return self.solve_stacked(h, np.array(g, dtype=np.float64), a,
                                  np.concatenate([lbx, lba]), np.concatenate([ubx, uba]), key,
                                  cold=x0 is None, fresh=x0 is None)

    def solve_stacked(self, h: FloatArray, g: FloatArray, a: FloatArray, lo: FloatArray,
                      hi: FloatArray, key: Any = None, cold: bool = False,
                      fresh: bool = False) -> dict[str, Any]:
        """Solve with DAQP's bounds layout: [x; Ax] between ``lo`` and ``hi``.

        ``h`` is only read when the key has no workspace yet. ``cold``: no active set;
        ``fresh``: and a new workspace for the key unless its workspace has never solved (a
        prepared one). Otherwise an existing workspace is updated, whoever solved in it: its
        answer is the one a prepared workspace gives (``WorkspacePool``).
        """
        if a is not self._a:
            self._adopt(a)
        eq = lo == hi
        entries = self._pool.entries
        ws = entries.get(key) if key is not None else None
        if cold:
            self._lam = None
            if fresh and ws is not None and ws.solved:
                del entries[key]
                ws = None
        hot = False
        if ws is None or ws.eq != eq.tobytes():
            ws = self._setup(h, g, a, hi, lo, eq, key)
        else:
            entries.move_to_end(key)
            # this solver solved in this workspace last: it still holds that working set
            hot = key == self._last_key and self._lam is not None and ws.user is self._token
        # Every solve updates its workspace, a new one too: an answer does not depend on
        # whether it was set up now, prepared, or solved in (g, lo, hi: fresh arrays, kept)
        if hot:
            ws.model.update(f=g, bupper=hi, blower=lo)
        else:
            ws.model.update(f=g, bupper=hi, blower=lo, sense=self._warm(ws.sense, ws.offset))
        x, fval, flag, info = ws.model.solve()
        ws.solved, ws.user = True, self._token
        lam = self._lam = info['lam']
        self._last_key = key
        self._stats = {'success': flag >= 1, 'return_status': _DAQP_EXIT.get(flag, str(flag)),
                       'iter_count': info['iterations']}
        return {'x': x, 'cost': fval, 'lam_x': lam[:self.n], 'lam_a': lam[self.n:]}

    def _types(self, eq: NDArray[np.bool_]) -> tuple[NDArray[np.int32], NDArray[np.intp]]:
        """DAQP's constraint types without an active set, and ``_SENSE``'s row offsets."""
        return eq.astype(np.int32) * self.EQUALITY, eq.astype(np.intp) * 3

    def _warm(self, sense: NDArray[np.int32], offset: NDArray[np.intp]) -> NDArray[np.int32]:
        """The constraint types with the previous solve's active set marked (warm start).

        Active: a nonzero multiplier; at its lower bound: a negative one; equality rows stay
        equalities.
        """
        lam = self._lam
        if lam is None:
            return sense
        return self._SENSE.take(self._SIGN_EDGES.searchsorted(lam, 'right') + offset)

    def _setup(self, h: FloatArray, g: FloatArray, a: FloatArray, bu: FloatArray,
               bl: FloatArray, eq: NDArray[np.bool_], key: Any) -> Workspace:
        """A workspace for H (factorised now), without an active set; kept under ``key``."""
        sense, offset = self._types(eq)
        model = daqp.Model()
        model.settings = {'primal_tol': 1e-9}
        # DAQP takes writable C buffers; the transcription's H and A are read-only
        model.setup(np.array(h, dtype=np.float64, order='C'), np.array(g, dtype=np.float64),
                    np.array(a, dtype=np.float64, order='C'), bu, bl, sense)
        ws = Workspace(model, eq.tobytes(), sense, offset)
        if key is not None:
            self._pool.add(key, ws)
        return ws

    def _adopt(self, a: FloatArray) -> None:
        """Another transcription (another A): no workspace and no active set applies."""
        self._pool.adopt(a)
        self._a, self._lam, self._last_key = a, None, None

    def prepare(self, qp: dict[str, Any]) -> None:
        """Set up (factorise) the workspace of ``qp['key']`` ahead of its first solve."""
        if qp['a'] is not self._a:
            self._adopt(qp['a'])
        if qp['key'] not in self._pool.entries:
            self._setup(qp['h'], qp['g'], qp['a'], qp['hi'], qp['lo'], qp['lo'] == qp['hi'],
                        qp['key'])

    def stats(self) -> dict[str, Any]:
        """As ``casadi.Function.stats()``: success, return_status, iter_count."""
        return self._stats


def make_solver(n: int, m: int, name: str,
                pool: WorkspacePool | None = None) -> ca.Function | DaqpSolver:
    """DAQP (its workspaces in ``pool``), or a CasADi conic (QP) function for dense H and A.

    Parameters
    ----------
    n : int
        The number of unknowns (H is n × n).
    m : int
        The number of rows of the constraint matrix A (m × n).
    name : str
        The solver, one of ``SOLVERS``: ``'daqp'`` (DAQP's own API), ``'ipopt'`` (CasADi's
        ``nlpsol`` plugin through ``conic``) or a CasADi conic plugin, each with quiet
        output (and tight tolerances for IPOPT and OSQP).
    pool : WorkspacePool or None, optional
        DAQP's workspaces (``'daqp'`` only; ignored otherwise). Default None: a new pool.

    Returns
    -------
    casadi.Function or DaqpSolver
        A :class:`DaqpSolver` for ``'daqp'``, else the CasADi conic function ``'ocp'``.
    """
    if name == 'daqp':
        return DaqpSolver(n, pool)
    sp = {'h': ca.Sparsity.dense(n, n), 'a': ca.Sparsity.dense(m, n)}
    opts: dict[str, Any] = {'print_time': False, 'error_on_fail': False}
    if name == 'ipopt':
        name = 'nlpsol'
        opts.update({'nlpsol': 'ipopt', 'nlpsol_options': {
            'ipopt.print_level': 0, 'ipopt.sb': 'yes', 'print_time': False,
            'ipopt.tol': 1e-10, 'ipopt.hessian_constant': 'yes',
            'ipopt.jac_c_constant': 'yes', 'ipopt.jac_d_constant': 'yes'}})
    elif name == 'qpoases':
        opts.update({'printLevel': 'none', 'sparse': False, 'schur': False,
                     'enableRegularisation': True})
    elif name == 'osqp':
        opts.update({'osqp': {'verbose': False, 'eps_abs': 1e-9, 'eps_rel': 1e-9,
                              'max_iter': 20000, 'polish': True}})
    elif name == 'qrqp':
        opts.update({'print_iter': False, 'print_header': False})
    return ca.conic('ocp', name, sp, opts)


class VerifiedQp:
    """One QP structure (A fixed, n unknowns), solved with a warm start and verified.

    ``C_all`` = [I; A]: the product that checks every constraint of an answer at once.
    A CasADi solver is called once at construction on a dummy QP, with stdout silenced
    (qpOASES prints a licence banner on first use).

    Parameters
    ----------
    a : FloatArray
        The constraint matrix A (m × n), fixed for this structure.
    name : str
        The solver (one of ``SOLVERS``, :func:`make_solver`).
    pool : WorkspacePool or None, optional
        DAQP's workspaces, shared with other VerifiedQps of the same A. Default None: its
        own.
    """

    def __init__(self, a: FloatArray, name: str, pool: WorkspacePool | None = None) -> None:
        self.name = name
        self._a = a
        self._c_all = np.vstack([np.eye(a.shape[1]), a])
        self._c_all.setflags(write=False)
        n, m = a.shape[1], a.shape[0]
        self._fn = make_solver(n, m, name, pool)
        if not isinstance(self._fn, DaqpSolver):   # (a DAQP call would adopt the zero A)
            with quiet_stdout():   # qpOASES prints a licence banner on first use
                self._fn(h=np.eye(n), g=np.zeros(n), a=np.zeros(a.shape), lba=-np.ones(m),
                         uba=np.ones(m), lbx=-np.ones(n), ubx=np.ones(n))
        self._backup: ca.Function | None = None      # IPOPT, built on first need
        self.reset_warm_start()

    def reset_warm_start(self) -> None:
        """Forget the previous solution (e.g. after a fault)."""
        self._warm: FloatArray | None = None
        self._lam_a: FloatArray | None = None
        self._lam_x: FloatArray | None = None

    def prepare(self, qp: dict[str, Any]) -> None:
        """Let DAQP factorise ``qp``'s H ahead of its first solve (others need nothing)."""
        if isinstance(self._fn, DaqpSolver):
            self._fn.prepare(qp)

    def solve(self, qp: dict[str, Any], warm_start: bool = True
              ) -> tuple[FloatArray, float, str]:
        """(x, cost without constant, solver that answered) of a verified optimum.

        ``qp`` has h, g, a, lo, hi (stacked bounds of [x; Ax]) and key (what H depends on:
        DAQP keeps one factorisation per key).
        """
        warm = warm_start and self._warm is not None
        solver = self.name
        try:
            sol, x = self._solve_checked(self._fn, qp, warm)
        except SolverFailure as first:
            # A working set from a different problem (e.g. before the urgency rule changed
            # the cost) can exhaust qpOASES' recalculations: a cold retry; then the same QP
            # with IPOPT (interior point: no working set). Every answer is verified.
            try:
                sol, x = self._solve_checked(self._fn, qp, False, fresh=True)
            except SolverFailure:
                if self.name == 'ipopt':
                    raise
                if self._backup is None:
                    self._backup = make_solver(self._a.shape[1], self._a.shape[0], 'ipopt')
                sol, x = self._solve_checked(self._backup, qp, False)
                solver = f'ipopt (after {first})'
        self._warm = x
        self._lam_a, self._lam_x = sol['lam_a'], sol['lam_x']
        return x, float(sol['cost']), solver

    def _solve_checked(self, fn: ca.Function | DaqpSolver, qp: dict[str, Any],
                       warm: bool, fresh: bool = False) -> tuple[dict[str, Any], FloatArray]:
        try:
            if isinstance(fn, DaqpSolver):      # its own layout: no argument dict to build
                sol = fn.solve_stacked(qp['h'], qp['g'], qp['a'], qp['lo'], qp['hi'],
                                       qp['key'], cold=not warm, fresh=fresh)
                x = sol['x']                    # DAQP's own 1-D float64 array
            else:
                lo, hi, n = qp['lo'], qp['hi'], qp['a'].shape[1]     # CasADi's names
                args = {'h': qp['h'], 'g': qp['g'], 'a': qp['a'], 'lbx': lo[:n], 'ubx': hi[:n],
                        'lba': lo[n:], 'uba': hi[n:]}
                if warm:
                    args.update(x0=self._warm, lam_a0=self._lam_a, lam_x0=self._lam_x)
                sol = fn(**args)
                x = np.asarray(sol['x']).ravel()        # CasADi's DM column
        except (RuntimeError, ValueError) as exc:   # some raise instead of flagging
            raise SolverFailure(f'{self.name}: {exc}') from exc
        self.verify(fn.stats(), x, qp)
        return sol, x

    def verify(self, stats: dict[str, Any], x: FloatArray, qp: dict[str, Any]) -> None:
        """Independent verification: plugins do not all flag failure reliably.

        [x; Ax] against the stacked bounds in one product for this structure's A. A NaN
        or ±inf in x makes the worst violation NaN or inf, so one comparison catches both;
        the message then says which.
        """
        if not stats.get('success', False):
            raise SolverFailure(f"{self.name}: {stats.get('return_status', 'failed')}")
        g = self._c_all @ x if qp['a'] is self._a else np.concatenate([x, qp['a'] @ x])
        viol = float(np.maximum(qp['lo'] - g, g - qp['hi']).max())
        if not viol <= VIOLATION_TOL:
            if not np.isfinite(x).all():
                raise SolverFailure(f'{self.name}: non-finite solution')
            raise SolverFailure(f'{self.name}: constraint violation {viol:.3g}')
