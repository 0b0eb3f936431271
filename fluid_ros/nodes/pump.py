"""``pump``: the pump-actuator driver, last line of defence before the fluid.

Every command on ``infusion_rate/command`` passes ``pump.PumpSafety`` (NaN/inf/
negative rejected → safe rate; clamped to [u_min, u_max]; floored to the
resolution; volume cap) before it reaches the backend. A ``CommandWatchdog`` on the
*steady* clock (never sim time) puts the pump in its safe state
(``pump.safe_rate_ml_min``: 0 = stop, > 0 keep-vein-open) after
``pump.command_timeout_s`` without a valid command; the next valid command resumes.
Publishes the delivered rate [mL/min] and cumulative infused volume [mL].

lockstep: each delivered-rate message stands for one control period Δ, whose
volume is committed when it is published (exactly as the in-process simulator);
while the watchdog is tripped the safe rate is published every 50 ms (wall).
paced: volume is integrated on the node clock and reported every
``pump.publish_period_s``.
"""

from __future__ import annotations

import time

from std_msgs.msg import Float64

from fluid_ros import assembly
from fluid_ros import ne1000 as ne
from fluid_ros.nodes import common as c
from fluid_ros.pump import (
    CommandWatchdog,
    FaultLatch,
    PumpBackend,
    PumpSafety,
    SimulatedPumpBackend,
)


class PumpNode(c.FluidNode):
    """Pump driver over a backend."""

    def __init__(self, backend: PumpBackend | None = None) -> None:
        super().__init__('pump', ('scenario', 'pump', 'graph'))
        p = self.params
        self.limits = assembly.pump_limits(p)
        self.safety = PumpSafety(self.limits)
        self.backend = backend or SimulatedPumpBackend(p['pump.response_lag_s'])
        self.watchdog = CommandWatchdog(self.limits.command_timeout_s)
        self.h_min = p['scenario.control_period_min']
        self.lockstep = p['graph.mode'] == 'lockstep'
        self.rate = 0.0                  # idle until the first command
        self.tripped = False
        self.commanded_once = False
        self._t_last = self.sim_s()
        self._last_report = time.monotonic()
        self.pub_rate = self.create_publisher(Float64, c.DELIVERED, c.QOS_DATA)
        self.pub_vol = self.create_publisher(Float64, c.INFUSED, c.QOS_DATA)
        self.cmd_sub = None                  # subscribed once the patient is matched
        self.steady_timer(0.05, self.tick)

    def sim_s(self) -> float:
        return self.get_clock().now().nanoseconds / 1e9

    def apply(self, rate: float) -> None:
        """Run at ``rate`` (already limited) and report."""
        if not self.lockstep:
            self.integrate()
        if not self.backend.set_rate(rate, self.sim_s()):
            self.diagnose(c.ERROR, f'{self.backend.name}: rate {rate:g} not confirmed')
        self.rate = rate
        self.report()

    def integrate(self) -> None:
        """paced: account the volume delivered since the last call."""
        now = self.sim_s()
        dt_min = max(0.0, now - self._t_last) / 60.0
        self._t_last = now
        self.safety.deliver(min(self.backend.delivered_rate(now), self.limits.u_max_ml_min),
                            dt_min)

    def report(self) -> None:
        delivered = self.backend.delivered_rate(self.sim_s())
        if self.lockstep:
            self.safety.deliver(delivered, self.h_min)
        self.pub_vol.publish(Float64(data=self.safety.infused_ml))
        self.pub_rate.publish(Float64(data=delivered))
        self._last_report = time.monotonic()

    def on_command(self, msg: Float64) -> None:
        acc = self.safety.accept(msg.data, self.h_min)
        if acc.rejected:
            self.diagnose(c.WARN, f'{acc.reason}; safe rate {acc.rate_ml_min:g} mL/min',
                          command=repr(msg.data), rejections=self.safety.rejections)
        else:
            self.watchdog.kick()
            self.commanded_once = True
            self.on_valid_command()
            if self.tripped:
                self.tripped = False
                self.diagnose(c.WARN, 'valid command after watchdog trip: resuming')
            if acc.reason:
                self.diagnose(c.WARN, acc.reason, command=repr(msg.data))
        self.apply(acc.rate_ml_min)

    def on_valid_command(self) -> None:
        """Hook: a command passed PumpSafety without rejection (default: nothing)."""

    def tick(self) -> None:
        if self.cmd_sub is None:            # readiness chain (common.py)
            if c.peer_matched(self, self.pub_rate, c.DELIVERED, ('patient',)):
                self.cmd_sub = self.create_subscription(Float64, c.COMMAND, self.on_command,
                                                        c.QOS_DATA)
            return
        if self.commanded_once and self.watchdog.tripped:
            safe = self.safety.cap_rate(self.limits.safe_rate_ml_min, self.h_min)
            if not self.tripped:
                self.tripped = True
                self.diagnose(c.ERROR, f'no valid command for {self.watchdog.silence_s:.2f} s '
                              f'(timeout {self.limits.command_timeout_s:g} s): safe state '
                              f'{safe:g} mL/min', silence_s=f'{self.watchdog.silence_s:.3f}')
                self.apply(safe)
            elif self.lockstep:
                self.apply(safe)                 # keep the patient's clock going
        if not self.lockstep and (time.monotonic() - self._last_report
                                  >= self.params['pump.publish_period_s']):
            self.integrate()
            self.report()

    def on_shutdown(self) -> None:
        self.backend.stop()


class SerialPumpNode(PumpNode):
    """The pump node on a real (or stand-in) NE-1000: measured delivery, fault handling.

    Faults (no reply, garbled reply, pump alarm, device unplugged, rate read-back or
    delivery mismatch) → ERROR diagnostic, best-effort STP, delivered rate reported as 0
    (nothing is confirmed), commands held. Resume rule: communication must be healthy
    again (a successful poll; after an unplug, a successful reopen and re-configuration
    with the pump stopped) *and* a new valid command must arrive after that.
    """

    def __init__(self) -> None:
        from fluid_ros.pump_serial import SerialPumpBackend
        super().__init__()
        p = self.params
        self.backend = SerialPumpBackend(
            p['pump.port'], p['pump.baud'], p['pump.reply_timeout_s'],
            p['pump.syringe_diameter_mm'], p['pump.device_safe_mode_s'],
            p['pump.u_max_ml_min'], delivery_tolerance=p['pump.delivery_tolerance'],
            window_s=3.0 * p['pump.poll_period_s'],        # rate = volume slope over 3 polls
            time_scale=p['graph.real_time_factor'])
        self.latch = FaultLatch()
        self._last_reopen = 0.0
        try:
            self.backend.open()
        except ne.ProtocolError as exc:
            self.on_fault(exc)
        self.steady_timer(p['pump.poll_period_s'], self.poll)

    def on_fault(self, exc: Exception) -> None:
        kind = getattr(exc, 'kind', 'error')
        first = self.latch.trip(kind)
        self.backend.stop()
        self.rate = 0.0
        if first:
            self.diagnose(c.ERROR, f'pump fault ({kind}): {exc}; stopped, commands held',
                          fault=kind)
        self.pub_rate.publish(Float64(data=0.0))
        self.pub_vol.publish(Float64(data=self.safety.infused_ml))

    def on_valid_command(self) -> None:
        cleared = self.latch.valid_command()
        if cleared:
            self.diagnose(c.WARN, f'fault {cleared} cleared by a new valid command: resuming')

    def apply(self, rate: float) -> None:
        if self.latch.holding:
            self.diagnose(c.WARN, f'{rate:g} mL/min held: pump fault ({self.latch.fault})')
            return
        try:
            self.backend.set_rate(rate, self.sim_s())
            self.rate = rate
        except ne.ProtocolError as exc:
            self.on_fault(exc)

    def poll(self) -> None:
        if self.latch.fault == 'disconnected' and not self.backend.is_open:
            if time.monotonic() - self._last_reopen < 1.0:
                return
            self._last_reopen = time.monotonic()
            try:
                self.backend.open()
            except ne.ProtocolError:
                return
            if self.latch.communication_ok():
                self.diagnose(c.WARN, 'pump reconnected and stopped; waiting for a new command')
            return
        try:
            reading = self.backend.poll()
        except ne.ProtocolError as exc:
            self.on_fault(exc)
            return
        if self.latch.communication_ok():
            self.diagnose(c.WARN, f'pump answers again after {self.latch.fault}; waiting for a '
                          'new command')
        self.safety.infused_ml = max(self.safety.infused_ml, reading.volume_ml)
        # the cap, checked against the measured volume one poll ahead
        period_min = self.params['pump.poll_period_s'] / 60.0 * max(
            1.0, self.params['graph.real_time_factor'])
        if self.rate > 0 and self.safety.cap_rate(self.rate, period_min) < self.rate:
            self.diagnose(c.WARN, 'volume cap reached: stopping the pump')
            self.apply(0.0)
        delivered = 0.0 if self.latch.holding else reading.rate_ml_min
        self.pub_vol.publish(Float64(data=reading.volume_ml))
        self.pub_rate.publish(Float64(data=delivered))

    def report(self) -> None:
        """Reports come from polls of the device, not from the commands."""

    def integrate(self) -> None:
        """The device measures its own volume."""


def main(args: list[str] | None = None) -> int:
    """Entry point: ``ros2 run fluid_ros pump`` (backend from ``pump.backend``)."""
    import sys as _sys
    argv = args if args is not None else _sys.argv
    serial = any(a.replace(' ', '') in ('pump.backend:=serial',) for a in argv)
    if not serial:
        for i, a in enumerate(argv):
            if a == '--params-file' and i + 1 < len(argv):
                from fluid_ros import scenarios
                try:
                    serial = scenarios.load_file(argv[i + 1])['pump.backend'] == 'serial'
                except c.ParameterError:
                    pass                    # the node itself reports the bad file
    return c.run(SerialPumpNode if serial else PumpNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
