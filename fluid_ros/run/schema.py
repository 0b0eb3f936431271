"""The one schema of every run parameter: type, unit, range, default and provenance.

``SCHEMA`` declares each parameter once (the defaults are the paper scenario); the
simulator, the nodes (parameter descriptors), the CLI (choices) and msg_docs/parameters.md
(``render_markdown``, kept in sync by a test) all read it. ``validate`` checks a whole
parameter set, including the rules that tie parameters together. May import ``errors``,
``patient`` (each family declares its own parameters) and ``pump`` (the device profiles).
"""
# Over 300 lines: the one parameter table (range, unit, provenance) and its cross rules.

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

from fluid_ros.errors import ParameterError
from fluid_ros.patient import registry
from fluid_ros.patient.family import FLUIDS, SessionStart
from fluid_ros.patient.sensor import KINDS as SENSOR_KINDS
from fluid_ros.patient.sensor import Schedule
from fluid_ros.pump.profiles import PROFILES as PUMP_PROFILES

BODY_WEIGHT_KG = 70.0                        # assumed adult (paper gives no weight)


U_MAX_ML_MIN = 25.0 * BODY_WEIGHT_KG / 30.0  # 25 mL/kg over 30 min (cited volunteer study)


VOLUME_CAP_ML = 25.0 * BODY_WEIGHT_KG        # 25 mL/kg ("maximum permissible infusion volume")


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: dotted name, type, default, closed range, unit and provenance."""

    name: str
    kind: type
    default: Any
    unit: str
    description: str
    provenance: str
    lo: float | None = None
    hi: float | None = None
    choices: tuple[str, ...] = ()
    # Not changeable through the parameter service while a node runs: the nodes build their
    # core objects from the parameters at start-up, so a later change would be silently
    # ignored. The target BV changes at run time only through the authorised topic
    # controller/target_request (msg_docs/topics.md).
    read_only: bool = True

    def validate(self, value: Any) -> Any:
        """Return the value coerced to ``kind`` or raise ParameterError naming the parameter."""
        n = self.name
        if self.kind is bool:
            if not isinstance(value, bool):
                raise ParameterError(f'{n}: expected true/false, got {value!r}')
            return value
        if self.kind is str:
            if not isinstance(value, str):
                raise ParameterError(f'{n}: expected a string, got {value!r}')
            if self.choices and value not in self.choices:
                raise ParameterError(f'{n}: {value!r} is not one of {list(self.choices)}')
            return value
        if self.kind is list:
            if not isinstance(value, (list, tuple)) or not all(
                    isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
                raise ParameterError(f'{n}: expected a list of numbers, got {value!r}')
            vals = [float(v) for v in value]
            for v in vals:
                self._check_range(v)
            return vals
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ParameterError(f'{n}: expected a number, got {value!r}')
        if self.kind is int:
            if isinstance(value, float) and not value.is_integer():
                raise ParameterError(f'{n}: expected an integer, got {value!r}')
            value = int(value)
        else:
            value = float(value)
        self._check_range(value)
        return value

    def _check_range(self, v: float) -> None:
        if not math.isfinite(v):
            raise ParameterError(f'{self.name}: must be finite, got {v!r}')
        if (self.lo is not None and v < self.lo) or (self.hi is not None and v > self.hi):
            raise ParameterError(
                f'{self.name}: {v!r} {self.unit} is outside [{self.lo}, {self.hi}]')


ASSUMED = 'assumed'


PAPER = 'Grant & Mirinejad, Sec. III'


S = ParamSpec


# The virtual patient: which family, the session's blood at t = 0, and every family's own
# parameters (declared by the family, patient/registry.py).
PATIENT_SPECS: tuple[ParamSpec, ...] = (
    S('patient.model', str, registry.DEFAULT, '-',
      "the virtual patient's family (msg_docs/patients.md); the controllers never see it",
      '-', choices=tuple(registry.FAMILIES)),
    S('patient.hematocrit0', float, 0.40, '-', 'hematocrit H at t = 0 (red-cell volume / BV)',
      ASSUMED + ' (adult normal range 0.36-0.50; a bleed of whole blood leaves H unchanged '
      'until refill dilutes it)', 0.05, 0.75),
    S('patient.mchc_g_dl', float, 33.0, 'g/dL',
      'mean corpuscular hemoglobin concentration: Hb = H · MCHC', 'adult normal range 32-36 '
      'g/dL (clinical reference range)', 20, 40),
    S('patient.prior_loss_ml', float, 900.0, 'mL', 'blood lost before t = 0',
      PAPER + ' (3,940 mL after a 900 mL withdrawal)', 0, 10000),
    *(S(fp.name, float, fp.default, fp.unit, fp.description, fp.provenance, fp.lo, fp.hi)
      for fp in registry.parameters()),
)


INFUSION_SPECS: tuple[ParamSpec, ...] = (
    S('infusion.fluid', str, 'crystalloid', '-',
      'what the pump infuses: crystalloid distributes, colloid and blood stay in the vessels, '
      'blood adds red cells (msg_docs/patients.md)', PAPER + ' (crystalloid)', choices=FLUIDS),
    S('infusion.blood_hct', float, 0.40, '-', 'hematocrit of infused blood',
      ASSUMED + ' (whole blood; packed red cells 0.55-0.65)', 0, 0.9),
)


SCHEMA: tuple[ParamSpec, ...] = (
    S('scenario.name', str, 'paper', '-', 'scenario label', '-'),
    S('scenario.duration_min', float, 60.0, 'min', 'session length', PAPER + ' (60 min)', 1, 600),
    S('scenario.control_period_min', float, 1.0, 'min', 'controller period (one solve per period)',
      PAPER + ' (sixty solutions in 60 min)', 0.05, 10),
    S('scenario.initial_bv_ml', float, 3940.0, 'mL', 'true blood volume at t = 0',
      PAPER + ' (baseline 3,940 mL after 900 mL withdrawal)', 500, 12000),
    S('scenario.target_bv_ml', float, 5000.0, 'mL', 'target blood volume V*',
      PAPER + ' (5,000 mL)', 500, 12000),
    *PATIENT_SPECS,
    *INFUSION_SPECS,
    S('model.K_per_min', float, 0.05, '1/min',
      "the controllers' belief of K (RHC prediction, observer, PID tuning); the patient's "
      'is patient.K_per_min', ASSUMED + ' (nominal = the paper scenario patient)', 1e-4, 5),
    S('model.alpha', float, 1.5, '-',
      "the controllers' belief of α; the patient's is patient.alpha",
      ASSUMED + ' (nominal = the paper scenario patient)', 0, 20),
    S('hemorrhage.breakpoints_min', list, [], 'min', 'start times of piecewise-constant bleeds',
      PAPER + ' (no active hemorrhage)', 0, 1e4),
    S('hemorrhage.rates_ml_min', list, [], 'mL/min', 'bleed rate v from each breakpoint on',
      PAPER + ' (no active hemorrhage)', 0, 2000),
    S('sensor.kind', str, 'blood-volume', '-',
      "what the sensor reads: blood-volume [mL] (the paper's), hemoglobin [g/dL] (continuous, "
      'SpHb-like), lab-hematocrit [-] (intermittent samples with a turnaround) or '
      'arterial-line [mmHg] (MAP, for an outside controller); msg_docs/sensors.md',
      PAPER + ' (blood volume)', choices=tuple(SENSOR_KINDS)),
    S('sensor.period_min', float, 0.0, 'min',
      'time between samples, a whole number of control periods; 0 = every control period',
      ASSUMED + ' (lab samples in resuscitation: every 5-30 min; trials use 15)', 0, 600),
    S('sensor.turnaround_min', float, 0.0, 'min',
      'from a sample to its reading reaching the controller, a whole number of control periods',
      ASSUMED + ' (0: a monitor; a point-of-care analyser: a few min; trials use 5)', 0, 600),
    S('sensor.noise', str, 'none', '-', 'blood-volume: measurement noise model', PAPER,
      choices=('none', 'uniform', 'gaussian')),
    S('sensor.noise_amplitude_ml', float, 250.0, 'mL',
      'uniform: half-width (|e| ≤ a); gaussian: standard deviation', PAPER + ' (±250 mL)',
      0, 2000),
    S('sensor.seed', int, 0, '-', 'noise generator seed', '-', 0, 2**31 - 1),
    S('sensor.dropout_probability', float, 0.0, '-',
      'chance per sample of no usable reading (published as NaN; the controller coasts on '
      'its estimate up to measurement.max_consecutive_rejects, then falls back)',
      ASSUMED + ' (no bedside BV sensor to take it from; 0 = none)', 0, 1),
    S('sensor.stuck_probability', float, 0.0, '-',
      'chance per sample that the reading freezes at the last one', ASSUMED, 0, 1),
    S('sensor.stuck_duration_min', float, 5.0, 'min', 'how long a stuck reading stays',
      ASSUMED, 0, 600),
    S('sensor.spike_probability', float, 0.0, '-',
      'chance per sample of an artefact of ± sensor.spike_amplitude_ml', ASSUMED, 0, 1),
    S('sensor.spike_amplitude_ml', float, 1000.0, 'mL', 'blood-volume: size of an artefact',
      ASSUMED, 0, 10000),
    S('sensor.spike_fraction', float, 0.2, '-',
      'hemoglobin, lab-hematocrit: size of an artefact as a fraction of the reading', ASSUMED,
      0, 0.9),
    S('sensor.hb_bias_g_dl', float, -0.3, 'g/dL', 'hemoglobin: mean bias of the monitor',
      'Tang et al. 2019 (BMC Anesthesiol 19:80): midpoint of the limits of agreement '
      '-2.3 ... +1.7 g/dL', -5, 5),
    S('sensor.hb_bias_sd_g_dl', float, 0.72, 'g/dL',
      'hemoglobin: SD of the bias between sessions (drawn once per session)',
      ASSUMED + ": half the variance of Tang 2019's SD 1.02 g/dL", 0, 5),
    S('sensor.hb_noise_sd_g_dl', float, 0.72, 'g/dL',
      'hemoglobin: stationary SD of the AR(1) noise within a session',
      ASSUMED + ": the other half of Tang 2019's variance", 0, 5),
    S('sensor.hb_correlation_min', float, 10.0, 'min',
      'hemoglobin: correlation time τ of the AR(1) noise (φ = exp(-T/τ)); 0 = white',
      ASSUMED + ' (slow SpHb drift: perfusion, averaging)', 0, 600),
    S('sensor.hct_sd', float, 0.01, '-', 'lab-hematocrit: SD of the analyser',
      ASSUMED + ' (conductometric point-of-care analysers: about 1 point of hematocrit)',
      0, 0.2),
    S('sensor.map_sd_mmhg', float, 2.0, 'mmHg', 'arterial-line: SD of the transducer',
      ASSUMED + ' (half the ±4 mmHg accuracy limit of invasive pressure monitors, '
      'IEC 60601-2-34)', 0, 50),
    S('pump.u_min_ml_min', float, 0.0, 'mL/min', 'lowest infusion rate', PAPER, 0, 10,
      read_only=True),
    S('pump.u_max_ml_min', float, U_MAX_ML_MIN, 'mL/min', 'highest infusion rate',
      ASSUMED + ': 25 mL/kg over 30 min (cited volunteer study) at 70 kg', 0.1, 1000,
      read_only=True),
    S('pump.volume_cap_enabled', bool, False, '-', 'enforce a total-volume cap', ASSUMED),
    S('pump.volume_cap_ml', float, VOLUME_CAP_ML, 'mL', 'total infused volume cap',
      PAPER + ' (25 mL/kg) at 70 kg', 1, 20000, read_only=True),
    S('pump.resolution_ml_min', float, 0.1, 'mL/min', 'rate resolution of the pump',
      ASSUMED + ' (typical volumetric pump)', 0, 10, read_only=True),
    S('pump.command_timeout_periods', float, 1.5, 'periods',
      'command silence (sim time, in control periods Δ) before the pump goes to its safe state',
      ASSUMED + ' (one missed command plus half a period of jitter)', 1.05, 100),
    S('pump.command_timeout_s', float, 5.0, 's',
      'wall-clock slack of the command watchdog (steady clock): lockstep ceiling; paced ceiling '
      '= command_timeout_periods·Δ/real_time_factor + this', ASSUMED, 0.1, 3600),
    S('pump.command_source', str, 'controller', '-',
      "the one node (in the pump's namespace) whose commands the pump obeys; set by fluid-ros "
      'launch from fluid_ros.graph', '-'),
    S('pump.stated_accuracy', float, 0.01, '-',
      "serial: the pump's stated volumetric accuracy; a measured rate above u_max·(1 + this) "
      'is a fault', 'NE-1000 manual (±1 %)', 0, 0.5),
    S('pump.safe_rate_ml_min', float, 0.0, 'mL/min',
      'rate in the safe state (0 = stop; >0 keep-vein-open)', ASSUMED, 0, 5, read_only=True),
    S('pump.profile', str, 'ideal', '-',
      'the simulated pump device: ideal (delivers what it is told), ne1000 (syringe pump, '
      'pump.syringe_diameter_mm, 60 mL refills), lvp (large-volume pump), rapid-infuser; '
      'msg_docs/pumps.md', ASSUMED + " (ideal: the paper's pump)",
      choices=tuple(PUMP_PROFILES)),
    S('pump.fault_times_min', list, [], 'min',
      'simulated pump, lockstep: the device raises an alarm at these session times (the pump '
      'stops and deactivates; the supervisor re-activates it: supervisor.resume_after_fault); '
      'a test input (fluid-ros check-controller)', '-', 0, 1e4),
    S('pump.occlusion_probability', float, 0.0, '-',
      'simulated pump: chance per control period that an occlusion starts (nothing reaches '
      'the patient)', ASSUMED, 0, 1),
    S('pump.occlusion_duration_min', float, 5.0, 'min', 'how long an occlusion lasts',
      ASSUMED + ' (alarm, then the line is cleared)', 0.01, 600),
    S('pump.free_flow_probability', float, 0.0, '-',
      'simulated pump: chance per control period of a free-flow episode (uncontrolled '
      'gravity flow whatever the command)', ASSUMED, 0, 1),
    S('pump.free_flow_rate_ml_min', float, 100.0, 'mL/min', 'rate of a free flow',
      ASSUMED + ' (gravity flow of an open set through an 18 G cannula)', 0, 1000),
    S('pump.free_flow_duration_min', float, 1.0, 'min', 'how long a free flow lasts',
      ASSUMED, 0.01, 600),
    S('pump.response_lag_s', float, 0.0, 's',
      'simulated pump: delay before a new rate takes effect (paced mode)', ASSUMED, 0, 60,
      read_only=True),
    S('pump.publish_period_s', float, 0.5, 's',
      'paced/HIL: period of delivered-rate and volume reports (wall clock)', ASSUMED, 0.01, 10),
    S('pump.backend', str, 'simulated', '-', 'pump driver backend', '-',
      choices=('simulated', 'serial'), read_only=True),
    S('pump.port', str, '', '-', 'serial: device path (e.g. /dev/ttyUSB0 or a stand-in pty)',
      '-', read_only=True),
    S('pump.baud', int, 19200, 'baud', 'serial: line speed', 'NE-1000 manual (default 19200)',
      300, 115200, read_only=True),
    S('pump.reply_timeout_s', float, 0.5, 's', 'serial: wait for each reply before a fault',
      ASSUMED, 0.01, 10, read_only=True),
    S('pump.poll_period_s', float, 0.5, 's', 'serial: period of volume/status polls (wall)',
      ASSUMED, 0.05, 10, read_only=True),
    S('pump.syringe_diameter_mm', float, 26.59, 'mm',
      'syringe inside diameter (serial: sent to the device; pump.profile ne1000: its top rate)',
      'BD 60 mL plastic syringe (NE-1000 manual, syringe table)', 0.1, 50, read_only=True),
    S('pump.device_safe_mode_s', int, 10, 's',
      "serial: the pump's own communication watchdog (SAF), 0 = off", 'NE-1000 manual',
      0, 255, read_only=True),
    S('pump.delivery_tolerance', float, 0.10, '-',
      'serial: relative measured-vs-commanded delivery error that counts as a fault', ASSUMED,
      0.001, 1, read_only=True),
    S('pump.device_time_scale', float, 1.0, '-',
      "serial: the device's minutes per wall minute (1: a real pump; a stand-in's "
      '--time-scale); paced, graph.real_time_factor must equal it',
      'a real pump runs on wall time', 1e-3, 1e4, read_only=True),
    S('supervisor.resume_after_fault', bool, True, '-',
      'after a pump fault (pump → inactive), request activate again until the device is healthy',
      ASSUMED),
    S('supervisor.activate_timeout_s', float, 30.0, 's',
      'wall time to bring the pump to active at start-up before the launch fails', ASSUMED,
      0.5, 3600),
    S('graph.mode', str, 'lockstep', '-',
      'lockstep: patient waits for each delivery (deterministic); paced: real-time factor',
      'msg_docs/architecture.md', choices=('lockstep', 'paced')),
    S('graph.real_time_factor', float, 1.0, '-', 'paced mode: sim seconds per wall second',
      ASSUMED, 0.01, 10000),
    S('graph.handshake_timeout_s', float, 15.0, 's',
      'lockstep: wall time the patient waits for the delivered rate before faulting', ASSUMED,
      0.1, 3600),
    S('graph.discovery_timeout_s', float, 30.0, 's',
      'wall time to wait for the other nodes at start-up', ASSUMED, 0.1, 3600),
    S('graph.target_source', str, '', '-',
      "the one node (in the loop's namespace) whose controller/target_request the controller "
      'obeys (its first DDS writer, locked); empty: no run-time target change is accepted',
      '-'),
    S('graph.sessions_file', str, '', '-',
      'a loop that runs one session per line of this JSON Lines file (run/sessions.py; '
      'fluid-ros trial --through-graph), lockstep only; empty: one session of these '
      'parameters', '-'),
    S('graph.expect_recorder', bool, False, '-',
      "loop nodes wait for the recorder's readers before starting (set by fluid-ros launch)",
      '-'),
    S('measurement.min_plausible_ml', float, 1000.0, 'mL', 'lowest accepted BV measurement',
      ASSUMED, 0, 20000),
    S('measurement.max_plausible_ml', float, 12000.0, 'mL', 'highest accepted BV measurement',
      ASSUMED, 0, 20000),
    S('measurement.max_consecutive_rejects', int, 3, '-',
      'rejected/missing measurements in a row before the controller falls back', ASSUMED, 0, 100),
    S('measurement.max_gap_min', float, 0.0, 'min',
      'longest time without a usable sample before the controller holds its fallback dose '
      '(rhc.fallback_rate_ml_min) with an alarm; 0 = the silence max_consecutive_rejects '
      'missed samples make: (rejects + 1) · sample period + turnaround − Δ', ASSUMED, 0, 600),
    S('observer.process_sigma_x1_ml', float, 2.0, 'mL', 'process noise on ΔV_B per period',
      ASSUMED, 0, 1000),
    S('observer.process_sigma_x2_ml_min', float, 0.5, 'mL/min',
      'process noise on the shift state per period', ASSUMED, 0, 1000),
    S('observer.measurement_sigma_ml', float, 0.0, 'mL',
      'blood-volume: measurement noise σ for the Kalman filter; 0 = derive from sensor.*',
      ASSUMED, 0, 5000),
    S('observer.initial_bv_sigma_ml', float, 0.0, 'mL',
      "prior σ of the initial BV; 0 = derive: a blood-volume sensor's σ, else 10 % of "
      'scenario.initial_bv_ml', ASSUMED + ' (10 %: a BV estimated from body size)', 0, 5000),
    S('observer.disturbance_sigma_ml_min', float, 0.5, 'mL/min',
      'offset-free: random-walk step σ of the unexplained net loss rate d per period '
      '(bleed + model error); 0 = no disturbance state (not offset-free)',
      ASSUMED + ' (tuned on the named scenarios, README)', 0, 100),
    S('observer.disturbance_prior_sigma_ml_min', float, 20.0, 'mL/min',
      'offset-free: prior σ of d at t = 0 (how large an unknown bleed may be)', ASSUMED, 0, 1000),
    S('rhc.rbf', str, 'gaussian', '-', 'radial basis function', 'Sec. II (global RBFs)',
      choices=('gaussian', 'multiquadric', 'inverse_multiquadric')),
    S('rhc.node_family', str, 'lgl', '-', 'node set on τ ∈ [−1, 1]', 'Sec. II (arbitrary nodes)',
      choices=('lgl', 'lg', 'cgl', 'equispaced')),
    S('rhc.n_nodes', int, 24, '-', 'RBF centres / nodes N', ASSUMED + ' (convergence study)',
      3, 200),
    S('rhc.epsilon', float, 0.0, '-', 'RBF shape parameter ε; 0 = conditioning guard chooses',
      ASSUMED, 0, 1e4),
    S('rhc.kappa_max', float, 1e8, '-', 'conditioning guard: max cond(Φ)', ASSUMED, 1, 1e16),
    S('rhc.solver', str, 'daqp', '-',
      'QP/NLP solver: daqp (its own API), qpoases (CasADi), ipopt (CasADi, as an NLP)',
      'bench/ measurement', choices=('daqp', 'qpoases', 'ipopt')),
    S('rhc.horizon_mode', str, 'shrinking', '-',
      'shrinking: to the end of the session (paper); moving: fixed length', PAPER,
      choices=('shrinking', 'moving')),
    S('rhc.horizon_min', float, 60.0, 'min', 'horizon length in moving mode', ASSUMED, 1, 600),
    S('rhc.q_track', float, 1.0, '-', 'weight on ((V_B − V*)/V*)² per min', ASSUMED, 0, 1e9),
    S('rhc.q_terminal', float, 0.0, '-', 'weight on the terminal relative error²', ASSUMED,
      0, 1e9),
    S('rhc.r_rate', float, 0.001, '-', 'weight on (u/u_max)² per min', ASSUMED, 0, 1e9),
    S('rhc.r_rate_change', float, 0.5, '-', 'weight on (u̇/(u_max/min))² per min (smooth dosing)',
      ASSUMED, 0, 1e9),
    S('rhc.control_continuity', bool, True, '-',
      'plan starts at the previous dose (paper: recent control as initial value)', PAPER),
    S('rhc.fallback_rate_ml_min', float, 0.0, 'mL/min',
      'dose when neither a new nor a shifted plan is available', ASSUMED, 0, 1000),
    S('rhc.hemorrhage_estimate_ml_min', float, 0.0, 'mL/min',
      'feed-forward bleed estimate v̂_ff over the horizon; 0: the bleed is unknown to the RHC '
      '(the observer estimates it)', ASSUMED, 0, 2000),
    S('rhc.urgency_deficit_ml', float, 500.0, 'mL',
      'dose when it matters: while the estimated BV is more than this below target and '
      'falling, no dose-change penalty or continuity holds the dose back; 0 = off',
      ASSUMED + ' (10 % of the paper target)', 0, 10000),
    S('pid.feedback', str, 'measured', '-',
      "measured: the raw BV (the paper's PID); estimate: the same Kalman estimate the RHC "
      'uses (separates filter from optimiser)', PAPER, choices=('measured', 'estimate')),
    S('pid.auto_tune', bool, True, '-', 'tune gains from the model (loop shaping)', ASSUMED),
    S('pid.phase_margin_deg', float, 60.0, 'deg', 'design phase margin for auto-tuning',
      'MATLAB PID Tuner default (60°)', 20, 89),
    S('pid.ti_td_ratio', float, 4.0, '-', 'Ti/Td during auto-tuning',
      'Åström & Hägglund (2006), classical PID', 1, 100),
    S('pid.kp', float, 0.05, '(mL/min)/mL', 'proportional gain when auto_tune is false',
      ASSUMED, 0, 100),
    S('pid.ki', float, 0.002, '(mL/min)/(mL·min)', 'integral gain when auto_tune is false',
      ASSUMED, 0, 100),
    S('pid.kd', float, 0.0, '(mL/min)·min/mL', 'derivative gain when auto_tune is false',
      ASSUMED, 0, 1000),
    S('pid.derivative_filter_n', float, 10.0, '-', 'derivative filter Td/N',
      'Åström & Hägglund (2006)', 1, 100),
)


SPEC_BY_NAME: dict[str, ParamSpec] = {s.name: s for s in SCHEMA}


def flatten(tree: Mapping[str, Any], prefix: str = '') -> dict[str, Any]:
    """Nested mapping → dotted names (the ROS 2 parameter naming).

    Parameters
    ----------
    tree : Mapping[str, Any]
        A nested mapping (e.g. a parameter file's ``ros__parameters``); a value that is a
        mapping is a group.
    prefix : str, optional
        Prepended to every name (the recursion passes ``'group.'``); default none.

    Returns
    -------
    dict
        Each leaf under its dotted name: ``{'pump': {'baud': 9600}}`` gives
        ``{'pump.baud': 9600}``.
    """
    out: dict[str, Any] = {}
    for k, v in tree.items():
        name = f'{prefix}{k}'
        if isinstance(v, Mapping):
            out.update(flatten(v, name + '.'))
        else:
            out[name] = v
    return out


def validate(values: Mapping[str, Any]) -> dict[str, Any]:
    """Defaults overlaid with ``values``; every name checked, cross-field rules applied.

    Parameters
    ----------
    values : Mapping[str, Any]
        Parameters by dotted name; those not given take their ``SCHEMA`` default.

    Returns
    -------
    dict
        The whole parameter set, each value coerced to its spec's type
        (``ParamSpec.validate``).

    Raises
    ------
    ParameterError
        If a name is unknown, a value has the wrong type or is out of range, or a cross-field
        rule fails: the plausible measurement range is empty, the bleed needs one rate per
        breakpoint, the safe or fallback rate exceeds u_max, the pump's backend, mode and
        simulated device disagree, the sensor's schedule is not whole control periods, the
        patient family rejects the set, or the session is not a whole number of control
        periods.
    """
    merged = {s.name: s.default for s in SCHEMA}
    for name, value in values.items():
        spec = SPEC_BY_NAME.get(name)
        if spec is None:
            raise ParameterError(f'{name}: unknown parameter')
        merged[name] = spec.validate(value)
    m = merged
    if m['measurement.min_plausible_ml'] >= m['measurement.max_plausible_ml']:
        raise ParameterError('measurement.min_plausible_ml must be below max_plausible_ml')
    if len(m['hemorrhage.breakpoints_min']) != len(m['hemorrhage.rates_ml_min']):
        raise ParameterError('hemorrhage.rates_ml_min: needs one rate per breakpoint')
    if m['pump.safe_rate_ml_min'] > m['pump.u_max_ml_min']:
        raise ParameterError('pump.safe_rate_ml_min exceeds pump.u_max_ml_min')
    if m['rhc.fallback_rate_ml_min'] > m['pump.u_max_ml_min']:
        raise ParameterError('rhc.fallback_rate_ml_min exceeds pump.u_max_ml_min')
    _check_pump(m)
    Schedule(m['scenario.control_period_min'], m['sensor.period_min'],
             m['sensor.turnaround_min'])     # whole control periods
    # the family's own rules (e.g. a colloid the FDA model was not calibrated for)
    registry.build(m['patient.model'], m, session_start(m))
    periods = m['scenario.duration_min'] / m['scenario.control_period_min']
    if abs(periods - round(periods)) > 1e-9:
        raise ParameterError('scenario.duration_min must be a whole number of control periods')
    return merged


def simulated_device(p: Mapping[str, Any]) -> bool:
    """True if the simulated pump is a device: a profile other than ideal, or faults.

    Parameters
    ----------
    p : Mapping[str, Any]
        Scenario parameters (``pump.profile``, ``pump.occlusion_probability``,
        ``pump.free_flow_probability``).

    Returns
    -------
    bool
        Whether the pump is simulated as a device rather than the ideal pump.
    """
    return (p['pump.profile'] != 'ideal' or p['pump.occlusion_probability'] > 0
            or p['pump.free_flow_probability'] > 0)


def _check_pump(m: Mapping[str, Any]) -> None:
    """The rules between the pump's backend, the loop's mode and the simulated device."""
    if m['pump.backend'] == 'serial':
        if not m['pump.port']:
            raise ParameterError('pump.port: the serial backend needs a device path')
        if m['graph.mode'] != 'paced':
            raise ParameterError('pump.backend: serial needs graph.mode paced (real hardware '
                                 'runs on wall time)')
        rtf, dts = m['graph.real_time_factor'], m['pump.device_time_scale']
        if abs(rtf - dts) > 1e-9 * max(rtf, dts):
            raise ParameterError(f'graph.real_time_factor {rtf:g} differs from '
                                 f'pump.device_time_scale {dts:g}: a real pump cannot be sped up '
                                 '(paced, they must be equal; 1 for a real pump)')
    if simulated_device(m) and (m['graph.mode'] != 'lockstep'
                                or m['pump.backend'] != 'simulated'):
        raise ParameterError('pump.profile and pump faults: the simulated device runs in '
                             'lockstep (a paced bench has its own device and '
                             'pump.response_lag_s)')
    if m['pump.fault_times_min'] and (m['graph.mode'] != 'lockstep'
                                      or m['pump.backend'] != 'simulated'):
        raise ParameterError('pump.fault_times_min: simulated alarms need the simulated pump in '
                             'lockstep (a real pump raises its own)')
    if m['graph.sessions_file'] and m['graph.mode'] != 'lockstep':
        raise ParameterError('graph.sessions_file: several sessions need graph.mode lockstep')
    if m['graph.mode'] == 'lockstep' and m['pump.response_lag_s'] > 0:
        raise ParameterError('pump.response_lag_s: a lag needs graph.mode paced')


def session_start(p: Mapping[str, Any]) -> SessionStart:
    """The patient's blood at t = 0 and what the pump infuses (``patient.family``).

    Parameters
    ----------
    p : Mapping[str, Any]
        Scenario parameters (``scenario.initial_bv_ml``, ``patient.hematocrit0``,
        ``patient.prior_loss_ml``, ``infusion.*``, ``patient.mchc_g_dl``).

    Returns
    -------
    SessionStart
        The session's start for the patient family.
    """
    return SessionStart(p['scenario.initial_bv_ml'], p['patient.hematocrit0'],
                        p['patient.prior_loss_ml'], p['infusion.fluid'], p['infusion.blood_hct'],
                        p['patient.mchc_g_dl'])


def render_markdown() -> str:
    """The parameter table of msg_docs/parameters.md (kept in sync by a test).

    Returns
    -------
    str
        A Markdown table, one row per ``SCHEMA`` entry, ending with a newline.
    """
    rows = ['| parameter | type | default | unit | range / choices | read-only | meaning | '
            'provenance |', '|---|---|---|---|---|---|---|---|']
    for s in SCHEMA:
        rng = ', '.join(s.choices) if s.choices else (
            f'[{s.lo:g}, {s.hi:g}]' if s.lo is not None and s.hi is not None else '')
        default = s.default if not isinstance(s.default, float) else f'{s.default:g}'
        rows.append(f'| `{s.name}` | {s.kind.__name__} | `{default}` | {s.unit} | {rng} | '
                    f'{"yes" if s.read_only else ""} | {s.description} | {s.provenance} |')
    return '\n'.join(rows) + '\n'
