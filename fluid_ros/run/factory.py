"""Core objects built from validated scenario parameters (see schema.SCHEMA).

The in-process simulator and every node build their model, sensor, controllers
and pump limits here, so a graph run and an in-process run use identical objects.
"""

from __future__ import annotations

import functools
import math
from typing import Any, Mapping

from fluid_ros.control.controller import Controller
from fluid_ros.control.dilution import DilutionObserver
from fluid_ros.control.measurement import MeasurementGate
from fluid_ros.control.observer import BloodVolumeObserver
from fluid_ros.control.pid import PidController, PidGains, tune
from fluid_ros.control.rhc import RecedingHorizonController
from fluid_ros.errors import ParameterError
from fluid_ros.ocp.problem import CostWeights, OcpBounds
from fluid_ros.ocp.rbf_galerkin import RbfGalerkinOcp, TranscriptionSettings
from fluid_ros.patient import registry
from fluid_ros.patient.body import Patient
from fluid_ros.patient.family import PatientFamily
from fluid_ros.patient.physiology import BighamianModel, HemorrhageProfile
from fluid_ros.patient.sensor import KINDS as SENSOR_KINDS
from fluid_ros.patient.sensor import (
    ArterialLineSensor,
    BloodVolumeSensor,
    Faults,
    HemoglobinSensor,
    LabHematocritSensor,
    Schedule,
    Sensor,
)
from fluid_ros.pump.profiles import PROFILES as PUMP_PROFILES
from fluid_ros.pump.profiles import DeliveryModel, PumpFaults, PumpProfile, ne1000_profile
from fluid_ros.pump.safety import CommandWatchdog, PumpLimits, wall_ceiling_s
from fluid_ros.run import schema

# In-process variants: a base controller with some parameters forced (the graph runs them
# as the base controller with --set, e.g. pid.feedback=estimate).
VARIANTS: dict[str, tuple[str, dict[str, Any]]] = {
    'pid_estimate': ('pid', {'pid.feedback': 'estimate'}),
}
CONTROLLERS = ('rhc', 'pid', *VARIANTS)
P = Mapping[str, Any]


def patient_family(p: P) -> PatientFamily:
    """The virtual patient's family (``patient.model``, ``patient.*``): the truth.

    Only the simulator, the patient node and the oracles use it; no controller sees it.

    Parameters
    ----------
    p : Mapping[str, Any]
        Validated scenario parameters (``schema.SCHEMA``).

    Returns
    -------
    PatientFamily
        The family ``patient.model`` built by the registry from ``p`` and the session's
        start (``schema.session_start``).
    """
    return registry.build(p['patient.model'], p, schema.session_start(p))


def patient(p: P) -> Patient:
    """The virtual patient at t = 0: its family and the bleed profile.

    Parameters
    ----------
    p : Mapping[str, Any]
        Validated scenario parameters.

    Returns
    -------
    Patient
        :func:`patient_family` with :func:`hemorrhage`.
    """
    return Patient(patient_family(p), hemorrhage(p))


def controller_model(p: P) -> BighamianModel:
    """What the controllers believe (``model.*``): RHC prediction, observer, PID tuning.

    V_B0 only normalises eq. (7) (V_B = V_B0 + X1; it drops out of every trajectory), so
    the controllers take the baseline they can know, ``scenario.initial_bv_ml``, instead
    of the patient's.

    Parameters
    ----------
    p : Mapping[str, Any]
        Validated scenario parameters (``model.K_per_min``, ``model.alpha``,
        ``scenario.initial_bv_ml``).

    Returns
    -------
    BighamianModel
        The controllers' model.
    """
    return BighamianModel(p['model.K_per_min'], p['model.alpha'], p['scenario.initial_bv_ml'])


def hemorrhage(p: P) -> HemorrhageProfile:
    """Bleed profile v(t).

    Parameters
    ----------
    p : Mapping[str, Any]
        Validated scenario parameters (``hemorrhage.breakpoints_min`` [min],
        ``hemorrhage.rates_ml_min`` [mL/min]).

    Returns
    -------
    HemorrhageProfile
        Piecewise-constant bleed: each rate from its breakpoint on.
    """
    return HemorrhageProfile(tuple(p['hemorrhage.breakpoints_min']),
                             tuple(p['hemorrhage.rates_ml_min']))


def schedule(p: P) -> Schedule:
    """When the sensor samples and when its readings arrive (``sensor.period_min``, ...).

    Parameters
    ----------
    p : Mapping[str, Any]
        Validated scenario parameters (``scenario.control_period_min``, ``sensor.period_min``,
        ``sensor.turnaround_min``, all [min]).

    Returns
    -------
    Schedule
        The sensor's sampling schedule.
    """
    return Schedule(p['scenario.control_period_min'], p['sensor.period_min'],
                    p['sensor.turnaround_min'])


def sensor(p: P, seed: int | None = None) -> Sensor:
    """The patient's sensor (``sensor.kind``) with its faults.

    Parameters
    ----------
    p : Mapping[str, Any]
        Validated scenario parameters (``sensor.*``).
    seed : int or None, optional
        Overrides ``sensor.seed``; None (the default): ``sensor.seed``.

    Returns
    -------
    Sensor
        A ``HemoglobinSensor``, ``LabHematocritSensor``, ``ArterialLineSensor`` or
        ``BloodVolumeSensor``, by ``sensor.kind``.

    Raises
    ------
    ParameterError
        If ``patient.model`` does not model the quantity ``sensor.kind`` reads (its output at
        the initial state is not finite).
    """
    faults = Faults(p['sensor.dropout_probability'], p['sensor.stuck_probability'],
                    p['sensor.stuck_duration_min'], p['sensor.spike_probability'],
                    p['sensor.spike_amplitude_ml'], p['sensor.spike_fraction'])
    seed = p['sensor.seed'] if seed is None else seed
    kind = p['sensor.kind']
    read = SENSOR_KINDS[kind][0]
    fam = patient_family(p)
    if not math.isfinite(fam.outputs(fam.initial_state())[read]):
        raise ParameterError(f"sensor.kind: {kind} reads {read}, which patient.model "
                             f"{p['patient.model']} does not model (msg_docs/patients.md)")
    if kind == 'hemoglobin':
        return HemoglobinSensor(p['sensor.hb_bias_g_dl'], p['sensor.hb_bias_sd_g_dl'],
                                p['sensor.hb_noise_sd_g_dl'], p['sensor.hb_correlation_min'],
                                seed, faults, schedule(p))
    if kind == 'lab-hematocrit':
        return LabHematocritSensor(p['sensor.hct_sd'], seed, faults, schedule(p))
    if kind == 'arterial-line':
        return ArterialLineSensor(p['sensor.map_sd_mmhg'], seed, faults, schedule(p))
    return BloodVolumeSensor(p['sensor.noise'], p['sensor.noise_amplitude_ml'], seed, faults,
                             schedule=schedule(p))


def volume_cap(p: P) -> float | None:
    """Total-volume cap [mL] or None.

    Parameters
    ----------
    p : Mapping[str, Any]
        Validated scenario parameters.

    Returns
    -------
    float or None
        ``pump.volume_cap_ml`` [mL] if ``pump.volume_cap_enabled``, else None.
    """
    return p['pump.volume_cap_ml'] if p['pump.volume_cap_enabled'] else None


def bounds(p: P) -> OcpBounds:
    """Rate bounds and volume cap as the controllers see them.

    Parameters
    ----------
    p : Mapping[str, Any]
        Validated scenario parameters.

    Returns
    -------
    OcpBounds
        ``pump.u_min_ml_min``, ``pump.u_max_ml_min`` [mL/min] and :func:`volume_cap` [mL].
    """
    return OcpBounds(p['pump.u_min_ml_min'], p['pump.u_max_ml_min'], volume_cap(p))


def pump_limits(p: P) -> PumpLimits:
    """The pump's own limits.

    Parameters
    ----------
    p : Mapping[str, Any]
        Validated scenario parameters.

    Returns
    -------
    PumpLimits
        Rate bounds and resolution [mL/min], :func:`volume_cap` [mL] and the safe-state
        rate ``pump.safe_rate_ml_min`` [mL/min].
    """
    return PumpLimits(u_max_ml_min=p['pump.u_max_ml_min'], u_min_ml_min=p['pump.u_min_ml_min'],
                      volume_cap_ml=volume_cap(p), resolution_ml_min=p['pump.resolution_ml_min'],
                      safe_rate_ml_min=p['pump.safe_rate_ml_min'])


def pump_profile(p: P) -> PumpProfile:
    """The simulated pump's device (``pump.profile``).

    The NE-1000 gets the syringe of ``pump.syringe_diameter_mm``.

    Parameters
    ----------
    p : Mapping[str, Any]
        Validated scenario parameters.

    Returns
    -------
    PumpProfile
        The profile named ``pump.profile`` (``pump.profiles.PROFILES``), or for ``ne1000``
        the one built for the syringe.
    """
    name = p['pump.profile']
    return (ne1000_profile(p['pump.syringe_diameter_mm']) if name == 'ne1000'
            else PUMP_PROFILES[name])


def pump_device(p: P, seed: int | None = None) -> DeliveryModel:
    """The simulated pump device (:func:`pump_profile`, its faults), seeded as the sensor.

    Its gain and faults draw from their own streams ([seed, 3], [seed, 2]).

    Parameters
    ----------
    p : Mapping[str, Any]
        Validated scenario parameters (``pump.profile``, the ``pump.*`` fault parameters).
    seed : int or None, optional
        The seed; None (the default): ``sensor.seed``.

    Returns
    -------
    DeliveryModel
        The device model.
    """
    faults = PumpFaults(p['pump.occlusion_probability'], p['pump.occlusion_duration_min'],
                        p['pump.free_flow_probability'], p['pump.free_flow_rate_ml_min'],
                        p['pump.free_flow_duration_min'])
    return DeliveryModel(pump_profile(p), p['sensor.seed'] if seed is None else seed, faults)


def delivery_bound_ml_min(p: P) -> float:
    """The highest rate a working pump may deliver [mL/min]: u_max within its accuracy.

    A delivered rate above it is a bound violation (a free flow, a pump out of spec).

    Parameters
    ----------
    p : Mapping[str, Any]
        Validated scenario parameters.

    Returns
    -------
    float
        ``pump.u_max_ml_min`` · (1 + the profile's accuracy) [mL/min].
    """
    return p['pump.u_max_ml_min'] * (1.0 + pump_profile(p).accuracy)


def max_delivered_ml_min(p: P) -> float:
    """The highest rate the simulated device can deliver [mL/min], a free flow included.

    Parameters
    ----------
    p : Mapping[str, Any]
        Validated scenario parameters.

    Returns
    -------
    float
        The larger of :func:`delivery_bound_ml_min` and, if free flows may occur
        (``pump.free_flow_probability`` > 0), ``pump.free_flow_rate_ml_min`` [mL/min].
    """
    return max(delivery_bound_ml_min(p), p['pump.free_flow_rate_ml_min']
               if p['pump.free_flow_probability'] > 0 else 0.0)


def command_watchdog(p: P) -> CommandWatchdog:
    """The pump's command watchdog: control periods of sim time, a wall ceiling.

    Parameters
    ----------
    p : Mapping[str, Any]
        Validated scenario parameters (``pump.command_timeout_periods``,
        ``scenario.control_period_min``, ``graph.mode``, ``graph.real_time_factor``,
        ``pump.command_timeout_s``).

    Returns
    -------
    CommandWatchdog
        The watchdog, its wall ceiling [s] from ``pump.safety.wall_ceiling_s``.
    """
    periods, h = p['pump.command_timeout_periods'], p['scenario.control_period_min']
    return CommandWatchdog(periods, h, wall_ceiling_s(
        p['graph.mode'], periods, h, p['graph.real_time_factor'], p['pump.command_timeout_s']))


def max_gap_min(p: P) -> float:
    """``measurement.max_gap_min``, or the silence max_consecutive_rejects missed samples make.

    Parameters
    ----------
    p : Mapping[str, Any]
        Validated scenario parameters.

    Returns
    -------
    float
        ``measurement.max_gap_min`` [min] if it is > 0, else (rejects + 1) · sample period
        + turnaround − Δ [min].
    """
    if p['measurement.max_gap_min'] > 0:
        return p['measurement.max_gap_min']
    sch = schedule(p)
    return ((p['measurement.max_consecutive_rejects'] + 1) * sch.sample_period_min
            + sch.turnaround_min - sch.control_period_min)


def gate(p: P) -> MeasurementGate:
    """Measurement gate shared by both controllers.

    Parameters
    ----------
    p : Mapping[str, Any]
        Validated scenario parameters (``measurement.*``).

    Returns
    -------
    MeasurementGate
        Plausible range [mL], consecutive rejects and :func:`max_gap_min` [min].
    """
    return MeasurementGate(p['measurement.min_plausible_ml'], p['measurement.max_plausible_ml'],
                           p['measurement.max_consecutive_rejects'], max_gap_min(p))


def transcription(p: P) -> TranscriptionSettings:
    """RBF-Galerkin settings.

    Parameters
    ----------
    p : Mapping[str, Any]
        Validated scenario parameters (``rhc.*``).

    Returns
    -------
    TranscriptionSettings
        The settings; ``rhc.epsilon`` 0 becomes None (the conditioning guard chooses).
    """
    return TranscriptionSettings(rbf=p['rhc.rbf'], node_family=p['rhc.node_family'],
                                 n_nodes=p['rhc.n_nodes'],
                                 epsilon=p['rhc.epsilon'] or None, kappa_max=p['rhc.kappa_max'],
                                 solver=p['rhc.solver'],
                                 control_continuity=p['rhc.control_continuity'])


def weights(p: P) -> CostWeights:
    """OCP cost weights.

    Parameters
    ----------
    p : Mapping[str, Any]
        Validated scenario parameters (``rhc.q_track``, ``rhc.q_terminal``, ``rhc.r_rate``,
        ``rhc.r_rate_change``).

    Returns
    -------
    CostWeights
        The weights of eq. (1).
    """
    return CostWeights(p['rhc.q_track'], p['rhc.q_terminal'], p['rhc.r_rate'],
                       p['rhc.r_rate_change'])


def observer(p: P, feedforward_ml_min: float = 0.0) -> BloodVolumeObserver | DilutionObserver:
    """The state estimator for the sensor's kind, started at rest at the initial BV.

    A blood-volume sensor: the linear Kalman filter (observer.py); a hemoglobin or hematocrit
    sensor: the EKF on the indicator's dilution (dilution.py), told the feed-forward bleed
    v̂_ff (the cells it takes).

    Parameters
    ----------
    p : Mapping[str, Any]
        Validated scenario parameters (``observer.*``, ``sensor.*``, :func:`controller_model`).
    feedforward_ml_min : float, optional
        The feed-forward bleed v̂_ff [mL/min] told to the dilution EKF; the Kalman filter of
        a blood-volume sensor does not take it. Default 0.

    Returns
    -------
    BloodVolumeObserver or DilutionObserver
        The estimator.
    """
    m = controller_model(p)
    x0 = m.state_at_rest(p['scenario.initial_bv_ml'])
    args = (m, p['scenario.control_period_min'], x0, p['observer.process_sigma_x1_ml'],
            p['observer.process_sigma_x2_ml_min'])
    offset = {'sigma_d_ml_min': p['observer.disturbance_sigma_ml_min'],
              'd0_sigma_ml_min': p['observer.disturbance_prior_sigma_ml_min']}
    sens, prior = sensor(p), p['observer.initial_bv_sigma_ml']
    if isinstance(sens, BloodVolumeSensor):
        sigma = p['observer.measurement_sigma_ml'] or sens.sigma_ml
        return BloodVolumeObserver(*args, sigma, initial_bv_sigma_ml=prior, **offset)
    prior = prior or 0.1 * p['scenario.initial_bv_ml']
    if isinstance(sens, HemoglobinSensor):
        return DilutionObserver(*args, 0.0, prior, ar_sd=sens.noise_sd_g_dl, ar_phi=sens.phi,
                                feedforward_ml_min=feedforward_ml_min, **offset)
    return DilutionObserver(*args, sens.sd, prior, feedforward_ml_min=feedforward_ml_min,
                            **offset)


@functools.lru_cache(maxsize=64)
def _tuned(K: float, alpha: float, h: float, pm: float, ratio: float,
           n_filter: float) -> tuple[PidGains, dict[str, float]]:
    """PID design for a nominal model, once per process.

    A design takes ~0.2 s and a cohort's patients share the controllers' model. V_B0 does
    not enter: eq. (7) in mL does not contain it.
    """
    gains, report = tune(BighamianModel(K, alpha, 3940.0), h, pm, ratio, n_filter)
    return gains, dict(report)


def controller(name: str, p: P, settings: TranscriptionSettings | None = None) -> Controller:
    """A fresh controller by name (``rhc`` or ``pid``).

    Parameters
    ----------
    name : str
        ``rhc``, ``pid`` or a variant of ``VARIANTS`` (``pid_estimate``: the PID with
        ``pid.feedback`` forced to ``estimate``).
    p : Mapping[str, Any]
        Validated scenario parameters.
    settings : TranscriptionSettings or None, optional
        Overrides the RHC's transcription (benchmarks use it for solvers the scenarios do
        not offer); None (the default): :func:`transcription` of ``p``.

    Returns
    -------
    Controller
        A ``RecedingHorizonController`` or a ``PidController`` (auto-tuned from
        :func:`controller_model` if ``pid.auto_tune``, else the gains ``pid.kp``, ``pid.ki``,
        ``pid.kd``).

    Raises
    ------
    ParameterError
        If ``sensor.kind`` is ``arterial-line`` (the built-in controllers do not estimate
        blood volume from pressure), or ``name`` is not a known controller.
    """
    if p['sensor.kind'] == 'arterial-line':
        raise ParameterError('sensor.kind: arterial-line: the built-in controllers estimate '
                             'blood volume from blood volume, hemoglobin or hematocrit, not '
                             'from pressure; MAP is for an outside controller '
                             '(examples/fda_pi_controller.py)')
    if name in VARIANTS:
        base, forced = VARIANTS[name]
        return controller(base, {**p, **forced}, settings)
    if name == 'rhc':
        ocp = RbfGalerkinOcp(controller_model(p), bounds(p), settings or transcription(p),
                             weights(p))
        return RecedingHorizonController(
            ocp, gate(p), observer(p, p['rhc.hemorrhage_estimate_ml_min']),
            p['scenario.target_bv_ml'],
            p['scenario.duration_min'], p['scenario.control_period_min'],
            p['rhc.horizon_mode'], p['rhc.horizon_min'],
            p['rhc.hemorrhage_estimate_ml_min'], p['rhc.fallback_rate_ml_min'],
            p['rhc.urgency_deficit_ml'])
    if name == 'pid':
        h = p['scenario.control_period_min']
        if p['pid.auto_tune']:
            m = controller_model(p)
            gains, report = _tuned(m.K_per_min, m.alpha, h, p['pid.phase_margin_deg'],
                                   p['pid.ti_td_ratio'], p['pid.derivative_filter_n'])
        else:
            from fluid_ros.control.pid import margins
            gains = PidGains(p['pid.kp'], p['pid.ki'], p['pid.kd'], p['pid.derivative_filter_n'])
            report = margins(controller_model(p), gains, h)
        return PidController(gains, bounds(p), gate(p), p['scenario.target_bv_ml'], h,
                             p['rhc.fallback_rate_ml_min'], report,
                             observer(p) if p['pid.feedback'] == 'estimate' else None,
                             p['scenario.initial_bv_ml'])
    raise ParameterError(f'unknown controller {name!r}; choose from {CONTROLLERS}')
