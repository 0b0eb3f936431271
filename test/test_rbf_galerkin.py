import math

import numpy as np
import pytest
from reference import fine_grid_ocp

from fluid_ros.errors import ParameterError
from fluid_ros.ocp.problem import OcpBounds, SolverFailure
from fluid_ros.ocp.rbf_galerkin import RbfGalerkinOcp, TranscriptionSettings
from fluid_ros.ocp.rbf_galerkin.basis import RBF_NAMES
from fluid_ros.ocp.rbf_galerkin.guard import choose_epsilon, interpolation_condition
from fluid_ros.ocp.rbf_galerkin.node_sets import NODE_FAMILIES, nodes
from fluid_ros.ocp.rbf_galerkin.plan import fine_grid_bound_violation
from fluid_ros.run import factory


def solve(paper, **settings):
    p = paper
    ocp = RbfGalerkinOcp(factory.controller_model(p), factory.bounds(p),
                         TranscriptionSettings(**settings), factory.weights(p))
    return ocp, ocp.solve(0.0, np.zeros(2), 0.0, 5000.0, 60.0)


@pytest.fixture(scope='module')
def reference(paper):
    w, b = factory.weights(paper), factory.bounds(paper)
    ref = fine_grid_ocp(factory.controller_model(paper), np.zeros(2), 5000.0, 60.0,
                        b.u_max_ml_min, w.q_track, w.r_rate, w.r_rate_change)
    assert ref['status'] > 0
    return ref


def test_node_families():
    lgl = nodes('lgl', 9)
    assert lgl[0] == -1 and lgl[-1] == 1 and np.all(np.diff(lgl) > 0)
    assert np.allclose(nodes('lg', 7), np.polynomial.legendre.leggauss(7)[0])
    assert np.allclose(nodes('cgl', 5), [-1, -np.sqrt(0.5), 0, np.sqrt(0.5), 1], atol=1e-15)
    assert np.allclose(nodes('equispaced', 3), [-1, 0, 1])
    with pytest.raises(ParameterError):
        nodes('random', 5)


def test_epsilon_guard_respects_kappa():
    tau = nodes('lgl', 24)
    for kappa in (1e4, 1e8, 1e12):
        eps, cond = choose_epsilon('gaussian', tau, kappa)
        assert cond <= kappa
        # one step flatter would break the guard (the guard is tight, not arbitrary)
        assert interpolation_condition('gaussian', tau, eps * 0.9) > kappa
    assert choose_epsilon('gaussian', tau, 1e4)[0] > choose_epsilon('gaussian', tau, 1e10)[0]


def rbf_matrix(name: str, tau: np.ndarray, eps: float) -> np.ndarray:
    """Φ_ij = ρ(ε |τ_i − τ_j|) from the RBFs' textbook definitions (not basis.py)."""
    r2 = (eps * (tau[:, None] - tau[None, :])) ** 2
    return {'gaussian': np.exp(-r2), 'multiquadric': np.sqrt(1.0 + r2),
            'inverse_multiquadric': 1.0 / np.sqrt(1.0 + r2)}[name]


@pytest.mark.parametrize('rbf', RBF_NAMES)
def test_the_guard_never_returns_an_epsilon_above_kappa(rbf):
    """A κ_max that no ε of the guard's grid meets is refused, not silently exceeded."""
    tau = nodes('lgl', 20)
    # numpy's own cond at the guard's first ε (8 / the smallest spacing) is the oracle
    start = 8.0 / np.min(np.diff(np.sort(tau)))
    first = np.linalg.cond(rbf_matrix(rbf, tau, start))
    for kappa in (1.0, 10.0, 1e3, 1e8):
        if first <= kappa:
            assert choose_epsilon(rbf, tau, kappa)[1] <= kappa
        else:
            with pytest.raises(ParameterError, match='rhc.kappa_max'):
                choose_epsilon(rbf, tau, kappa)


def test_default_plan_fidelity_below_one_ml(paper):
    ocp, plan = solve(paper)
    assert plan.fidelity_ml() <= 1.0
    assert ocp.condition_number <= ocp.settings.kappa_max


@pytest.mark.parametrize('rbf', RBF_NAMES)
@pytest.mark.parametrize('family', NODE_FAMILIES)
def test_every_rbf_and_node_family_matches_the_fine_grid_optimum(paper, reference, rbf, family):
    """The OCP optimum agrees with an independent fine-grid solution of the same problem.

    Tolerances: cost within 0.1 %, BV within 2 mL, rate within 1 mL/min (the fine grid
    itself carries O(h²) trapezoid and piecewise-linear control error).
    """
    _, plan = solve(paper, rbf=rbf, node_family=family)
    t = reference['t']
    assert abs(plan.cost - reference['cost']) / reference['cost'] < 1e-3
    assert np.max(np.abs(plan.bv_ml(t) - reference['bv'])) < 2.0
    assert np.max(np.abs(plan.u_ml_min(t) - reference['u'])) < 1.0
    assert plan.fidelity_ml() < 1.0


@pytest.mark.parametrize('family', NODE_FAMILIES)
def test_rate_bounds_hold_on_a_fine_grid(paper, family):
    # Bounds are imposed at nodes and inner points; between them the excursion must stay
    # below the pump's rate resolution (0.1 mL/min), which the pump floors away anyway.
    for n in (8, 16, 24, 32):
        _, plan = solve(paper, node_family=family, n_nodes=n)
        assert fine_grid_bound_violation(plan, factory.bounds(paper), 4001) < 0.1


def test_convergence_is_fast_in_n(paper):
    fid = {n: solve(paper, n_nodes=n)[1].fidelity_ml() for n in (4, 8, 16)}
    assert fid[8] < fid[4] / 10
    assert fid[16] < fid[8] / 10


def test_volume_cap_respected(paper):
    p = dict(paper)
    b = OcpBounds(0.0, p['pump.u_max_ml_min'], 1200.0)
    ocp = RbfGalerkinOcp(factory.controller_model(p), b, TranscriptionSettings(),
                         factory.weights(p))
    plan = ocp.solve(0.0, np.zeros(2), 0.0, 5000.0, 60.0, volume_left_ml=1200.0)
    t = np.linspace(0, 60, 6001)
    assert np.trapezoid(plan.u_ml_min(t), t) <= 1200.0 + 0.5


@pytest.mark.parametrize('qp_solver', ['daqp', 'qpoases'])
def test_ipopt_agrees_with_qp_solver(paper, qp_solver):
    _, a = solve(paper, solver=qp_solver)
    _, b = solve(paper, solver='ipopt')
    assert b.cost == pytest.approx(a.cost, rel=1e-6)
    assert np.allclose(a.u_nodes_ml_min, b.u_nodes_ml_min, atol=1e-3)


def test_infeasible_problem_is_reported_not_returned(paper):
    b = OcpBounds(0.0, paper['pump.u_max_ml_min'], 100.0)
    ocp = RbfGalerkinOcp(factory.controller_model(paper), b)
    # must start at u_max (continuity) but may infuse nothing: infeasible
    with pytest.raises(SolverFailure):
        ocp.solve(0.0, np.zeros(2), paper['pump.u_max_ml_min'], 5000.0, 60.0,
                  volume_left_ml=0.0)


class _FakeSolver:
    """Stands in for a plugin that claims success but returns garbage."""

    def __init__(self, x, success=True):
        self.x, self.success = x, success

    def __call__(self, **kw):
        return {'x': self.x, 'lam_a': np.zeros(kw['a'].shape[0]),
                'lam_x': np.zeros(len(self.x)), 'cost': 0.0}

    def stats(self):
        return {'success': self.success, 'return_status': 'fake'}


@pytest.mark.parametrize('x, success, match', [
    (None, False, 'fake'),
    ('nan', True, 'non-finite'),
    ('big', True, 'constraint violation'),         # above u_max
    ('negative', True, 'constraint violation'),    # below u_min
])
def test_silent_solver_failures_are_caught(paper, x, success, match):
    """A wrong answer never becomes a plan: the backup solves it, or the solve fails."""
    ocp, good = solve(paper)
    n = ocp.settings.n_nodes
    vec = {None: np.zeros(n), 'nan': np.full(n, np.nan), 'big': np.full(n, 3.0),
           'negative': np.full(n, -0.5)}[x]
    ocp.qp._fn = _FakeSolver(vec, success)
    plan = ocp.solve(0.0, np.zeros(2), 0.0, 5000.0, 60.0)     # qpOASES "failed" twice
    assert plan.solver.startswith('ipopt (after') and match in plan.solver
    assert plan.u_nodes_ml_min == pytest.approx(good.u_nodes_ml_min, abs=1e-4)
    ocp.qp._backup = _FakeSolver(vec, success)                 # and the backup too
    with pytest.raises(SolverFailure, match=match):
        ocp.solve(0.0, np.zeros(2), 0.0, 5000.0, 60.0)


@pytest.mark.parametrize('kwargs', [
    {'rbf': 'thin_plate'}, {'node_family': 'x'}, {'solver': 'snopt'}, {'n_nodes': 2},
    {'n_nodes': 10.5}, {'epsilon': -1.0}, {'epsilon': math.nan}, {'kappa_max': 0.5},
])
def test_bad_settings_rejected(kwargs):
    with pytest.raises(ParameterError):
        TranscriptionSettings(**kwargs)


def test_singular_epsilon_rejected(paper):
    with pytest.raises(ParameterError, match='singular'):
        solve(paper, epsilon=1e-4)


@pytest.mark.parametrize('kwargs', [
    {'x0': [math.nan, 0.0]}, {'u_prev_ml_min': -1.0}, {'u_prev_ml_min': 1e6},
    {'target_bv_ml': math.inf}, {'horizon_min': 0.0},
])
def test_bad_solve_parameters_rejected(paper, kwargs):
    ocp, _ = solve(paper)
    args = {'x0': [0.0, 0.0], 'u_prev_ml_min': 0.0, 'target_bv_ml': 5000.0,
            'horizon_min': 60.0, **kwargs}
    with pytest.raises(ParameterError):
        ocp.solve(0.0, **args)


def test_the_warm_start_hands_daqp_the_solved_active_set():
    """A fresh workspace handed the previous solve's active set solves the same QP at once.

    DAQP is its own oracle: told the optimal active set (lower and upper bounds, general
    rows, an equality row), it needs at most one iteration; started cold it needs several.
    A wrong warm start (a sign or an equality lost) costs iterations or changes nothing.
    """
    from fluid_ros.ocp.qp import DaqpSolver
    rng = np.random.default_rng(3)
    n, m = 8, 6
    M = rng.normal(size=(n, n))
    H = M @ M.T + np.eye(n)
    g = 5.0 * rng.normal(size=n)
    A = rng.normal(size=(m, n))
    lo = np.r_[-0.3 * np.ones(n), -0.5 * np.ones(m)]
    hi = np.r_[0.3 * np.ones(n), 0.5 * np.ones(m)]
    lo[n] = hi[n] = 0.1                                    # one equality row
    solver = DaqpSolver(n)
    first = solver.solve_stacked(H, g, A, lo, hi, key='first', cold=True)
    cold_iters = solver.stats()['iter_count']
    lam = np.r_[first['lam_x'], first['lam_a']]
    assert (lam > 0).any() and (lam < 0).any()             # both sides active
    # DAQP's documented constraint types: 1 active, +2 at the lower bound, 5 equality
    expected = np.where(lam > 0, 1, np.where(lam < 0, 3, 0))
    expected[n] = 5
    eq = lo == hi
    assert np.array_equal(solver._warm(*solver._types(eq)), expected)
    again = solver.solve_stacked(H, g, A, lo, hi, key='second')      # fresh workspace, warm
    assert solver.stats()['success'] and solver.stats()['iter_count'] <= 1 < cold_iters
    assert np.allclose(again['x'], first['x'], atol=1e-9)


def test_a_shared_workspace_answers_as_a_new_one_whoever_solved_in_it_before():
    """DAQP workspaces shared by controllers (qp.WorkspacePool) keep no history in answers.

    Bit for bit: a problem solved in a workspace where another solver solved other problems
    first, cold and warm-started, equals the same sequence on workspaces of its own.
    """
    from fluid_ros.ocp.qp import DaqpSolver, WorkspacePool
    rng = np.random.default_rng(5)
    n, m = 8, 6
    M = rng.normal(size=(n, n))
    H = M @ M.T + np.eye(n)
    A = rng.normal(size=(m, n))

    def problem():
        lo = np.r_[-0.3 * np.ones(n), -rng.uniform(0.2, 0.8, m)]
        hi = np.r_[0.3 * np.ones(n), rng.uniform(0.2, 0.8, m)]
        lo[n] = hi[n] = rng.uniform(-0.1, 0.1)                 # an equality row
        return 5.0 * rng.normal(size=n), lo, hi

    first, second, other = problem(), problem(), problem()

    def sequence(solver):
        a = solver.solve_stacked(H, *first[:1], A, *first[1:], key='a', cold=True)
        b = solver.solve_stacked(H, *second[:1], A, *second[1:], key='b')     # warm
        return a['x'], b['x']

    own = sequence(DaqpSolver(n))
    pool = WorkspacePool()
    stranger = DaqpSolver(n, pool)
    for key in ('a', 'b'):                       # another controller's problems, both keys
        stranger.solve_stacked(H, other[0], A, other[1], other[2], key=key)
    shared = sequence(DaqpSolver(n, pool))
    assert pool.entries['a'].user is not stranger._token          # it did solve in them
    for x, y in zip(own, shared):
        assert np.array_equal(x, y)
