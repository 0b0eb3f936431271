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
    """Silence C-level stdout (fd 1): solver banners must not corrupt JSON output."""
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


class DaqpSolver:
    """DAQP's own dense API behind the call signature of a CasADi conic function.

    DAQP factorises H at set-up (most of its time), and a receding horizon sees the
    same H again at the same horizon, target and urgency (``key``): one workspace is
    kept per key (bounded LRU), and each solve only updates f and the bounds. The warm
    start is the previous solve's active set (DAQP's ``sense`` flags: 1 active, +2 at
    the lower bound, 5 equality), whatever its key. A call without ``x0`` (the first
    solve, the cold retry) starts from no active set and a fresh workspace for its key.
    """

    ACTIVE, LOWER, EQUALITY = 1, 2, 5
    MAX_MODELS = 256

    def __init__(self, n: int) -> None:
        self.n = n
        self._models: OrderedDict[Any, tuple[Any, NDArray[np.int32]]] = OrderedDict()
        self._a: FloatArray | None = None
        self._active: NDArray[np.int32] | None = None
        self._stats: dict[str, Any] = {}

    def __call__(self, h: FloatArray, g: FloatArray, a: FloatArray, lba: FloatArray,
                 uba: FloatArray, lbx: FloatArray, ubx: FloatArray,
                 x0: FloatArray | None = None, key: Any = None,
                 lo: FloatArray | None = None, hi: FloatArray | None = None,
                 **_warm: Any) -> dict[str, Any]:
        # DAQP's bounds: simple bounds first, then the rows of A (given stacked, or built)
        bl = np.concatenate([lbx, lba]) if lo is None else lo
        bu = np.concatenate([ubx, uba]) if hi is None else hi
        sense = self._sense(bl, bu)
        self._adopt(a)
        if x0 is None:                  # cold: no active set, a fresh workspace
            self._active = None
            self._models.pop(key, None)
        warm = sense if self._active is None else np.maximum(sense, self._active)
        entry = self._models.get(key) if key is not None else None
        if entry is None or entry[1].tobytes() != sense.tobytes():
            model = self._setup(h, g, a, bu, bl, sense, warm, key)
        else:
            model = entry[0]
            self._models.move_to_end(key)
            model.update(f=np.array(g, dtype=np.float64), bupper=bu, blower=bl, sense=warm)
        x, fval, flag, info = model.solve()
        lam = np.asarray(info['lam'])
        self._active = ((lam != 0.0) * self.ACTIVE + (lam < 0.0) * self.LOWER).astype(np.int32)
        self._stats = {'success': flag >= 1, 'return_status': _DAQP_EXIT.get(flag, str(flag)),
                       'iter_count': info['iterations']}
        return {'x': x, 'cost': fval, 'lam_x': lam[:self.n], 'lam_a': lam[self.n:]}

    def _setup(self, h: FloatArray, g: FloatArray, a: FloatArray, bu: FloatArray,
               bl: FloatArray, sense: NDArray[np.int32], warm: NDArray[np.int32],
               key: Any) -> Any:
        model = daqp.Model()
        model.settings = {'primal_tol': 1e-9}
        # DAQP takes writable C buffers; the transcription's H and A are read-only
        model.setup(np.array(h, dtype=np.float64, order='C'), np.array(g, dtype=np.float64),
                    np.array(a, dtype=np.float64, order='C'), bu, bl, warm)
        if key is not None:
            self._models[key] = (model, sense)
            if len(self._models) > self.MAX_MODELS:
                self._models.popitem(last=False)
        return model

    def _sense(self, bl: FloatArray, bu: FloatArray) -> NDArray[np.int32]:
        """DAQP's constraint types: equality where the bounds coincide, else inequality."""
        return (bl == bu).astype(np.int32) * self.EQUALITY

    def _adopt(self, a: FloatArray) -> None:
        """Another transcription (another A): no workspace and no active set applies."""
        if a is not self._a:
            self._models.clear()
            self._a, self._active = a, None

    def prepare(self, qp: dict[str, Any]) -> None:
        """Set up (factorise) the workspace of ``qp['key']`` ahead of its first solve."""
        if qp['key'] in self._models:
            return
        self._adopt(qp['a'])
        sense = self._sense(qp['lo'], qp['hi'])
        self._setup(qp['h'], qp['g'], qp['a'], qp['hi'], qp['lo'], sense, sense, qp['key'])

    def stats(self) -> dict[str, Any]:
        """As ``casadi.Function.stats()``: success, return_status, iter_count."""
        return self._stats


def make_solver(n: int, m: int, name: str) -> ca.Function | DaqpSolver:
    """DAQP, or a CasADi conic (QP) function for dense H (n×n) and A (m×n)."""
    if name == 'daqp':
        return DaqpSolver(n)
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
    """

    def __init__(self, a: FloatArray, name: str) -> None:
        self.name = name
        self._a = a
        self._c_all = np.vstack([np.eye(a.shape[1]), a])
        self._c_all.setflags(write=False)
        n, m = a.shape[1], a.shape[0]
        with quiet_stdout():   # qpOASES prints a licence banner on first use
            self._fn = make_solver(n, m, name)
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

        ``qp`` has h, g, a, lo, hi (stacked bounds of [x; Ax]), lbx/ubx/lba/uba (views
        of them, for CasADi) and key (what H depends on: DAQP keeps one factorisation
        per key).
        """
        args: dict[str, Any] = {k: qp[k] for k in ('h', 'g', 'a', 'lba', 'uba', 'lbx', 'ubx')}
        if warm_start and self._warm is not None:
            args['x0'] = self._warm
            args['lam_a0'], args['lam_x0'] = self._lam_a, self._lam_x
        solver = self.name
        try:
            sol, x = self._solve_checked(self._fn, args, qp)
        except SolverFailure as first:
            # A working set from a different problem (e.g. before the urgency rule changed
            # the cost) can exhaust qpOASES' recalculations: a cold retry; then the same QP
            # with IPOPT (interior point: no working set). Every answer is verified.
            for k in ('x0', 'lam_a0', 'lam_x0'):
                args.pop(k, None)
            try:
                sol, x = self._solve_checked(self._fn, args, qp)
            except SolverFailure:
                if self.name == 'ipopt':
                    raise
                if self._backup is None:
                    self._backup = make_solver(self._a.shape[1], self._a.shape[0], 'ipopt')
                sol, x = self._solve_checked(self._backup, args, qp)
                solver = f'ipopt (after {first})'
        self._warm = x
        self._lam_a = np.asarray(sol['lam_a']).ravel()
        self._lam_x = np.asarray(sol['lam_x']).ravel()
        return x, float(sol['cost']), solver

    def _solve_checked(self, fn: ca.Function | DaqpSolver, args: dict[str, Any],
                       qp: dict[str, Any]) -> tuple[dict[str, Any], FloatArray]:
        extra = ({k: qp[k] for k in ('key', 'lo', 'hi')} if isinstance(fn, DaqpSolver)
                 else {})
        try:
            sol = fn(**args, **extra)
        except (RuntimeError, ValueError) as exc:   # some raise instead of flagging
            raise SolverFailure(f'{self.name}: {exc}') from exc
        x = np.asarray(sol['x']).ravel()
        self.verify(fn.stats(), x, qp)
        return sol, x

    def verify(self, stats: dict[str, Any], x: FloatArray, qp: dict[str, Any]) -> None:
        """Independent verification: plugins do not all flag failure reliably."""
        if not stats.get('success', False):
            raise SolverFailure(f"{self.name}: {stats.get('return_status', 'failed')}")
        if not np.isfinite(x).all():
            raise SolverFailure(f'{self.name}: non-finite solution')
        # [x; Ax] against the stacked bounds (one product for this structure's A)
        g = self._c_all @ x if qp['a'] is self._a else np.concatenate([x, qp['a'] @ x])
        lo, hi = qp['lo'], qp['hi']
        viol = max(0.0, float((lo - g).max()), float((g - hi).max()))
        if viol > VIOLATION_TOL:
            raise SolverFailure(f'{self.name}: constraint violation {viol:.3g}')
