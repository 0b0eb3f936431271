"""Deterministic in-process closed loop: patient + sensor + controller + pump.

One control period at a time: the sensor samples the patient at t_k (and delivers what
it took a turnaround ago), the controller decides, the pump's safety logic limits the
command, the patient integrates its family's model over [t_k, t_k + Δ] under the rate the
pump's device delivered (pump.profile: its mean over the period, the period's volume
exactly) and the hemorrhage profile (split at its breakpoints). The node graph runs the
same objects in the same order, so both give the same numbers for the same seed.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from fluid_ros.control.controller import STATUS_CODE, Controller, Decision
from fluid_ros.patient.sensor import nothing_new, sample_fields
from fluid_ros.pump.profiles import event_kind
from fluid_ros.pump.safety import PumpSafety
from fluid_ros.run import factory, metrics, schema


@dataclass
class Step:
    """What happened in one control period (values at t_k unless noted)."""

    t_min: float
    true_bv_ml: float
    measured_bv_ml: float       # a blood-volume sensor's reading delivered now (else NaN)
    command_ml_min: float
    delivered_ml_min: float
    infused_ml: float           # cumulative, at the end of the period
    hemorrhage_ml_min: float
    status: str
    compute_time_s: float
    # the family's outputs at t_k, and the sample delivered now (sensor.sample_fields)
    outputs: dict[str, float] = field(default_factory=dict)


@dataclass
class Run:
    """A whole closed-loop run of one controller."""

    controller: str
    steps: list[Step] = field(default_factory=list)
    decisions: list[Decision] = field(default_factory=list)
    final_t_min: float = 0.0
    final_true_bv_ml: float = float('nan')
    describe: dict[str, Any] = field(default_factory=dict)
    pump_events: dict[str, int] = field(default_factory=dict)   # pump.profiles.event_kind

    def column(self, name: str) -> np.ndarray:
        """One field of every step as an array."""
        return np.array([getattr(s, name) for s in self.steps], dtype=float)

    def series(self) -> dict[str, np.ndarray]:
        """Arrays for reports and metrics.

        t_min, true_bv_ml and infused_ml at every t_k *and* at the end of the
        session; measured, command, delivered, the true bleed and the controller's
        estimates (BV, loss rate v̂; NaN where it has none) once per period.
        """
        def est(name: str) -> np.ndarray:
            return np.array([np.nan if getattr(d, name) is None else getattr(d, name)
                             for d in self.decisions], dtype=float)
        return {'t_min': np.append(self.column('t_min'), self.final_t_min),
                'true_bv_ml': np.append(self.column('true_bv_ml'), self.final_true_bv_ml),
                'measured_bv_ml': self.column('measured_bv_ml'),
                'command_ml_min': self.column('command_ml_min'),
                'delivered_ml_min': self.column('delivered_ml_min'),
                'infused_ml': np.append(0.0, self.column('infused_ml')),
                'hemorrhage_ml_min': self.column('hemorrhage_ml_min'),
                'estimate_bv_ml': est('estimate_bv_ml'),
                'estimate_loss_ml_min': est('estimate_loss_ml_min'),
                # control.STATUS_CODE: the figure marks degraded and fallback periods
                'status_code': np.array([STATUS_CODE.get(s.status, 2.0) for s in self.steps])}


def run(params: Mapping[str, Any], controller_name: str, seed: int | None = None,
        controller: Controller | None = None) -> Run:
    """Closed-loop run of one controller over the scenario's session.

    Parameters
    ----------
    params : Mapping[str, Any]
        Validated scenario parameters.
    controller_name : str
        The controller to build (``factory.controller``) and the run's label.
    seed : int or None, optional
        Seed of the sensor and the simulated pump device; None (the default):
        ``sensor.seed``.
    controller : Controller or None, optional
        A controller to run instead of building one by name (``controller_name`` is then
        only the label); None (the default): built.

    Returns
    -------
    Run
        Every control period's step and decision, the final time [min] and true BV [mL],
        the controller's ``describe()`` and the pump device's event counts.
    """
    p = params
    ctrl = controller or factory.controller(controller_name, p)
    sensor = factory.sensor(p, seed)
    patient = factory.patient(p)
    pump = PumpSafety(factory.pump_limits(p))
    # the simulated device (pump.profile); None: the ideal pump, exactly what was accepted
    device = factory.pump_device(p, seed) if schema.simulated_device(p) else None
    h = p['scenario.control_period_min']
    n_steps = int(round(p['scenario.duration_min'] / h))
    out = Run(controller_name, describe=ctrl.describe())
    for k in range(n_steps):
        t = k * h
        true_bv = patient.bv_ml
        outputs = patient.outputs()
        sample = sensor.sample(t, outputs) or nothing_new(sensor.kind)
        outputs.update(sample_fields(sample))
        z = sample.blood_volume_ml
        applied = out.steps[-1].delivered_ml_min if out.steps else None
        dec = ctrl.step(t, sample, pump.infused_ml, applied_rate_ml_min=applied)
        acc = pump.accept(dec.rate_ml_min, h)
        rate = acc.rate_ml_min
        if device is None:
            pump.deliver(rate, h)
        else:                           # what the device put in, not what it was told
            dl = device.deliver(rate, h)
            pump.account_device_period(k, dl.volume_ml)
            rate = dl.mean_rate_ml_min
            for e in dl.events:
                kind = event_kind(e)
                out.pump_events[kind] = out.pump_events.get(kind, 0) + 1
        patient.advance(rate, h)
        out.decisions.append(dec)
        out.steps.append(Step(t, true_bv, z, dec.rate_ml_min, rate, pump.infused_ml,
                              patient.bleed.rate_ml_min(t), dec.status, dec.compute_time_s,
                              outputs))
    out.final_t_min, out.final_true_bv_ml = patient.t_min, patient.bv_ml
    return out


def plan_checks(run_: Run) -> dict[str, float]:
    """RHC plan quality over a run: fidelity [mL] and fine-grid bound excursion [mL/min].

    Fidelity is the largest |predicted BV − exact BV| over all plans, exact being
    eq. (7) integrated under each plan's own û and v̂ (physiology.BighamianModel.response).

    Parameters
    ----------
    run_ : Run
        The run (:func:`run`).

    Returns
    -------
    dict
        ``plan_fidelity_ml`` [mL] and ``plan_bound_excursion_ml_min`` [mL/min], the largest
        over the run's plans; 0 if it has none.
    """
    fid, excursion = 0.0, 0.0
    for d in run_.decisions:
        if d.plan is not None:
            fid = max(fid, d.plan.fidelity_ml())
            excursion = max(excursion, d.plan.bound_excursion_ml_min())
    return {'plan_fidelity_ml': fid, 'plan_bound_excursion_ml_min': excursion}


def summary(run_: Run, params: Mapping[str, Any], verify_plans: bool = True) -> dict[str, Any]:
    """Metrics of one run (see fluid_ros.run.metrics), plus plan checks for the RHC.

    Parameters
    ----------
    run_ : Run
        The run (:func:`run`).
    params : Mapping[str, Any]
        The run's validated scenario parameters; a delivered rate above
        ``factory.delivery_bound_ml_min`` (u_max within the pump's accuracy) counts as a bound
        violation.
    verify_plans : bool, optional
        Add :func:`plan_checks` if the run has plans; default True.

    Returns
    -------
    dict
        ``metrics.compute``'s metrics, with ``pump_events`` (for a simulated device),
        ``status_counts`` (steps per decision status), the plan checks and
        ``controller_settings`` (the controller's ``describe()``).
    """
    p = params
    s = run_.series()
    out = metrics.compute(s['t_min'], s['true_bv_ml'], s['delivered_ml_min'], s['infused_ml'],
                          p['scenario.target_bv_ml'], p['pump.u_min_ml_min'],
                          factory.delivery_bound_ml_min(p), factory.volume_cap(p),
                          run_.column('compute_time_s'),
                          [d.plan.solve_time_s for d in run_.decisions if d.plan is not None],
                          s['hemorrhage_ml_min'], s['command_ml_min'])
    if schema.simulated_device(p):
        out['pump_events'] = dict(sorted(run_.pump_events.items()))
    out['status_counts'] = {s: sum(1 for st in run_.steps if st.status == s)
                            for s in sorted({st.status for st in run_.steps})}
    if verify_plans and any(d.plan is not None for d in run_.decisions):
        out.update(plan_checks(run_))
    out['controller_settings'] = run_.describe
    return out
