"""``pump_standin``: an NE-1000 emulator on a pseudo-terminal, with fault injection.

Stands in for the physical pump of a HIL bench: it parses the NE-1000 command subset
(fluid_ros.pump.ne1000), simulates delivery — rate resolution (4 significant digits),
a fixed accuracy error (default +2 %), a first-order response lag, a maximum rate,
volume accounting, the pump's own safe-mode timeout (``SAF``) — and injects faults
on request: ``noreply`` (stops answering), ``garble`` (corrupt replies), ``alarm``
(stall/occlusion), ``disconnect`` (the device disappears, optionally returning after
some seconds under the same path), ``drift`` (delivery off by a factor), ``overrun`` (the
next stop of a running pump comes late: it dispenses ARG mL more). Every
command it receives is logged as one JSON line, so a test can prove what was sent.

    pump_standin --link /tmp/pump0 --log /tmp/pump0.jsonl [--max-rate 100]
                 [--fault alarm@20] [--fault disconnect@30:5] [--fault drift@10:1.2]
"""

from __future__ import annotations

import argparse
import json
import os
import select
import sys
import threading
import time
import tty
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from fluid_ros.pump import ne1000 as ne


@dataclass
class Ne1000Emulator:
    """The pump's behaviour, independent of the transport."""

    max_rate_ml_min: float = 100.0
    accuracy: float = 0.02
    lag_s: float = 0.3
    address: int = 0
    clock: Callable[[], float] = time.monotonic
    rate_set: float = 0.0
    running: bool = False
    volume_ml: float = 0.0
    actual_ml_min: float = 0.0
    alarm: str | None = None
    safe_mode_s: float = 0.0
    diameter_mm: float = 0.0
    faults: dict[str, float] = field(default_factory=dict)
    log: list[dict[str, Any]] = field(default_factory=list)
    log_path: Path | None = None

    def __post_init__(self) -> None:
        self._t = self.clock()
        self._last_cmd = time.monotonic()   # the safe-mode watchdog runs on wall time

    def advance(self) -> None:
        """Integrate delivery to now (first-order lag toward the target rate)."""
        now = self.clock()
        dt = max(0.0, now - self._t)
        self._t = now
        if self.safe_mode_s > 0 and time.monotonic() - self._last_cmd > self.safe_mode_s \
                and self.running:
            self.running, self.alarm = False, 'T'
        if 'alarm' in self.faults and self.running:
            self.running, self.alarm = False, 'S'
        target = 0.0
        if self.running and self.alarm is None:
            target = self.rate_set * (1.0 + self.accuracy) * self.faults.get('drift', 1.0)
        a = 1.0 if self.lag_s <= 0 else min(1.0, dt / self.lag_s)
        old = self.actual_ml_min
        self.actual_ml_min = old + a * (target - old)
        self.volume_ml += 0.5 * (old + self.actual_ml_min) * dt / 60.0

    def status(self) -> str:
        return 'A' if self.alarm else ('I' if self.running else 'S')

    def handle(self, line: str) -> bytes | None:
        """One command line (without CR) → the reply frame (None: no reply)."""
        # Long (57 lines) on purpose: one dispatch over the NE-1000 command set
        # (msg_docs/pump_protocol.md), in the manual's order.
        self.advance()
        text = line.strip()
        m = text.lstrip('0123456789')
        parts = m.split()
        cmd, args = (parts[0].upper(), parts[1:]) if parts else ('', [])
        data, entry = '', {'t': round(self.clock(), 6), 'raw': text, 'cmd': cmd, 'args': args}
        if cmd == 'RAT' and args:
            try:
                value = float(args[0]) * ne.RATE_UNITS_TO_ML_MIN[args[1].upper()
                                                                if len(args) > 1 else 'MM']
                entry['rate_ml_min'] = value
                if not (0.0 <= value <= self.max_rate_ml_min):
                    data = '?OOR'
                else:
                    self.rate_set = value
            except (ValueError, KeyError):
                data = '?'
        elif cmd == 'RAT':
            data = f'{ne.format_number(self.rate_set)}MM'
        elif cmd == 'RUN':
            if self.alarm and 'alarm' in self.faults:
                data = f'?{self.alarm}'
            else:
                self.alarm, self.running = None, True
        elif cmd == 'STP':
            if self.running and 'overrun' in self.faults:    # a late stop: one bolus more
                self.volume_ml += self.faults.pop('overrun')
            self.running = False
            if 'alarm' not in self.faults:
                self.alarm = None
        elif cmd == 'DIS':
            data = f'I{ne.format_number(min(self.volume_ml, 9999.0))}W0ML'
        elif cmd == 'CLD':
            self.volume_ml = 0.0
        elif cmd in ('DIR', 'DIA', 'SAF', 'VER'):
            if cmd == 'DIA' and args:
                self.diameter_mm = float(args[0])
            if cmd == 'SAF' and args:
                self.safe_mode_s = float(args[0])
            if cmd == 'VER':
                data = 'NE1000V3.928'
        else:
            data = '?'
        if data != '?':
            self._last_cmd = time.monotonic()
        status = self.status()
        if self.alarm and cmd != 'STP':
            data = f'?{self.alarm}'             # in alarm every reply is the alarm
        reply = None if 'noreply' in self.faults else (
            b'\x02\x30#\xff\x13' if 'garble' in self.faults
            else ne.encode_reply(self.address, status, data))
        entry.update({'reply_status': status, 'reply_data': data, 'running': self.running,
                      'volume_ml': self.volume_ml,
                      'reply_hex': reply.hex() if reply is not None else None})   # on the wire
        self.record(entry)
        return reply

    def record(self, entry: dict[str, Any]) -> None:
        """Log one entry, stamped with the wall clock too (``wall_s``, Unix seconds).

        The wall clock is the time base of a bag's publish times: a bench lines the two up.
        """
        entry.setdefault('wall_s', round(time.time(), 6))
        self.log.append(entry)
        if self.log_path is not None:
            with open(self.log_path, 'a', encoding='utf-8') as fh:
                fh.write(json.dumps(entry) + '\n')


class PtyStandin:
    """Serves an emulator on a pty whose slave is reachable under a stable symlink.

    The constructor opens the pty, points ``link`` at its slave and starts serving in a
    daemon thread; ``close()`` stops it.

    Parameters
    ----------
    emulator : Ne1000Emulator
        The pump it serves.
    link : Path
        The stable path of the serial device: a symlink to the pty's slave, replaced if
        it exists.
    """

    def __init__(self, emulator: Ne1000Emulator, link: Path) -> None:
        self.emu, self.link = emulator, Path(link)
        self._stop = threading.Event()
        self._master: int | None = None
        self._slave: int | None = None
        self._reconnect_at: float | None = None
        self.open()
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    def open(self) -> None:
        master, slave = os.openpty()
        tty.setraw(slave)
        self._master, self._slave = master, slave
        tmp = self.link.with_suffix('.tmp')
        if tmp.exists() or tmp.is_symlink():
            tmp.unlink()
        os.symlink(os.ttyname(slave), tmp)
        os.replace(tmp, self.link)

    def disconnect(self, back_after_s: float | None = None) -> None:
        """Unplug: the device path goes away; optionally comes back later."""
        self.emu.record({'t': round(self.emu.clock(), 6), 'event': 'disconnect'})
        for fd in (self._master, self._slave):
            if fd is not None:
                os.close(fd)
        self._master = self._slave = None
        if self.link.is_symlink():
            self.link.unlink()
        self.emu.running = False
        self._reconnect_at = None if back_after_s is None else time.monotonic() + back_after_s

    def _serve(self) -> None:
        buf = b''
        while not self._stop.is_set():
            if self._master is None:
                if self._reconnect_at is not None and time.monotonic() >= self._reconnect_at:
                    self.open()
                    self.emu.record({'t': round(self.emu.clock(), 6), 'event': 'reconnect'})
                time.sleep(0.01)
                continue
            try:
                r, _, _ = select.select([self._master], [], [], 0.01)
                self.emu.advance()
                if not r:
                    continue
                buf += os.read(self._master, 1024)
            except (OSError, TypeError, ValueError):       # fd closed by disconnect()
                time.sleep(0.01)
                continue
            while b'\r' in buf:
                line, buf = buf.split(b'\r', 1)
                reply = self.emu.handle(line.decode('ascii', 'replace'))
                if reply is not None and self._master is not None:
                    os.write(self._master, reply)

    def close(self) -> None:
        self._stop.set()
        self.thread.join(2)
        if self._master is not None:
            self.disconnect()


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``pump_standin``.

    Serves the emulator until interrupted (Ctrl-C), injecting each ``--fault`` at its time
    (seconds of wall time from the start).

    Parameters
    ----------
    argv : list of str, optional
        The command-line arguments (module docstring). Default None: ``sys.argv[1:]``.

    Returns
    -------
    int
        The exit status: 0 once interrupted, 2 for an unknown fault kind.
    """
    # Long (47 lines) on purpose: argument parsing, the pty and the serve loop of a stand-alone
    # tool.
    ap = argparse.ArgumentParser(prog='pump_standin', description=__doc__.splitlines()[0])
    ap.add_argument('--link', required=True, help='stable path for the serial device')
    ap.add_argument('--log', default=None, help='JSON-lines log of every command received')
    ap.add_argument('--max-rate', type=float, default=100.0, help='mL/min')
    ap.add_argument('--accuracy', type=float, default=0.02, help='relative delivery error')
    ap.add_argument('--lag', type=float, default=0.3, help='response time constant [s]')
    ap.add_argument('--fault', action='append', default=[], metavar='KIND@T[:ARG]',
                    help='noreply|garble|alarm|drift|disconnect|overrun at T s (ARG: drift '
                         'factor, seconds until a disconnected device returns, or the mL an '
                         'overrun dispenses at the next stop)')
    ap.add_argument('--time-scale', type=float, default=1.0,
                    help="emulated seconds per wall second (match a paced sim's rate)")
    args = ap.parse_args(argv)
    t_base = time.monotonic()

    def clock() -> float:
        return t_base + (time.monotonic() - t_base) * args.time_scale
    emu = Ne1000Emulator(args.max_rate, args.accuracy, args.lag, clock=clock,
                         log_path=Path(args.log) if args.log else None)
    schedule = []
    for f in args.fault:
        kind, _, rest = f.partition('@')
        t, _, arg = rest.partition(':')
        if kind not in ('noreply', 'garble', 'alarm', 'drift', 'disconnect', 'overrun'):
            print(f'pump_standin: unknown fault {kind!r}', file=sys.stderr)
            return 2
        schedule.append((float(t), kind, float(arg) if arg else None))
    server = PtyStandin(emu, Path(args.link))
    print(f'pump_standin: NE-1000 emulator on {args.link}', flush=True)
    t0 = time.monotonic()
    try:
        while True:
            now = time.monotonic() - t0
            for item in [s for s in schedule if s[0] <= now]:
                schedule.remove(item)
                _, kind, arg = item
                if kind == 'disconnect':
                    server.disconnect(arg)
                else:
                    emu.faults[kind] = arg if arg is not None else 1.0
            time.sleep(0.01)
    except KeyboardInterrupt:
        pass
    finally:
        server.close()
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
