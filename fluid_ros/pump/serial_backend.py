"""Pump backend for an NE-1000 on a serial port (pyserial), with fault detection.

Every command is confirmed by the pump's reply; every rate is read back (``RAT``
query) and must equal what was sent. Delivered volume is polled (``DIS``) and the
*measured* rate is the volume slope over ``window_s``. The pump's own safe mode
(``SAF``) is armed, so the device stops by itself if this driver goes silent —
a limit enforced outside this computer too.

Faults raise ``ne1000.ProtocolError`` with a kind: ``timeout`` (no reply within
``reply_timeout_s``), ``garbled``, ``error`` (the pump refused a command), ``alarm``
(e.g. stall/occlusion), ``disconnected`` (the port vanished), ``mismatch`` (the pump
reports a rate other than the one commanded, or delivers off by more than
``delivery_tolerance``). The node decides what to do (safe state, reconnect rule).
"""

from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass

from fluid_ros.errors import require_range
from fluid_ros.pump import ne1000 as ne
from fluid_ros.pump.safety import PumpBackend


@dataclass(frozen=True)
class Reading:
    """One poll of the device."""

    volume_ml: float
    rate_ml_min: float
    status: str


class SerialPumpBackend(PumpBackend):
    """NE-1000 over RS-232 (19200 8N1 by default).

    The port is opened, and the pump configured, by ``open()``, not here.

    Parameters
    ----------
    port : str
        The serial port, e.g. ``/dev/ttyUSB0``.
    baud : int, optional
        The baud rate. Default 19200.
    reply_timeout_s : float, optional
        How long [s] to wait for a reply (and for a write), in [0.01, 10]
        (``pump.reply_timeout_s``). Default 0.5.
    diameter_mm : float, optional
        The syringe's inside diameter [mm], in [0.1, 50], sent with ``DIA``
        (``pump.syringe_diameter_mm``). Default 26.59 (a BD 60 mL syringe).
    device_safe_mode_s : int, optional
        The pump's own safe-mode timeout [s], armed with ``SAF``: the device stops by
        itself if this driver goes silent that long. Default 10.
    max_rate_ml_min : float, optional
        The highest rate [mL/min] ``set_rate`` sends; a higher one is refused. Default
        100.0.
    window_s : float, optional
        The window [s] over which the measured rate is the dispensed volume's slope.
        Default 1.5.
    delivery_tolerance : float, optional
        How far (a fraction) the delivered volume over the window may be from the
        commanded one before a ``mismatch``. Default 0.10.
    time_scale : float, optional
        Device minutes per wall minute (``pump.device_time_scale``), in [1e-3, 1e4]: 1 for
        a real pump, which runs on wall time; only a stand-in runs faster
        (``pump_standin --time-scale``). Default 1.0.

    Raises
    ------
    ParameterError
        From ``require_range``, when ``reply_timeout_s``, ``diameter_mm`` or
        ``time_scale`` is out of range.
    """

    name = 'serial'

    def __init__(self, port: str, baud: int = 19200, reply_timeout_s: float = 0.5,
                 diameter_mm: float = 26.59, device_safe_mode_s: int = 10,
                 max_rate_ml_min: float = 100.0, window_s: float = 1.5,
                 delivery_tolerance: float = 0.10, time_scale: float = 1.0) -> None:
        self.port, self.baud = port, int(baud)
        self.reply_timeout_s = require_range('pump.reply_timeout_s', reply_timeout_s, 0.01, 10)
        self.diameter_mm = require_range('pump.syringe_diameter_mm', diameter_mm, 0.1, 50.0)
        self.device_safe_mode_s = int(device_safe_mode_s)
        self.max_rate_ml_min = max_rate_ml_min
        self.window_s, self.delivery_tolerance = window_s, delivery_tolerance
        # device minutes per wall minute (pump.device_time_scale): 1 for a real pump, which
        # runs on wall time; only a stand-in runs faster (pump_standin --time-scale). Never
        # the simulation's pace: all driver timing is on its own steady clock, so measured
        # rates never depend on when /clock messages were processed.
        self.time_scale = require_range('time_scale', time_scale, 1e-3, 1e4)
        self._ser = None
        self.commanded = 0.0
        self.volume_offset_ml = 0.0     # volume before the last reconnect (device resets it)
        self._last_volume = 0.0
        self._hist: deque[tuple[float, float]] = deque()
        self._measured = 0.0
        self._last_sent = -1.0
        self._cmd_hist: deque[tuple[float, float]] = deque(maxlen=1000)   # (t, mL/min)

    # ----- transport -----
    def open(self) -> None:
        """Open the port and configure the pump (stopped, diameter, infuse, safe mode)."""
        import serial
        try:
            self._ser = serial.Serial(self.port, self.baud, timeout=self.reply_timeout_s,
                                      write_timeout=self.reply_timeout_s)
        except (serial.SerialException, OSError) as exc:
            self._ser = None
            raise ne.ProtocolError('disconnected', f'{self.port}: {exc}') from None
        self.volume_offset_ml += self._last_volume
        self._last_volume = 0.0
        self._hist.clear()
        self._cmd_hist.clear()
        self.transact('STP')
        self.transact(f'DIA {ne.format_number(self.diameter_mm)}')
        self.transact('DIR INF')
        self.transact('CLD INF')
        self.transact(f'SAF {self.device_safe_mode_s}')
        self.commanded = 0.0

    @property
    def is_open(self) -> bool:
        """Whether the port is open (False after an unplug until reopened)."""
        return self._ser is not None

    def close(self) -> None:
        if self._ser is not None:
            try:
                self._ser.close()
            finally:
                self._ser = None

    def transact(self, command: str) -> ne.Reply:
        """Send one command, wait for its reply frame, raise on any fault."""
        import termios

        import serial
        if self._ser is None:
            raise ne.ProtocolError('disconnected', f'{self.port}: not open')
        try:
            self._ser.reset_input_buffer()
            self._ser.write(ne.encode(command))
            frame = self._ser.read_until(ne.ETX, 256)
        except (serial.SerialException, OSError, termios.error) as exc:   # unplugged
            self.close()
            raise ne.ProtocolError('disconnected', f'{self.port}: {exc}') from None
        if not frame:
            raise ne.ProtocolError('timeout', f'no reply to {command!r} within '
                                   f'{self.reply_timeout_s} s')
        start = frame.find(ne.STX)
        reply = ne.parse_reply(frame[start:] if start >= 0 else frame)
        if reply.alarm:
            raise ne.ProtocolError('alarm', f'pump alarm: {reply.alarm}')
        if reply.error:
            raise ne.ProtocolError('error', f'{command!r} refused: {reply.error}')
        return reply

    # ----- PumpBackend -----
    def set_rate(self, rate_ml_min: float, now_s: float) -> bool:
        """Command a rate, confirmed by read-back; 0 stops the pump."""
        if not (0.0 <= rate_ml_min <= self.max_rate_ml_min):
            raise ne.ProtocolError('error', f'refusing to send {rate_ml_min!r} mL/min')
        if rate_ml_min <= 0.0:
            self.transact('STP')
            self.commanded = 0.0
        else:
            sent = float(ne.format_number(rate_ml_min))
            self.transact(ne.rate_command(rate_ml_min))
            back = ne.parse_rate_ml_min(self.transact('RAT').data)
            if abs(back - sent) > 1e-9 * max(1.0, sent):
                raise ne.ProtocolError('mismatch', f'pump reports {back} mL/min, sent {sent}')
            if self.transact('RUN').status != 'I':
                raise ne.ProtocolError('mismatch', 'pump not infusing after RUN')
            self.commanded = sent
        if abs(self.commanded - self._last_sent) > 1e-12:
            self._cmd_hist.append((time.monotonic(), self.commanded))
        self._last_sent = self.commanded
        return True

    def read_volume_ml(self) -> float:
        """The device's dispensed volume since the first open [mL] (DIS), nothing judged."""
        vol = ne.parse_dispensed_ml(self.transact('DIS').data)
        self._last_volume = vol
        return self.volume_offset_ml + vol

    def poll(self) -> Reading:
        """Dispensed volume, measured rate (volume slope over ``window_s``) and status."""
        reply = self.transact('DIS')
        vol = ne.parse_dispensed_ml(reply.data)
        self._last_volume = vol
        now = time.monotonic()
        total = self.volume_offset_ml + vol
        self._hist.append((now, total))
        while len(self._hist) > 2 and now - self._hist[1][0] >= self.window_s:
            self._hist.popleft()
        (t0, v0), (t1, v1) = self._hist[0], self._hist[-1]
        if t1 - t0 >= 0.5 * self.window_s:
            self._measured = max(0.0, (v1 - v0) / (t1 - t0) * 60.0 / self.time_scale)
        # delivered vs commanded volume over the window (valid across rate changes)
        expected = self._commanded_volume_ml(t0, t1)
        if t1 - t0 >= 0.5 * self.window_s and expected > 0.5 and \
                abs((v1 - v0) - expected) > self.delivery_tolerance * expected:
            raise ne.ProtocolError('mismatch', f'delivered {v1 - v0:.2f} mL in {t1 - t0:.1f} s, '
                                   f'commanded {expected:.2f} mL')
        return Reading(total, self._measured, reply.status)

    def _commanded_volume_ml(self, t0: float, t1: float) -> float:
        """∫ commanded rate dt over [t0, t1] [mL] (wall seconds × time_scale)."""
        vol, hist = 0.0, list(self._cmd_hist)
        for i, (ts, rate) in enumerate(hist):
            te = hist[i + 1][0] if i + 1 < len(hist) else t1
            a, b = max(ts, t0), min(te, t1)
            if b > a:
                vol += rate * (b - a) * self.time_scale / 60.0
        return vol

    def delivered_rate(self, now_s: float) -> float:
        return self._measured

    def stop(self) -> None:
        """Best effort: STP if the port still answers."""
        try:
            self.transact('STP')
        except ne.ProtocolError:
            pass
        self.commanded = 0.0
