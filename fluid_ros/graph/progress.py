"""The launcher's live progress line per loop, from what its nodes report on the ROS graph.

Fed :class:`graph.startup.Report` items (nodes/monitor.py: ``patient/step`` records, the
pump's /diagnostics status) and each loop's machine state (graph/startup.py). On a
terminal: one tqdm bar per loop; otherwise a plain line per loop every ``every_s``.
"""

from __future__ import annotations

import sys
import time
from typing import Any, Mapping, Sequence

from fluid_ros import graph
from fluid_ros.graph.startup import Event, Report, State


class Progress:
    """``rhc  t 12/60 min  BV 4123 true / 4101 measured mL  dose 58.3 mL/min  pump active``.

    Parameters
    ----------
    loops : sequence of str
        The loops shown, one line (or bar) each.
    params : mapping
        The launch's parameters: the session's length and mode.
    every_s : float
        Without a terminal: how often the lines are printed [s].
    stream : file, optional
        Where they go (default stderr).
    """

    def __init__(self, loops: Sequence[str], params: Mapping[str, Any], every_s: float = 10.0,
                 stream: Any = None) -> None:
        self.every_s = every_s
        self.stream = stream if stream is not None else sys.stderr
        self.n = round(params['scenario.duration_min'] / params['scenario.control_period_min'])
        self.h_min = params['scenario.control_period_min']
        self.paced = params['graph.mode'] == 'paced'
        self.rate = params['graph.real_time_factor']
        self.state: dict[str, dict[str, Any]] = {loop: {'pump': 'starting',
                                                        'loop': State.STARTING.value}
                                                 for loop in loops}
        self._last_print = 0.0
        self._t0: dict[str, float] = {}
        self._bars: dict[str, Any] = {}
        if getattr(self.stream, 'isatty', lambda: False)():
            from tqdm import tqdm
            self._bars = {loop: tqdm(total=self.n, desc=loop, unit='step', position=i,
                                     file=self.stream, leave=True, dynamic_ncols=True)
                          for i, loop in enumerate(self.state)}

    def report(self, r: Report) -> None:
        """Take one report: a step's values, or the pump's status."""
        st = self.state.get(r.loop)
        if st is None:
            return
        if r.event is Event.STEP:
            st.update(r.values)
            self._t0.setdefault(r.loop, time.monotonic())
        elif r.node == graph.PUMP:
            st['pump'] = r.message.split(':')[0]

    def line(self, loop: str) -> str:
        """The loop's line (without a step yet: its machine's state and the pump's)."""
        st = self.state[loop]
        if 't_min' not in st:
            return f'{loop:<4} {st["loop"]}  pump {st["pump"]}'
        done = st['t_min'] / self.h_min + 1
        left = self._left_s(loop, done)
        return (f"{loop:<4} t {st['t_min']:g}/{self.n * self.h_min:g} min  BV "
                f"{st['true_bv_ml']:.0f} true / {st['measured_bv_ml']:.0f} measured mL  dose "
                f"{st['dose_ml_min']:.1f} mL/min  pump {st['pump']}"
                + ('' if left is None else f'  ~{left:.0f} s left'))

    def _left_s(self, loop: str, done: float) -> float | None:
        if self.paced:
            return max(0.0, (self.n - done) * self.h_min * 60.0 / self.rate)
        elapsed = time.monotonic() - self._t0.get(loop, time.monotonic())
        return None if done < 2 else elapsed / done * (self.n - done)

    def update(self, states: Mapping[str, State]) -> None:
        """Note each loop's machine state; redraw the bars, or print the lines when due."""
        for loop, s in states.items():
            if loop in self.state:
                self.state[loop]['loop'] = s.value
        if self._bars:
            for loop, bar in self._bars.items():
                st = self.state[loop]
                k = int(st['t_min'] / self.h_min) + 1 if 't_min' in st else 0
                bar.update(max(0, k - bar.n))
                bar.set_postfix_str(self.line(loop).split(' ', 1)[1].strip(), refresh=True)
        elif time.monotonic() - self._last_print >= self.every_s:
            self._last_print = time.monotonic()
            for loop in self.state:
                print(self.line(loop), file=self.stream, flush=True)

    def close(self) -> None:
        """Close the bars, or print each loop's last line."""
        for bar in self._bars.values():
            bar.close()
        if not self._bars:
            for loop in self.state:
                print(self.line(loop), file=self.stream, flush=True)
