"""Infusion pumps as they are: device profiles and a stateful delivery model (no ROS here).

A :class:`PumpProfile` says what one device can do: its settable rate range and rate grid,
its dead times, its reservoir (a syringe, or a bag: none) and its stated accuracy, each
number with its source in ``provenance``. A :class:`DeliveryModel` is one such device over a
session: each control period it takes the rate the safety layer accepted
(fluid_ros/pump/safety.py) and returns what reached the patient, as a piecewise-constant
rate (:class:`Delivery`).

The rules (msg_docs/pumps.md):

* **Set rate.** Above the device maximum: the maximum. Then floored onto the device's rate
  grid (never rounded up: the device must not deliver more than asked, as the safety layer
  and the NE-1000 codec do). A non-zero rate below the device minimum stops the device.
* **Dead times.** From stopped, a new rate flows after ``start_lag_s`` (nothing before); a
  new rate while the device is still starting keeps the start's remaining dead time. While
  running, a new rate takes effect after ``change_lag_s`` (the old rate until then); a newer
  rate during that wait replaces it and the wait starts again. Stopping is immediate. A
  rate equal to the one set changes nothing.
* **Refills.** A syringe's remaining volume is tracked across periods; when it runs out
  the flow stops for ``refill_s`` (the operator exchanges the syringe; the patient gets
  nothing), then continues from a full syringe. A refill can straddle a period's end.
* **Gain.** The device's flow is ``gain`` × its set rate, ``gain`` drawn once per session,
  uniform in [1 − accuracy, 1 + accuracy]: the manufacturers state a band, not a
  distribution, and a uniform is the least informed choice that keeps every device inside
  its band. Short-term fluctuation within the band (trumpet curves) is not modelled.
* **Faults** (:class:`PumpFaults`), drawn once per control period at its start: an
  occlusion (nothing reaches the patient for its duration; the reservoir does not drain),
  a free-flow episode (``free_flow_rate_ml_min`` whatever the command, without the gain,
  drawn from the reservoir). Neither starts while one of its kind is on; an occlusion
  blocks a free flow too.

Random streams: faults from ``numpy.random.default_rng([seed, 2])`` (two draws per period,
faults or not), the gain from ``[seed, 3]`` (the sensor uses ``[seed, 1]``); nothing else's
stream changes. The 'ideal' profile without faults is today's pump exactly: one segment
``(period, rate)`` per period, gain 1.0.

Sources (details per number in each profile's ``provenance``): New Era Pump Systems,
*NE-1000 Syringe Pump User Manual*, Publication #1200-01 (sec. 10.2.1 number format;
sec. 12.5 speed limits and sec. 12.7 syringe table as transcribed in
K-Dense-AI/lab-instrument-mcps, labmcp_new_era/driver.py); *NE-500/NE-501 User Manual*,
Publication #1200-02, sec. 5.4.1 (the NE-1000 series' rate change while pumping); BD
*Alaris GP plus volumetric pump* brochure (specifications); FDA 510(k) summaries K141654
and K242735 (Belmont Rapid Infuser RI-2).
"""
# Over 300 lines: the device table with its provenance, beside the delivery model.

from __future__ import annotations

import copy
import math
import numbers
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Mapping

import numpy as np

from fluid_ros.errors import ParameterError, require_range

_EPS_MIN = 1e-12     # a timer or the rest of a period below this [min] is over (round-off)
_EPS_ML = 1e-12      # a reservoir below this [mL] is empty


@dataclass(frozen=True)
class PumpProfile:
    """What one infusion device can do [mL/min, s, mL, fraction].

    ``resolution_ml_min`` is the rate step (0: none); ``rate_digits`` > 0 adds the rule of a
    device that takes a rate of at most that many digits (NE-1000: 4, in mL/min), whose step
    then grows tenfold per decade from ``resolution_ml_min`` up. ``reservoir_ml`` None: fed
    from a bag, no refills. ``provenance``: field name → source, or "assumed: why".
    """

    name: str
    min_rate_ml_min: float
    max_rate_ml_min: float
    resolution_ml_min: float
    start_lag_s: float
    change_lag_s: float
    reservoir_ml: float | None
    refill_s: float
    accuracy: float
    provenance: Mapping[str, str] = field(hash=False)
    rate_digits: int = 0

    def __post_init__(self) -> None:
        where = f'pump profile {self.name!r}'
        require_range(f'{where}: max_rate_ml_min', self.max_rate_ml_min, 0.0, 1000.0,
                      lo_open=True)
        require_range(f'{where}: min_rate_ml_min', self.min_rate_ml_min, 0.0,
                      self.max_rate_ml_min)
        require_range(f'{where}: resolution_ml_min', self.resolution_ml_min, 0.0,
                      self.max_rate_ml_min)
        for name in ('start_lag_s', 'change_lag_s', 'refill_s'):
            require_range(f'{where}: {name}', getattr(self, name), 0.0, 3600.0)
        if self.reservoir_ml is not None:
            require_range(f'{where}: reservoir_ml', self.reservoir_ml, 0.1, 20000.0)
        require_range(f'{where}: accuracy', self.accuracy, 0.0, 0.5)
        if isinstance(self.rate_digits, bool) or not isinstance(self.rate_digits, int) \
                or not 0 <= self.rate_digits <= 12:
            raise ParameterError(f'{where}: rate_digits must be an integer in [0, 12], '
                                 f'got {self.rate_digits!r}')
        if self.rate_digits and self.resolution_ml_min <= 0.0:
            raise ParameterError(f'{where}: rate_digits needs a resolution_ml_min > 0')
        object.__setattr__(self, 'provenance', MappingProxyType(dict(self.provenance)))

    def step_ml_min(self, rate_ml_min: float) -> float:
        """The device's rate step at ``rate_ml_min`` [mL/min] (0: no grid).

        With ``rate_digits`` d: the step of a d-digit number in the rate's decade, never
        finer than ``resolution_ml_min`` (NE-1000: 9.999 → 0.001, 10.00 → 0.01).
        """
        step = self.resolution_ml_min
        if self.rate_digits and rate_ml_min > 0.0:
            e = math.floor(math.log10(rate_ml_min))
            if 10.0 ** (e + 1) <= rate_ml_min:         # log10 round-off at a decade
                e += 1
            elif 10.0 ** e > rate_ml_min:
                e -= 1
            step = max(step, 10.0 ** (e + 1 - self.rate_digits))
        return step

    def device_rate(self, rate_ml_min: float) -> tuple[float, tuple[str, ...]]:
        """The rate the device is set to for a request [mL/min], and why it differs.

        Clamped to the maximum, floored onto the grid (never up), and 0 (stopped) when
        non-zero but below the device's lowest rate.
        """
        events = []
        rate = rate_ml_min
        if rate > self.max_rate_ml_min:
            events.append(f'rate {rate_ml_min:g} above device maximum '
                          f'{self.max_rate_ml_min:g}: set to the maximum')
            rate = self.max_rate_ml_min
        step = self.step_ml_min(rate)
        if step > 0.0:
            rate = min(rate, round(math.floor(rate / step + 1e-9) * step, 12))
        if rate_ml_min > 0.0 and (rate < self.min_rate_ml_min * (1.0 - 1e-12) or rate == 0.0):
            lowest = self.min_rate_ml_min if self.min_rate_ml_min > 0.0 else step
            events.append(f'rate {rate_ml_min:g} below device minimum {lowest:g}: stopped')
            rate = 0.0
        return rate, tuple(events)


@dataclass(frozen=True)
class PumpFaults:
    """Device faults, each drawn once per control period [probability, min, mL/min].

    ``occlusion_duration_min`` 5: assumed (alarm, then someone clears the line).
    ``free_flow_rate_ml_min`` 100: assumed, about the gravity flow of an open set through an
    18 G peripheral cannula (no source checked here).
    """

    occlusion_probability: float = 0.0
    occlusion_duration_min: float = 5.0
    free_flow_probability: float = 0.0
    free_flow_rate_ml_min: float = 100.0
    free_flow_duration_min: float = 1.0

    def __post_init__(self) -> None:
        require_range('pump faults: occlusion_probability', self.occlusion_probability,
                      0.0, 1.0)
        require_range('pump faults: occlusion_duration_min', self.occlusion_duration_min,
                      0.0, 1440.0, lo_open=True)
        require_range('pump faults: free_flow_probability', self.free_flow_probability,
                      0.0, 1.0)
        require_range('pump faults: free_flow_rate_ml_min', self.free_flow_rate_ml_min,
                      0.0, 1000.0)
        require_range('pump faults: free_flow_duration_min', self.free_flow_duration_min,
                      0.0, 1440.0, lo_open=True)


@dataclass(frozen=True)
class Delivery:
    """What reached the patient over one control period [min, mL/min, mL].

    ``segments``: (duration_min, rate_ml_min), piecewise constant, in order; the durations
    sum to the period (to round-off). ``volume_ml`` = Σ duration × rate; ``mean_rate_ml_min``
    = volume / period (the one segment's rate when there is one). ``set_rate_ml_min``: the
    rate the device was set to (after range and grid). ``events``: what happened, readable.
    """

    segments: tuple[tuple[float, float], ...]
    volume_ml: float
    mean_rate_ml_min: float
    set_rate_ml_min: float
    events: tuple[str, ...]


def _number(name: str, value: object) -> float:
    """``value`` as a float if it is a real number (not a bool), else ParameterError."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ParameterError(f'pump delivery: {name} must be a number, got {value!r}')
    return float(value)


class DeliveryModel:
    """One device over a session: what it is set to, what flows, and when.

    Deterministic given the profile, the seed, the faults and the commands. ``gain``: the
    device's flow per set rate, drawn once (module docstring).

    Parameters
    ----------
    profile : PumpProfile
        The device.
    seed : int
        The session's seed (≥ 0): the faults' stream is ``[seed, 2]``, the gain's
        ``[seed, 3]``.
    faults : PumpFaults, optional
        The device's faults. Default None: none, and no fault draws.

    Raises
    ------
    ParameterError
        When ``profile`` is not a PumpProfile, ``faults`` is neither PumpFaults nor None,
        or ``seed`` is not an integer ≥ 0.
    """

    def __init__(self, profile: PumpProfile, seed: int,
                 faults: PumpFaults | None = None) -> None:
        if not isinstance(profile, PumpProfile):
            raise ParameterError(f'pump delivery: profile must be a PumpProfile, '
                                 f'got {profile!r}')
        if faults is not None and not isinstance(faults, PumpFaults):
            raise ParameterError(f'pump delivery: faults must be PumpFaults or None, '
                                 f'got {faults!r}')
        if isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or seed < 0:
            raise ParameterError(f'pump delivery: seed must be an integer ≥ 0, got {seed!r}')
        self.profile, self.faults = profile, faults
        self._fault_rng = np.random.default_rng([int(seed), 2])
        draw = float(np.random.default_rng([int(seed), 3]).uniform(-1.0, 1.0))
        self.gain = 1.0 + profile.accuracy * draw
        self._target = 0.0                                # the rate the device is set to
        self._flowing = 0.0                               # its mechanism's rate now
        self._pending: tuple[float, float] | None = None  # (rate, min until it flows)
        self._reservoir_ml = profile.reservoir_ml
        self._refilling, self._refill_min = False, 0.0
        self._occlusion_min = self._free_flow_min = 0.0

    def __deepcopy__(self, memo: dict) -> DeliveryModel:
        """A copy with its own fault generator; the profile and faults are immutable, shared."""
        new = copy.copy(self)
        new._fault_rng = copy.deepcopy(self._fault_rng, memo)
        return new

    @property
    def reservoir_ml(self) -> float | None:
        """Volume left in the syringe [mL] (None: bag-fed)."""
        return self._reservoir_ml

    def set_rate(self, rate_ml_min: float) -> float:
        """The rate the device would be set to for a request [mL/min]; changes nothing.

        Range, then grid (floored), then the minimum: :meth:`PumpProfile.device_rate`.
        """
        return self.profile.device_rate(self._check_rate(rate_ml_min))[0]

    def deliver(self, rate_ml_min: float, period_min: float) -> Delivery:
        """One control period of ``period_min`` under a newly commanded rate [mL/min].

        Applies the command (dead times), draws the period's faults, then runs the device
        event by event (dead time over, syringe empty, refill done, fault over, period end).
        """
        rate = self._check_rate(rate_ml_min)
        period = _number('period_min', period_min)
        if not (math.isfinite(period) and 0.0 < period <= 1440.0):
            raise ParameterError(f'pump delivery: period {period_min!r} min must be in '
                                 f'(0, 1440]')
        set_rate, why = self.profile.device_rate(rate)
        events = list(why)
        self._command(set_rate)
        events += self._draw_faults()
        segments: list[tuple[float, float]] = []
        t = 0.0
        while True:
            events += self._expire()
            flow = self._flow_ml_min()
            dt = min(period - t, self._next_event_min(flow))
            last = period - t - dt <= _EPS_MIN
            dt = period - t if last else dt
            segments.append((dt, flow))
            self._advance(dt, flow)
            if last:
                break
            t += dt
        events += self._expire()
        merged = _merge(segments)
        volume = sum(d * r for d, r in merged)
        mean = merged[0][1] if len(merged) == 1 else volume / period
        return Delivery(tuple(merged), volume, mean, set_rate, tuple(events))

    @staticmethod
    def _check_rate(rate_ml_min: object) -> float:
        rate = _number('rate_ml_min', rate_ml_min)
        if not (math.isfinite(rate) and rate >= 0.0):
            raise ParameterError(f'pump delivery: rate {rate_ml_min!r} mL/min is not a rate '
                                 f'(must be finite and ≥ 0)')
        return rate + 0.0                                 # -0.0 → 0.0

    def _command(self, rate: float) -> None:
        """Apply a new set rate: the dead-time rules of the module docstring."""
        if rate == self._target:
            return
        self._target = rate
        if rate == 0.0:
            self._flowing, self._pending = 0.0, None      # stopping is immediate
        elif rate == self._flowing:
            self._pending = None                          # back to what already flows
        elif self._flowing == 0.0:                        # stopped, or still starting
            wait = self._pending[1] if self._pending else self.profile.start_lag_s / 60.0
            self._pending = (rate, wait)
        else:
            self._pending = (rate, self.profile.change_lag_s / 60.0)

    def _draw_faults(self) -> list[str]:
        """This period's fault draws (two, always), starting episodes at the period start."""
        f = self.faults
        if f is None:
            return []
        u_occlusion, u_free_flow = self._fault_rng.random(2)
        events = []
        if self._occlusion_min <= _EPS_MIN and u_occlusion < f.occlusion_probability:
            self._occlusion_min = f.occlusion_duration_min
            events.append(f'occlusion for {f.occlusion_duration_min:g} min')
        if self._free_flow_min <= _EPS_MIN and u_free_flow < f.free_flow_probability:
            self._free_flow_min = f.free_flow_duration_min
            events.append(f'free flow {f.free_flow_rate_ml_min:g} mL/min for '
                          f'{f.free_flow_duration_min:g} min')
        return events

    def _expire(self) -> list[str]:
        """End what is over now: a dead time, a refill, a fault; start a due refill."""
        events = []
        if self._pending is not None and self._pending[1] <= _EPS_MIN:
            self._flowing, self._pending = self._pending[0], None
        if self._reservoir_ml is not None and not self._refilling \
                and self._reservoir_ml <= _EPS_ML:
            self._refilling, self._refill_min = True, self.profile.refill_s / 60.0
            events.append(f'refill {self.profile.refill_s:g} s')
        if self._refilling and self._refill_min <= _EPS_MIN:
            self._refilling, self._refill_min = False, 0.0
            self._reservoir_ml = self.profile.reservoir_ml
        if self._occlusion_min <= _EPS_MIN:
            self._occlusion_min = 0.0
        if self._free_flow_min <= _EPS_MIN:
            self._free_flow_min = 0.0
        return events

    def _flow_ml_min(self) -> float:
        """What reaches the patient now [mL/min]."""
        if self._refilling or self._occlusion_min > 0.0:
            return 0.0
        if self._free_flow_min > 0.0:
            return self.faults.free_flow_rate_ml_min
        return self.gain * self._flowing

    def _next_event_min(self, flow: float) -> float:
        """Minutes until the next change of state (inf: none)."""
        times = [math.inf]
        if self._pending is not None:
            times.append(self._pending[1])
        if self._refilling:
            times.append(self._refill_min)
        times += [m for m in (self._occlusion_min, self._free_flow_min) if m > 0.0]
        if self._reservoir_ml is not None and flow > 0.0:
            times.append(self._reservoir_ml / flow)
        return min(times)

    def _advance(self, dt: float, flow: float) -> None:
        """Let ``dt`` minutes pass at ``flow``."""
        if self._pending is not None:
            self._pending = (self._pending[0], self._pending[1] - dt)
        if self._refilling:
            self._refill_min -= dt
        self._occlusion_min = max(0.0, self._occlusion_min - dt)
        self._free_flow_min = max(0.0, self._free_flow_min - dt)
        if self._reservoir_ml is not None and flow > 0.0:
            self._reservoir_ml = max(0.0, self._reservoir_ml - flow * dt)


EVENT_KINDS = {'above device maximum': 'above_maximum', 'below device minimum': 'below_minimum',
               'occlusion': 'occlusion', 'free flow': 'free_flow', 'refill': 'refill'}


def event_kind(event: str) -> str:
    """The kind of a ``Delivery.events`` entry (a key of the run's ``pump_events`` counts).

    Parameters
    ----------
    event : str
        One entry of ``Delivery.events``.

    Returns
    -------
    str
        The kind of the first phrase of ``EVENT_KINDS`` the entry contains, else
        ``'other'``.
    """
    return next((k for phrase, k in EVENT_KINDS.items() if phrase in event), 'other')


class PeriodDevice:
    """A DeliveryModel driven once per control period of a lockstep loop.

    A second rate for the same period replaces the first (the device is rewound to the
    period's start), as the pump's volume accounting does (safety.PumpSafety.deliver_period):
    a burst of commands neither drains a syringe twice nor draws a period's faults twice.

    Parameters
    ----------
    model : DeliveryModel
        The device, at the start of the session.
    """

    def __init__(self, model: DeliveryModel) -> None:
        self.model = model
        self._period: int | None = None
        self._at_start: DeliveryModel | None = None

    def deliver(self, period: int, rate_ml_min: float, period_min: float) -> Delivery:
        """The delivery of control period ``period`` under ``rate_ml_min``."""
        if period == self._period and self._at_start is not None:
            self.model = copy.deepcopy(self._at_start)
        else:
            self._period, self._at_start = period, copy.deepcopy(self.model)
        return self.model.deliver(rate_ml_min, period_min)


def _merge(segments: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """Adjacent segments of one rate as one; none of zero length (unless the only one)."""
    out: list[tuple[float, float]] = []
    for d, r in segments:
        if out and out[-1][1] == r:
            out[-1] = (out[-1][0] + d, r)
        elif d > 0.0 or not out:
            out.append((d, r))
    return out


# ----- the profiles -----

# NE-1000 plunger speed limits [cm/min, cm/h]: manual sec. 12.5, as transcribed in
# K-Dense-AI/lab-instrument-mcps servers/biology/new-era-syringe-pump/.../driver.py.
NE1000_MAX_SPEED_CM_MIN = 5.1005
NE1000_MIN_SPEED_CM_H = 0.004205
NE1000_MANUAL = 'New Era, NE-1000 Syringe Pump User Manual, Publication #1200-01'
_SPEEDS = (f'{NE1000_MANUAL}, sec. 12.5 (max 5.1005 cm/min, min 0.004205 cm/h; as '
           'transcribed in K-Dense-AI/lab-instrument-mcps labmcp_new_era/driver.py)')


def ne1000_profile(diameter_mm: float = 26.59, reservoir_ml: float = 60.0,
                   name: str = 'ne1000') -> PumpProfile:
    """An NE-1000 with a syringe of inside diameter ``diameter_mm`` and volume ``reservoir_ml``.

    Default: a BD 60 mL plastic syringe, 26.59 mm (manual sec. 12.7). The rate range is the
    plunger speed range times the bore area, on the grid of the rate the driver sends
    (mL/min, at most 4 digits and 3 decimals; fluid_ros/pump/ne1000.format_number).

    Parameters
    ----------
    diameter_mm : float, optional
        The syringe's inside diameter [mm], in [0.1, 50]. Default 26.59.
    reservoir_ml : float, optional
        The syringe's volume [mL]. Default 60.0.
    name : str, optional
        The profile's name. Default ``'ne1000'``.

    Returns
    -------
    PumpProfile
        The device, each number with its source in ``provenance``.

    Raises
    ------
    ParameterError
        When ``diameter_mm`` is out of range, or the profile's own checks refuse
        ``reservoir_ml`` (:class:`PumpProfile`).
    """
    # Long (39 lines) on purpose: most of it is the provenance table, one source per number,
    # next to the number it explains.
    require_range('ne1000 profile: diameter_mm', diameter_mm, 0.1, 50.0)
    area_cm2 = math.pi * (diameter_mm / 20.0) ** 2
    grid = PumpProfile(name, 0.0, 1000.0, 0.001, 0.0, 0.0, None, 0.0, 0.0, {}, rate_digits=4)
    top = min(area_cm2 * NE1000_MAX_SPEED_CM_MIN, 1000.0)
    max_rate = grid.device_rate(top)[0]
    min_rate = max(area_cm2 * NE1000_MIN_SPEED_CM_H / 60.0, 0.001)
    return PumpProfile(
        name=name, min_rate_ml_min=min_rate, max_rate_ml_min=max_rate,
        resolution_ml_min=0.001, start_lag_s=2.0, change_lag_s=0.0,
        reservoir_ml=reservoir_ml, refill_s=30.0, accuracy=0.01, rate_digits=4,
        provenance={
            'min_rate_ml_min': f'{_SPEEDS}: bore area × min speed = '
                               f'{area_cm2 * NE1000_MIN_SPEED_CM_H / 60.0:.3g} mL/min, below '
                               'the smallest rate of 3 decimals in mL/min (0.001), which '
                               'the driver sends (fluid_ros/pump/ne1000.py)',
            'max_rate_ml_min': f'{_SPEEDS}: bore area × max speed = {top:.5g} mL/min, '
                               'floored to 4 digits; above it the pump replies ?OOR (the '
                               'model sets the maximum instead)',
            'resolution_ml_min': f'{NE1000_MANUAL} (08/01/14), sec. 10.2.1, p. 33: a number '
                                 'has at most 4 digits and at most 3 after the decimal point '
                                 '(the driver sends mL/min)',
            'rate_digits': f'{NE1000_MANUAL} (08/01/14), sec. 10.2.1, p. 33 (4 digits)',
            'diameter_mm': f'{NE1000_MANUAL}, sec. 12.7 syringe table: BD 60 mL 26.59 mm '
                           '(as transcribed in K-Dense-AI/lab-instrument-mcps); 29.2 mm '
                           'there is the HSW Norm-Ject 50 mL',
            'start_lag_s': "assumed: 2 s, the driver's RAT / read-back / RUN exchange "
                           'plus taking up the slack of a plastic syringe; no figure found',
            'change_lag_s': 'New Era, NE-500/NE-501 User Manual, Publication #1200-02, sec. '
                            '5.4.1, p. 7 (NE-1000 series command set): a new rate while '
                            'pumping "will take effect immediately"',
            'reservoir_ml': 'BD 60 mL syringe, nominal volume',
            'refill_s': 'assumed: 30 s for the bench operator to stop, exchange a prefilled '
                        'syringe and restart; no figure found',
            'accuracy': f'{NE1000_MANUAL}, specifications: ±1 % (as msg_docs/'
                        'pump_protocol.md states; the specification page was not '
                        're-read here)',
        })


_IDEAL = PumpProfile(
    name='ideal', min_rate_ml_min=0.0, max_rate_ml_min=1000.0, resolution_ml_min=0.0,
    start_lag_s=0.0, change_lag_s=0.0, reservoir_ml=None, refill_s=0.0, accuracy=0.0,
    provenance={
        'min_rate_ml_min': "today's simulated pump (fluid_ros/pump/safety.py): no minimum",
        'max_rate_ml_min': 'the largest u_max PumpLimits accepts (fluid_ros/pump/safety.py)',
        'resolution_ml_min': 'none here: the safety layer keeps its own 0.1 mL/min',
        'start_lag_s': "today's simulated pump: none",
        'change_lag_s': "today's simulated pump: none",
        'reservoir_ml': "today's simulated pump: unlimited (bag-fed)",
        'refill_s': 'no reservoir',
        'accuracy': "today's simulated pump: exact",
    })

_ALARIS_GP = 'BD, Alaris GP plus volumetric pump, brochure, "Specifications"'
_LVP = PumpProfile(
    name='lvp', min_rate_ml_min=0.1 / 60.0, max_rate_ml_min=1200.0 / 60.0,
    resolution_ml_min=0.1 / 60.0, start_lag_s=15.0, change_lag_s=15.0, reservoir_ml=None,
    refill_s=0.0, accuracy=0.05,
    provenance={
        'min_rate_ml_min': f'{_ALARIS_GP}: infusion rate range 0.1–1200 mL/h',
        'max_rate_ml_min': f'{_ALARIS_GP}: infusion rate range 0.1–1200 mL/h',
        'resolution_ml_min': 'assumed: 0.1 mL/h over the whole range (the range starts at '
                             '0.1 mL/h; the brochure states no increment)',
        'start_lag_s': 'assumed: 15 s for a nurse to key in a rate and start; the Alaris '
                       'System DFU shows a start-up delay (start-up curves) but no figure '
                       'was read',
        'change_lag_s': 'assumed: 15 s for a nurse to key in and confirm a new rate at '
                        'the keypad',
        'reservoir_ml': 'bag-fed (bag changes not modelled)',
        'refill_s': 'no reservoir',
        'accuracy': f'{_ALARIS_GP}: volumetric accuracy ±5 % (nominal)',
    })

_RI2 = 'FDA 510(k) summaries K141654 (2014) and K242735 (2024), Belmont Rapid Infuser RI-2'
_RAPID = PumpProfile(
    name='rapid-infuser', min_rate_ml_min=10.0, max_rate_ml_min=1000.0,
    resolution_ml_min=10.0, start_lag_s=10.0, change_lag_s=5.0, reservoir_ml=None,
    refill_s=0.0, accuracy=0.10,
    provenance={
        'min_rate_ml_min': f'{_RI2}: user-set rates from 10 mL/min (its 2.5 and 5 mL/min '
                           'keep-vein-open rates are not modelled: below 10 the model stops)',
        'max_rate_ml_min': f'{_RI2}: to 1000 mL/min (a 750 mL/min model is also listed: '
                           'FDA registration listing FEI 1219702)',
        'resolution_ml_min': 'assumed: 10 mL/min; the 510(k) summaries give the range only',
        'start_lag_s': 'assumed: 10 s from the rate being entered on the touch screen of a '
                       'primed set to flow',
        'change_lag_s': 'assumed: 5 s to step the rate on the touch screen',
        'reservoir_ml': 'bag-fed through its reservoir (bag changes not modelled)',
        'refill_s': 'no reservoir',
        'accuracy': "assumed: ±10 %, no stated accuracy found (twice the LVP's band)",
    })

PROFILES: dict[str, PumpProfile] = {
    p.name: p for p in (_IDEAL, ne1000_profile(), _LVP, _RAPID)}


def get_profile(name: str) -> PumpProfile:
    """The profile called ``name`` (ParameterError naming the known ones otherwise).

    Parameters
    ----------
    name : str
        A key of ``PROFILES``: ``ideal``, ``ne1000``, ``lvp`` or ``rapid-infuser``.

    Returns
    -------
    PumpProfile
        That profile.

    Raises
    ------
    ParameterError
        When ``name`` is not a known profile.
    """
    try:
        return PROFILES[name]
    except (KeyError, TypeError):
        raise ParameterError(f'pump.profile: unknown {name!r}; one of '
                             f'{", ".join(sorted(PROFILES))}') from None
