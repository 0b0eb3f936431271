"""Receding-horizon controller on a transcription of the OCP (paper Sec. II).

Every control period Δ: estimate the state (Kalman filter on eq. 7), solve the
OCP from the estimate and the previous dose over the horizon — by default to the
end of the session, as in the paper; a fixed moving horizon as an option —
apply the first dose (the plan's mean rate over [t, t + Δ], which a ZOH pump
delivers), keep the plan. If the solver fails, the previous plan shifted by one
period is used; without one, the documented fallback rate. The OCP's direct method is
any ``ocp.transcription.Transcription``: the paper's RBF-Galerkin (the default, built by
``run.factory``) or another one, plugged in without changing this module.

Offset-free: the OCP's loss rate over the horizon is v̂ = v̂_ff + d̂ — a feed-forward
bleed estimate only if the scenario gives one (``rhc.hemorrhage_estimate_ml_min``),
plus the observer's estimate d̂ of everything the model cannot explain (observer.py).

Dose when it matters (``rhc.urgency_deficit_ml``): while the estimated BV is more
than that below target *and falling* (dV̂_B/dt = X̂2 + u_applied − v̂ < 0), the
solve drops the dose-change penalty and the continuity constraint û(t0) = u_prev —
they exist for smooth, efficient dosing, not to slow the response to an ongoing
loss. Bounds, volume cap and dynamics stay. In the paper scenario BV never falls
while below target, so the rule never fires there.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from fluid_ros.control.controller import DEGRADED, OK, Controller, Decision
from fluid_ros.control.measurement import GateResult, MeasurementGate
from fluid_ros.control.observer import BloodVolumeObserver
from fluid_ros.errors import ParameterError
from fluid_ros.ocp.problem import SolverFailure
from fluid_ros.ocp.transcription import Plan, Transcription
from fluid_ros.patient.physiology import BighamianModel


class RecedingHorizonController(Controller):
    """Receding-horizon controller for fluid dosing on any transcription of the OCP.

    At construction the transcription prepares the horizons the steps will use (one per
    step of a shrinking session, one for a moving horizon), so that no step pays for them.

    Parameters
    ----------
    transcription : Transcription
        The direct method (``ocp.transcription``; RBF-Galerkin by default, ``run.factory``);
        its model and bounds are the controller's.
    gate : MeasurementGate
        The gate every period's measurement passes first.
    observer : BloodVolumeObserver
        The filter whose estimate the OCP starts from (a ``DilutionObserver`` offers the
        same readings, for a concentration sensor).
    target_bv_ml : float
        The target blood volume V* [mL].
    session_end_min : float
        The end of the session t_f [min]: the end of a shrinking horizon.
    period_min : float
        The control period Δ [min].
    horizon_mode : str, optional
        ``'shrinking'`` (default: to the end of the session, as in the paper) or
        ``'moving'`` (a fixed length ``horizon_min``).
    horizon_min : float, optional
        The horizon length T [min] of a moving horizon; unused when shrinking. Default 60.
    hemorrhage_estimate_ml_min : float, optional
        The feed-forward bleed estimate v̂_ff [mL/min]. Default 0.
    fallback_rate_ml_min : float, optional
        The rate [mL/min] held when measurements are lost, or when the solver fails with no
        previous plan to shift. Default 0.
    urgency_deficit_ml : float, optional
        The deficit below target [mL] beyond which, while BV is falling, the urgency rule
        relaxes the solve; 0 (default) turns the rule off.

    Raises
    ------
    ParameterError
        If ``horizon_mode`` is neither 'shrinking' nor 'moving', or
        ``fallback_rate_ml_min`` is outside the rate bounds (:class:`Controller`).
    """

    name = 'rhc'

    def __init__(self, transcription: Transcription, gate: MeasurementGate,
                 observer: BloodVolumeObserver, target_bv_ml: float, session_end_min: float,
                 period_min: float, horizon_mode: str = 'shrinking',
                 horizon_min: float = 60.0, hemorrhage_estimate_ml_min: float = 0.0,
                 fallback_rate_ml_min: float = 0.0, urgency_deficit_ml: float = 0.0) -> None:
        # transcription: the direct method (ocp.transcription; RBF-Galerkin by default,
        # run.factory); its model and bounds are the controller's
        super().__init__(transcription.bounds, gate, period_min, fallback_rate_ml_min)
        if horizon_mode not in ('shrinking', 'moving'):
            raise ParameterError(f'rhc.horizon_mode: {horizon_mode!r} is not shrinking|moving')
        self.model: BighamianModel = transcription.model
        self.observer = observer
        self.ocp = transcription
        self.target_bv_ml = float(target_bv_ml)
        self.session_end_min = float(session_end_min)
        self.horizon_mode, self.horizon_min = horizon_mode, float(horizon_min)
        self.v_ff = float(hemorrhage_estimate_ml_min)      # feed-forward bleed [mL/min]
        self.urgency_deficit_ml = float(urgency_deficit_ml)    # 0: rule off
        self.plan: Plan | None = None
        self.plans: list[Plan] = []
        self._t_last: float | None = None
        self.keep_plans = True
        # the horizons the steps will use, known now: one per step of a shrinking session,
        # one for a moving horizon (a target changed at run time is prepared lazily)
        steps = np.arange(round(self.session_end_min / self.period_min))
        self.ocp.prepare_horizons(self.session_end_min - steps * self.period_min
                                  if horizon_mode == 'shrinking' else [self.horizon_min],
                                  self.target_bv_ml, self.period_min)

    def horizon_at(self, t_min: float) -> float:
        """Horizon length T = t_f − t_0 [min] for a solve at t."""
        if self.horizon_mode == 'moving':
            return self.horizon_min
        return self.session_end_min - t_min

    @property
    def v_hat_ml_min(self) -> float:
        """Loss rate assumed over the horizon, v̂ = v̂_ff + d̂ [mL/min]."""
        return self.v_ff + self.observer.d_ml_min

    def urgent(self, u_applied_ml_min: float) -> bool:
        """The dose-when-it-matters rule (module docstring)."""
        if self.urgency_deficit_ml <= 0.0:
            return False
        falling = self.observer.x2_ml_min + u_applied_ml_min - self.v_hat_ml_min < 0.0
        return falling and self.target_bv_ml - self.observer.bv_ml > self.urgency_deficit_ml

    def _compute(self, t_min: float, g: GateResult, infused_volume_ml: float) -> Decision:
        # Long (43 lines) on purpose: the control law in the order of the paper's Sec. II, each
        # fallback next to the step it guards.
        if self._t_last is not None:            # propagate the estimate under what was applied
            self.observer.predict(self.applied_rate_ml_min - self.v_ff)
        self._t_last = t_min
        if g.accepted:
            self.fuse(self.observer, g, t_min)
        horizon = self.horizon_at(t_min)
        est, v_hat = self.observer.bv_ml, self.v_hat_ml_min
        extra = {'estimate_bv_ml': est, 'estimate_loss_ml_min': v_hat}
        if horizon < 1e-6:
            return Decision(t_min, 0.0, OK, ['session over'], **extra)
        vol_left = (self.bounds.volume_cap_ml - infused_volume_ml
                    if self.bounds.volume_cap_ml is not None else float('inf'))
        # Continuity with the plan being followed (paper: "the recent control as the
        # initial value"): the previous plan's û(t), else the last applied rate.
        prev = self.plan
        u_prev = (prev.rate_at_ml_min(t_min) if prev is not None
                  and t_min <= prev.t0_min + prev.horizon_min else self.last_rate_ml_min)
        u_prev = min(max(u_prev, self.bounds.u_min_ml_min), self.bounds.u_max_ml_min)
        t_end = t_min + min(self.period_min, horizon)
        urgent = self.urgent(self.applied_rate_ml_min)
        why = [f'urgent: BV {est:.0f} mL > {self.urgency_deficit_ml:g} mL below target and '
               'falling: no dose-change penalty, no continuity'] if urgent else []
        try:
            plan = self.ocp.solve(t_min, self.observer.x, u_prev, self.target_bv_ml, horizon,
                                  v_hat, vol_left, relax=urgent)
        except (SolverFailure, ParameterError) as exc:
            self.ocp.reset_warm_start()
            prev = self.plan
            if prev is not None and prev.t0_min + prev.horizon_min >= t_end - 1e-9:
                rate = prev.mean_rate_ml_min(t_min, t_end)
                return Decision(t_min, rate, DEGRADED,
                                [f'solver failed ({exc}); shifted previous plan'],
                                plan=None, **extra)
            rate, status, why = self._fallback(t_min, f'solver failed ({exc}); no previous plan')
            return Decision(t_min, rate, status, why, **extra)
        if plan.solver != self.ocp.solver:
            why.append(f'solved by {plan.solver}')
        self.plan = plan
        if self.keep_plans:
            self.plans.append(plan)
        return Decision(t_min, plan.mean_rate_ml_min(t_min, t_end), OK, why, plan=plan,
                        urgent=urgent, **extra)

    def describe(self) -> dict[str, Any]:
        """Settings for reports."""
        return {'name': self.name, 'horizon_mode': self.horizon_mode,
                'offset_free': self.observer.offset_free,
                'urgency_deficit_ml': self.urgency_deficit_ml,
                'transcription': self.ocp.describe(),
                'weights': vars(self.ocp.weights).copy()}
