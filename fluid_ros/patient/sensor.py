"""What the patient's sensors report: one interface, four kinds (``sensor.kind``).

Every sensor reads one of the patient's outputs (``family.OUTPUTS``) at its own sample
times and delivers each reading a turnaround later, tagged with the time it was taken
(:class:`Sample`). The controller fuses it at that time (control/observer.py).

* ``blood-volume`` (the paper's): V_B plus white noise of at most ±250 mL (Sec. III-B, "up
  to 5 %" of BV). ``uniform`` draws e ~ U[−a, a] (bounded: |e| ≤ a by construction),
  ``gaussian`` e ~ N(0, a²), ``none`` is the noiseless case.
* ``hemoglobin``: a continuous noninvasive monitor (SpHb-like), Hb [g/dL] plus a bias b
  drawn once per session and AR(1) noise n_k = φ n_{k−1} + √(1 − φ²) σ_n ε_k with
  φ = exp(−T/τ) (T its sample period, τ the correlation time). The defaults reproduce the
  published precision: Tang et al., BMC Anesthesiol 2019, 19:80, limits of agreement
  −2.3 … +1.7 g/dL, i.e. mean bias −0.3 g/dL and SD (1.7 + 2.3)/(2 · 1.96) = 1.02 g/dL,
  split (``assumed``, no source separates them) into equal between-session (bias) and
  within-session (AR) variances of 0.72² each.
* ``lab-hematocrit``: intermittent blood samples (every ``sensor.period_min``) whose
  hematocrit H [-] comes back ``sensor.turnaround_min`` later, with the analyser's white
  noise N(0, σ_H²).
* ``arterial-line``: the mean arterial pressure [mmHg] of an invasive line (families that
  model it: fda-cvs-2024), every period, with the transducer's white noise N(0, σ²). For an
  outside controller dosing on pressure (msg_docs/controller_contract.md); the built-in
  controllers estimate blood volume and refuse it.

Sample times are whole multiples of the control period Δ, and so is the turnaround: the
node graph steps in periods and a lockstep run must be able to reproduce them exactly.

**Faults** any sensor can have, each an independent chance per sample (``Faults``):

* a dropout: no usable reading, delivered as NaN (the controller coasts on its estimate
  until its gap ``measurement.max_gap_min`` is exceeded, then holds its safe dose, with an
  alarm);
* a stuck value: the reading freezes at the last one for ``stuck_duration_min``;
* an artefact (spike): ± ``spike_amplitude_ml`` (blood volume) or ± ``spike_fraction`` of
  the reading (hemoglobin, hematocrit) on top of it, sign at random.

Noise and faults draw from separate seeded generators (``[seed]``, ``[seed, 1]``), so a run
without faults has exactly the noise it had before they existed, and a run is reproducible
from (scenario, seed). Fault rates are the user's (``assumed``).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections import deque
from dataclasses import dataclass
from typing import Mapping

import numpy as np

from fluid_ros.errors import ParameterError, require_range

NOISE_MODELS = ('none', 'uniform', 'gaussian')
# kind → (the patient output it reads, its unit)
KINDS: dict[str, tuple[str, str]] = {'blood-volume': ('true_bv_ml', 'mL'),
                                     'hemoglobin': ('hemoglobin_g_dl', 'g/dL'),
                                     'lab-hematocrit': ('hematocrit', '-'),
                                     'arterial-line': ('map_mmhg', 'mmHg')}


@dataclass(frozen=True)
class Sample:
    """One reading as a controller receives it: when it was taken [min], its value."""

    t_sample_min: float
    value: float                 # in the kind's unit (KINDS); NaN: a dropout
    kind: str = 'blood-volume'

    @property
    def blood_volume_ml(self) -> float:
        """The BV [mL] a blood-volume sensor read; NaN for any other kind."""
        return self.value if self.kind == 'blood-volume' else math.nan


def nothing_new(kind: str) -> Sample:
    """What a controller gets in a period without a delivery (a NaN time).

    Parameters
    ----------
    kind : str
        The sensor kind (a key of ``KINDS``).

    Returns
    -------
    Sample
        A sample of that kind whose time and value are both NaN.
    """
    return Sample(math.nan, math.nan, kind)


def sample_fields(s: Sample) -> dict[str, float]:
    """The delivered sample in the ``patient/step`` record: its time [min] and value.

    Parameters
    ----------
    s : Sample
        The sample delivered (NaN fields if none, :func:`nothing_new`).

    Returns
    -------
    dict of str to float
        ``sample_time_min`` [min] and ``sample_value`` (in the kind's unit, ``KINDS``).
    """
    return {'sample_time_min': s.t_sample_min, 'sample_value': s.value}


@dataclass(frozen=True)
class Schedule:
    """Sample every ``period_min``, delivered ``turnaround_min`` later (both whole periods Δ)."""

    control_period_min: float = 1.0
    period_min: float = 0.0          # 0: every control period
    turnaround_min: float = 0.0

    def __post_init__(self) -> None:
        h = require_range('scenario.control_period_min', self.control_period_min, 0.0, 600.0,
                          lo_open=True)
        for name in ('period_min', 'turnaround_min'):
            v = require_range(f'sensor.{name}', getattr(self, name), 0.0, 600.0)
            if abs(v / h - round(v / h)) > 1e-9:
                raise ParameterError(f'sensor.{name}: {v:g} min is not a whole number of '
                                     f'control periods ({h:g} min)')

    @property
    def every(self) -> int:
        """Control periods between samples."""
        return max(1, round(self.period_min / self.control_period_min))

    @property
    def delay(self) -> int:
        """Control periods from a sample to its delivery."""
        return round(self.turnaround_min / self.control_period_min)

    @property
    def sample_period_min(self) -> float:
        """Time between samples T [min]."""
        return self.every * self.control_period_min

    @property
    def plain(self) -> bool:
        """One sample per control period, delivered at once (the paper's sensor)."""
        return self.every == 1 and self.delay == 0


@dataclass(frozen=True)
class Faults:
    """Per-sample fault chances [-] and their sizes (``sensor.*``; none by default)."""

    dropout_probability: float = 0.0
    stuck_probability: float = 0.0
    stuck_duration_min: float = 5.0
    spike_probability: float = 0.0
    spike_amplitude_ml: float = 1000.0
    spike_fraction: float = 0.2

    def __post_init__(self) -> None:
        for name in ('dropout_probability', 'stuck_probability', 'spike_probability'):
            require_range(f'sensor.{name}', getattr(self, name), 0.0, 1.0)
        require_range('sensor.stuck_duration_min', self.stuck_duration_min, 0.0, 600.0)
        require_range('sensor.spike_amplitude_ml', self.spike_amplitude_ml, 0.0, 10000.0)
        require_range('sensor.spike_fraction', self.spike_fraction, 0.0, 0.9)

    @property
    def any(self) -> bool:
        return bool(self.dropout_probability or self.stuck_probability
                    or self.spike_probability)


class Sensor(ABC):
    """A sensor: its reading model (a subclass), its schedule and its faults.

    Parameters
    ----------
    seed : int, optional
        Seeds the noise generator (``[seed]``) and the fault generator (``[seed, 1]``).
        Default 0.
    faults : Faults or None, optional
        The fault chances and sizes. Default None: ``Faults()``, no faults.
    schedule : Schedule or None, optional
        When samples are taken and delivered. Default None: ``Schedule()``, one sample
        per control period of 1 min, delivered at once.
    """

    kind = ''

    def __init__(self, seed: int = 0, faults: Faults | None = None,
                 schedule: Schedule | None = None) -> None:
        self.seed = int(seed)
        self.schedule = schedule or Schedule()
        self.faults = faults or Faults()
        self._rng = np.random.default_rng(self.seed)
        self._fault_rng = np.random.default_rng([self.seed, 1])
        self._stuck_samples = int(round(self.faults.stuck_duration_min
                                        / self.schedule.sample_period_min))
        self._stuck_left, self._last = 0, math.nan
        self._queue: deque[tuple[int, Sample]] = deque()
        self.counts = {'samples': 0, 'dropouts': 0, 'stuck': 0, 'spikes': 0}

    @property
    def output(self) -> str:
        """The patient output this sensor reads (``family.OUTPUTS``)."""
        return KINDS[self.kind][0]

    @abstractmethod
    def _read(self, true_value: float) -> float:
        """One noisy reading of the true value (its own generator, one call per sample)."""

    @abstractmethod
    def _spike(self, value: float) -> float:
        """The size of an artefact on this reading."""

    def measure(self, true_value: float) -> float:
        """One reading of the true value; NaN for a dropout."""
        z = self._read(true_value)
        if not self.faults.any:
            return z
        return self._faulty(z)

    def sample(self, t_min: float, outputs: Mapping[str, float]) -> Sample | None:
        """The sample delivered at the control instant t_k, or None between deliveries.

        Called at every t_k: takes a sample if one is due; what it returns was taken
        ``turnaround_min`` ago.
        """
        k = round(t_min / self.schedule.control_period_min)
        if k % self.schedule.every == 0:
            z = self.measure(float(outputs[self.output]))
            self._queue.append((k + self.schedule.delay, Sample(float(t_min), z, self.kind)))
        if self._queue and self._queue[0][0] <= k:
            return self._queue.popleft()[1]
        return None

    def _faulty(self, z: float) -> float:
        """The faults of one sample: three uniform draws per sample, whatever happens."""
        f, c = self.faults, self.counts
        drop, stuck, spike = self._fault_rng.uniform(size=3)
        sign = 1.0 if self._fault_rng.uniform() < 0.5 else -1.0
        c['samples'] += 1
        if self._stuck_left == 0 and stuck < f.stuck_probability and math.isfinite(self._last):
            self._stuck_left = self._stuck_samples
        if self._stuck_left > 0:
            self._stuck_left -= 1
            c['stuck'] += 1
            z = self._last
        elif spike < f.spike_probability:
            c['spikes'] += 1
            z = z + sign * self._spike(z)
        if drop < f.dropout_probability:
            c['dropouts'] += 1
            return math.nan
        self._last = z
        return z


class BloodVolumeSensor(Sensor):
    """The paper's sensor: V_B [mL] plus seeded white noise (none, uniform or gaussian).

    Parameters
    ----------
    noise : str, optional
        The noise model, one of ``NOISE_MODELS``: ``'none'`` (default), ``'uniform'``
        e ~ U[−a, a] or ``'gaussian'`` e ~ N(0, a²).
    amplitude_ml : float, optional
        The noise amplitude a [mL], in [0, 5000]: the half-width of the uniform noise, the
        standard deviation of the gaussian; unused for ``'none'``. Default 0.
    seed : int, optional
        Seeds the noise and fault generators (:class:`Sensor`). Default 0.
    faults : Faults or None, optional
        The fault chances and sizes. Default None: no faults.
    control_period_min : float, optional
        Used only when ``schedule`` is None: the control period Δ [min] of the default
        schedule, ``Schedule(control_period_min)`` (one sample per period, delivered at
        once). Default 1.
    schedule : Schedule or None, optional
        When samples are taken and delivered; overrides ``control_period_min``. Default
        None.

    Raises
    ------
    ParameterError
        If ``noise`` is not one of ``NOISE_MODELS``, or ``amplitude_ml`` is not a finite
        number in [0, 5000].
    """

    kind = 'blood-volume'

    def __init__(self, noise: str = 'none', amplitude_ml: float = 0.0, seed: int = 0,
                 faults: Faults | None = None, control_period_min: float = 1.0,
                 schedule: Schedule | None = None) -> None:
        if noise not in NOISE_MODELS:
            raise ParameterError(f'sensor.noise: {noise!r} is not one of {list(NOISE_MODELS)}')
        self.noise = noise
        self.amplitude_ml = require_range('sensor.noise_amplitude_ml', amplitude_ml, 0.0, 5000.0)
        super().__init__(seed, faults, schedule or Schedule(control_period_min))

    @property
    def sigma_ml(self) -> float:
        """Standard deviation of the noise [mL] (uniform: a/√3)."""
        if self.noise == 'uniform':
            return self.amplitude_ml / math.sqrt(3.0)
        if self.noise == 'gaussian':
            return self.amplitude_ml
        return 0.0

    def _read(self, true_value: float) -> float:
        if self.noise == 'uniform':
            return float(true_value + self._rng.uniform(-self.amplitude_ml, self.amplitude_ml))
        if self.noise == 'gaussian':
            return float(true_value + self._rng.normal(0.0, self.amplitude_ml))
        return float(true_value)

    def _spike(self, value: float) -> float:
        return self.faults.spike_amplitude_ml


class HemoglobinSensor(Sensor):
    """SpHb-like: Hb [g/dL] + a per-session bias b + AR(1) noise n (module docstring).

    The bias b is drawn once, at construction, from N(mean, sd²); the AR(1) noise starts
    from its stationary distribution N(0, σ_n²) and has φ = exp(−T/τ), T the schedule's
    sample period.

    Parameters
    ----------
    bias_g_dl : float, optional
        The mean of the per-session bias b [g/dL], in [−5, 5]. Default −0.3.
    bias_sd_g_dl : float, optional
        The standard deviation of b between sessions [g/dL], in [0, 5]. Default 0.72.
    noise_sd_g_dl : float, optional
        The stationary standard deviation σ_n of the AR(1) noise [g/dL], in [0, 5].
        Default 0.72.
    correlation_min : float, optional
        The noise's correlation time τ [min], in [0, 600]; 0 gives φ = 0, white noise.
        Default 10.
    seed : int, optional
        Seeds the noise and fault generators (:class:`Sensor`). Default 0.
    faults : Faults or None, optional
        The fault chances and sizes. Default None: no faults.
    schedule : Schedule or None, optional
        When samples are taken and delivered. Default None: ``Schedule()``.

    Raises
    ------
    ParameterError
        If a parameter is not a finite number within its range (``require_range``).
    """

    kind = 'hemoglobin'

    def __init__(self, bias_g_dl: float = -0.3, bias_sd_g_dl: float = 0.72,
                 noise_sd_g_dl: float = 0.72, correlation_min: float = 10.0, seed: int = 0,
                 faults: Faults | None = None, schedule: Schedule | None = None) -> None:
        super().__init__(seed, faults, schedule)
        self.bias_mean_g_dl = require_range('sensor.hb_bias_g_dl', bias_g_dl, -5.0, 5.0)
        self.bias_sd_g_dl = require_range('sensor.hb_bias_sd_g_dl', bias_sd_g_dl, 0.0, 5.0)
        self.noise_sd_g_dl = require_range('sensor.hb_noise_sd_g_dl', noise_sd_g_dl, 0.0, 5.0)
        tau = require_range('sensor.hb_correlation_min', correlation_min, 0.0, 600.0)
        self.phi = math.exp(-self.schedule.sample_period_min / tau) if tau > 0 else 0.0
        # the session's bias first, then the stationary start of the AR(1) noise
        self.bias_g_dl = float(self.bias_mean_g_dl + self.bias_sd_g_dl * self._rng.normal())
        self._n = float(self.noise_sd_g_dl * self._rng.normal())
        self._first = True

    def _read(self, true_value: float) -> float:
        if self._first:
            self._first = False
        else:
            self._n = float(self.phi * self._n + math.sqrt(1.0 - self.phi ** 2)
                            * self.noise_sd_g_dl * self._rng.normal())
        return float(true_value + self.bias_g_dl + self._n)

    def _spike(self, value: float) -> float:
        return self.faults.spike_fraction * abs(value)


class WhiteNoiseSensor(Sensor):
    """An output plus the instrument's white noise N(0, σ²); an artefact a fraction of it.

    A subclass names its kind and the parameter σ comes from (``sd_name``, ``sd_default``,
    ``sd_max``).

    Parameters
    ----------
    sd : float or None, optional
        The noise's standard deviation σ, in the kind's unit (``KINDS``), in
        [0, ``sd_max``]. Default None: ``sd_default``.
    seed : int, optional
        Seeds the noise and fault generators (:class:`Sensor`). Default 0.
    faults : Faults or None, optional
        The fault chances and sizes. Default None: no faults.
    schedule : Schedule or None, optional
        When samples are taken and delivered. Default None: ``Schedule()``.

    Raises
    ------
    ParameterError
        If σ is not a finite number in [0, ``sd_max``] (``require_range``).
    """

    sd_name: str = ''             # the parameter σ comes from (schema), its default, its bound
    sd_default: float = 0.0
    sd_max: float = 0.0

    def __init__(self, sd: float | None = None, seed: int = 0, faults: Faults | None = None,
                 schedule: Schedule | None = None) -> None:
        super().__init__(seed, faults, schedule)
        self.sd = require_range(self.sd_name, self.sd_default if sd is None else sd, 0.0,
                                self.sd_max)

    def _read(self, true_value: float) -> float:
        return float(true_value + self.sd * self._rng.normal())

    def _spike(self, value: float) -> float:
        return self.faults.spike_fraction * abs(value)


class LabHematocritSensor(WhiteNoiseSensor):
    """Lab hematocrit H [-]: intermittent samples, the analyser's white noise N(0, σ_H²)."""

    kind, sd_name, sd_default, sd_max = 'lab-hematocrit', 'sensor.hct_sd', 0.01, 0.2


class ArterialLineSensor(WhiteNoiseSensor):
    """An arterial line's MAP [mmHg]: the transducer's white noise N(0, σ_MAP²)."""

    kind, sd_name, sd_default, sd_max = 'arterial-line', 'sensor.map_sd_mmhg', 2.0, 50.0
