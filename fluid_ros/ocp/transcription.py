"""The transcription interface: what the receding-horizon controller needs of a direct method.

A direct method turns the OCP of paper eqs. (1)–(5) — eq. (7)'s model, the rate bounds and
volume cap (``ocp.problem.OcpBounds``), the cost (``ocp.problem.CostWeights``) — into a
finite problem, solves it for the current state, and returns a :class:`Plan`. The RHC
(``control.rhc``) is written against these two protocols only, so another method (a
Legendre pseudospectral or a multiple-shooting baseline, for comparison) plugs in through
``control.rhc.RecedingHorizonController(transcription=…)`` without touching the
controller; ``ocp.rbf_galerkin.RbfGalerkinOcp`` (the paper's) is the default and the only
one shipped. May import ``ocp.problem`` and ``patient`` only.
"""

from __future__ import annotations

import math
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fluid_ros.ocp.problem import CostWeights, OcpBounds
from fluid_ros.patient.physiology import BighamianModel

FloatArray = NDArray[np.float64]


class Plan(Protocol):
    """One solved OCP as functions of absolute time t [min] on [t0, t0 + T]."""

    t0_min: float
    horizon_min: float
    cost: float
    solve_time_s: float        # the solver call alone [s]
    solver: str                # the solver that answered (a fallback names itself)
    v_hat_ml_min: float        # the loss rate v̂ the plan assumed [mL/min]
    relaxed: bool              # solved under the urgency rule (control.rhc)

    def u_ml_min(self, t_min: ArrayLike) -> FloatArray:
        """Planned rate [mL/min], within the rate bounds wherever it is evaluated."""

    def bv_ml(self, t_min: ArrayLike) -> FloatArray:
        """Predicted blood volume [mL]."""

    def mean_rate_ml_min(self, t_start_min: float, t_end_min: float) -> float:
        """Mean planned rate over [t_start, t_end] (the dose a ZOH pump gives) [mL/min]."""

    def rate_at_ml_min(self, t_min: float) -> float:
        """Planned rate at one instant [mL/min] (continuity with the plan being followed)."""

    def fidelity_ml(self) -> float:
        """Max |predicted − exact BV| over the horizon [mL], exact = eq. (7) under the plan."""

    def bound_excursion_ml_min(self) -> float:
        """Largest excursion of the method's own rate function outside the bounds [mL/min]."""


class Transcription(Protocol):
    """A direct method of the fluid-dosing OCP, re-solved at every RHC step."""

    model: BighamianModel      # what the controller believes (eq. 7)
    bounds: OcpBounds
    weights: CostWeights

    @property
    def solver(self) -> str:
        """The solver asked for (``Plan.solver`` names the one that answered)."""

    def solve(self, t0_min: float, x0: ArrayLike, u_prev_ml_min: float, target_bv_ml: float,
              horizon_min: float, v_hat_ml_min: float = 0.0,
              volume_left_ml: float = math.inf, warm_start: bool = True,
              relax: bool = False) -> Plan:
        """Solve from state x0 = (X1 [mL], X2 [mL/min]) at t0 over T = horizon_min.

        A verified optimum, or ``ocp.problem.SolverFailure`` (or ``errors.ParameterError``
        for bad arguments): never an unverified plan. ``relax``: the urgency rule — no
        dose-change penalty and no continuity with ``u_prev_ml_min``.
        """

    def prepare_horizons(self, horizons_min: ArrayLike, target_bv_ml: float,
                         period_min: float | None = None) -> None:
        """Precompute what these horizons need, so that no step pays for it."""

    def reset_warm_start(self) -> None:
        """Forget the previous solution (after a fault)."""

    def describe(self) -> dict[str, Any]:
        """The method's settings as used (reports, JSON)."""
