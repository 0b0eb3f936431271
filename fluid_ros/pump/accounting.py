"""The pump's delivered volume, counted the way its mode counts it, and the session's check.

Three modes (the pump node picks one from ``graph.mode`` and ``pump.backend``):

* **lockstep**: per control period of the patient's sim clock. A second rate for the same
  period replaces the first (``PumpSafety.deliver_period``), so a burst of commands cannot
  use up the volume cap; through the simulated device (``profiles.PeriodDevice``) when
  ``pump.profile`` names one, which delivers what it delivers, faults included.
* **paced** (simulated): the delivered rate integrated over sim time between calls, never
  credited for more sim time than the wall time that passed allows
  (``sim_clock.credit_min``): a clock that jumps is not a volume.
* **serial**: the device's own dispensed volume (its DIS reading), never counted down.

The running total lives in the ``PumpSafety`` (its volume cap reads it); a new session
gets a new one. ROS-free: the pump node calls these with its clock readings.
"""

from __future__ import annotations

from dataclasses import dataclass

from fluid_ros.pump.profiles import PeriodDevice
from fluid_ros.pump.safety import VOLUME_SLACK_ML, PumpSafety
from fluid_ros.pump.sim_clock import credit_min

MODES = ('lockstep', 'paced', 'serial')


@dataclass(frozen=True)
class PeriodDelivery:
    """What a lockstep period delivered: its mean rate, and the device's events (if any)."""

    delivered_ml_min: float
    set_rate_ml_min: float | None = None     # the device's own set rate (a simulated device)
    events: tuple[str, ...] = ()


class VolumeAccount:
    """The volume the pump delivered [mL], accounted per ``mode`` (the module's docstring).

    Parameters
    ----------
    safety : PumpSafety
        The pump's limits and running total; its ``infused_ml`` is the account.
    mode : str
        ``'lockstep'``, ``'paced'`` or ``'serial'``.
    period_min : float
        The control period Δ [min].
    real_time_factor : float, optional
        paced: sim time per wall time, bounding what may be credited. Default 1.0.
    device : PeriodDevice, optional
        lockstep: the simulated device, or None (the default) for the ideal pump.
    sim_s, wall_s : float, optional
        paced: the sim [s] and steady wall [s] times accounting starts from. Default 0.0.

    Raises
    ------
    ValueError
        An unknown mode.
    """

    def __init__(self, safety: PumpSafety, mode: str, period_min: float,
                 real_time_factor: float = 1.0, device: PeriodDevice | None = None,
                 sim_s: float = 0.0, wall_s: float = 0.0) -> None:
        if mode not in MODES:
            raise ValueError(f'volume accounting: mode {mode!r} is not one of {MODES}')
        self.safety, self.mode, self.period_min = safety, mode, period_min
        self.real_time_factor, self.device = real_time_factor, device
        self._sim_s, self._wall_s = sim_s, wall_s

    def new_session(self, safety: PumpSafety, device: PeriodDevice | None) -> None:
        """A new session: its own total (and cap) and device; the clocks go on."""
        self.safety, self.device = safety, device

    @property
    def infused_ml(self) -> float:
        """The session's delivered volume so far [mL]."""
        return self.safety.infused_ml

    def period(self, period: int, rate_ml_min: float) -> PeriodDelivery:
        """lockstep: period ``period`` runs at ``rate_ml_min`` (replacing an earlier rate).

        Raises
        ------
        ParameterError
            The period is before one already accounted (sim time ran backwards), or the rate
            is not one the pump may deliver.
        """
        if self.device is None:
            self.safety.deliver_period(period, rate_ml_min, self.period_min)
            return PeriodDelivery(rate_ml_min)
        dl = self.device.deliver(period, rate_ml_min, self.period_min)
        self.safety.account_device_period(period, dl.volume_ml)
        return PeriodDelivery(dl.mean_rate_ml_min, dl.set_rate_ml_min, tuple(dl.events))

    def integrate(self, rate_ml_min: float, sim_s: float, wall_s: float) -> float:
        """paced: delivery at ``rate_ml_min`` from the last call to ``sim_s``; its volume [mL].

        The rate is capped at u_max and the sim time credited at most what the wall time
        since the last call allows.
        """
        dt_min = credit_min((sim_s - self._sim_s) / 60.0, wall_s - self._wall_s,
                            self.real_time_factor)
        self._sim_s, self._wall_s = sim_s, wall_s
        return self.safety.deliver(min(rate_ml_min, self.safety.limits.u_max_ml_min), dt_min)

    def device_reading(self, volume_ml: float) -> float:
        """serial: the device's dispensed volume [mL]; the account never goes down."""
        self.safety.infused_ml = max(self.safety.infused_ml, volume_ml)
        return self.safety.infused_ml


def session_volume_tolerance_ml(device_ml: float, session_ml: float,
                                stated_accuracy: float) -> float:
    """How far the pump's volume may be from the session's record [mL].

    The device's stated accuracy (a fraction) of the larger of the two, plus
    ``safety.VOLUME_SLACK_ML`` for the last period's report in flight.

    Parameters
    ----------
    device_ml : float
        The volume the pump reports it delivered [mL].
    session_ml : float
        The volume the session's record holds [mL].
    stated_accuracy : float
        The device's stated volume accuracy, a fraction [-].

    Returns
    -------
    float
        The tolerance [mL].
    """
    return stated_accuracy * max(device_ml, session_ml) + VOLUME_SLACK_ML
