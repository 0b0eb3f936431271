"""``fluid-ros launch``: the node graph as separate OS processes (no rclpy here).

For each controller a complete loop — patient, controller, pump (managed; its
``supervisor``, in the pump's process, configures and activates it: graph.loop_processes),
recorder — runs in its own namespace (``/rhc``, ``/pid``) with its own sim clock
(``/clock`` remapped to ``/<ns>/clock``), all from one effective parameter file
written to ``OUT/params.yaml``. When a loop's patient ends its session the
launcher stops the rest of that loop at once (its pump first; SIGINT, then
SIGTERM, then SIGKILL) — a loop that finished early must not run on, unfed,
while another is still going — and it exits non-zero if any node failed. DDS stays on this machine:
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` unless set, a fresh ``ROS_DOMAIN_ID``
unless given.

Start-up (``spawn``): each node is its own OS process either way. With ``exec`` each one
is a fresh interpreter running the ``ros2 run`` command line (:func:`node_command`); with
``fork`` (the default where the platform has it) one stdlib fork server imports the node
modules once and forks every node from it, before any of them initialises rclpy or DDS.
Why: ten interpreters each importing numpy, CasADi and rclpy were most of a lockstep
run's wall time on two cores (bench/bench_graph.py measures both).
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

from fluid_ros import graph
from fluid_ros.errors import ParameterError
from fluid_ros.graph import orphans, shm

SPAWN_MODES = ('fork', 'exec')
POLL_S = 0.01     # how often the launcher looks at its processes while it waits for them [s]
DEFAULT_SPAWN = 'fork' if 'forkserver' in multiprocessing.get_all_start_methods() else 'exec'


class Forked:
    """A node forked by the fork server: the part of ``subprocess.Popen`` the launcher uses.

    Thread-safe, as ``subprocess.Popen`` is: the loops are stopped from threads of their own
    (:func:`stop_in_background`), and multiprocessing reads a child's exit status from the
    fork server's pipe, where two concurrent readers could each get part of it.
    """

    def __init__(self, process: multiprocessing.process.BaseProcess) -> None:
        self._process = process
        self._lock = threading.Lock()
        self.pid = process.pid

    @property
    def returncode(self) -> int | None:
        """Exit status; -N if killed by signal N; None while it runs (like Popen)."""
        with self._lock:
            return self._process.exitcode

    def poll(self) -> int | None:
        return self.returncode

    def wait(self, timeout: float | None = None) -> int | None:
        deadline = None if timeout is None else time.monotonic() + timeout
        while self.poll() is None and (deadline is None or time.monotonic() < deadline):
            time.sleep(POLL_S)
        return self.poll()

    def send_signal(self, sig: int) -> None:
        with self._lock:
            if self._process.exitcode is None:       # never signal a pid that may be reused
                os.kill(self.pid, sig)


def executables(controllers: Sequence[str], record: bool = True,
                live: bool = False) -> list[str]:
    """The executables a launch of these loops starts (the fork server preloads them)."""
    exes = [e for c in controllers for _, e in graph.loop_processes(c, record)
            if e in graph.EXECUTABLES]                 # not an outside controller
    return exes + ([graph.LIVE] if live else [])


def _forked_node(exe: str, argv: list[str], env: dict[str, str], log: str) -> None:
    """Body of a forked node: its own session, log, environment and argv, then its main().

    Runs in a child of the fork server, where the node modules are imported but rclpy is
    not initialised: the node's own ``rclpy.init`` (nodes/process.py) sees this environment.
    """
    os.setsid()                              # like Popen(start_new_session=True)
    orphans.die_with_parent()                # SIGTERM if the fork server dies (graph.orphans)
    fd = os.open(log, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
    os.dup2(fd, 1)
    os.dup2(fd, 2)
    os.close(fd)
    # line-buffered text on the log (PYTHONUNBUFFERED only acts at interpreter start)
    sys.stdout = open(1, 'w', buffering=1, encoding='utf-8', closefd=False)
    sys.stderr = open(2, 'w', buffering=1, encoding='utf-8', closefd=False)
    os.environ.clear()
    os.environ.update(env)
    sys.argv = argv
    sys.exit(graph.entry_point(exe)())


def start_fork_server(exes: Sequence[str], env: Mapping[str, str]) -> None:
    """Start this process's fork server, importing the modules of ``exes``, if not running.

    It imports numpy & co. under the nodes' environment (BLAS threads). Idempotent: the
    first call decides what the server preloads, so ``fluid-ros launch`` makes it before its
    own imports (cli/__init__.py), and the server's imports run alongside them.
    """
    from multiprocessing import forkserver
    ctx = multiprocessing.get_context('forkserver')
    modules = sorted({graph.EXECUTABLES[e].partition(':')[0] for e in exes})
    ctx.set_forkserver_preload(modules + list(graph.PRELOAD_MODULES))
    saved = dict(os.environ)
    os.environ.update(env)
    try:
        forkserver.ensure_running()
    finally:
        os.environ.clear()
        os.environ.update(saved)


class Spawner:
    """Starts node processes: ``exec`` (a fresh interpreter each) or ``fork`` (fork server)."""

    def __init__(self, mode: str, exes: Sequence[str], env: Mapping[str, str]) -> None:
        if mode not in SPAWN_MODES:
            raise ParameterError(f'spawn: {mode!r} is not one of {SPAWN_MODES}')
        self.mode = mode
        if mode == 'fork':
            self._ctx = multiprocessing.get_context('forkserver')
            start_fork_server(exes, env)

    def __call__(self, g: Graph, name: str, cmd: list[str], log: Path,
                 env: Mapping[str, str], external: bool = False) -> None:
        """Start one node from its ``python -m fluid_ros.nodes EXE --ros-args …`` line.

        ``external``: an outside controller's own command line, always exec'd.
        """
        if self.mode == 'exec' or external:
            with open(log, 'w') as fh:           # the child keeps its own descriptor
                popen: subprocess.Popen | Forked = subprocess.Popen(
                    cmd, env=dict(env), stdout=fh, stderr=subprocess.STDOUT,
                    start_new_session=True)
        else:
            # the same command line, run in the fork: [python, -m, fluid_ros.nodes, EXE, args…]
            if cmd[1:3] != ['-m', 'fluid_ros.nodes']:
                raise ValueError(f'not a node command line: {cmd[:4]}')
            exe, argv = cmd[3], [cmd[0]] + cmd[4:]
            process = self._ctx.Process(target=_forked_node, name=name,
                                        args=(exe, argv, dict(env), str(log)))
            try:
                process.start()
            except (EOFError, ConnectionError) as exc:
                # the server died, e.g. an import of its preload raised (its traceback is
                # on stderr above): one clear error, not a traceback from multiprocessing
                raise OSError(f'the node fork server is gone ({type(exc).__name__}: its '
                              'imports may have failed, see above); --spawn exec starts '
                              'each node on its own') from None
            popen = Forked(process)
        g.procs.append(Proc(name, popen, log))


@dataclass
class Proc:
    """One node process."""

    name: str
    popen: subprocess.Popen | Forked
    log: Path
    stopped_by_us: bool = False

    @property
    def loop(self) -> str:
        """The loop (controller name) this node belongs to."""
        return self.name.split('/', 1)[0]

    @property
    def role(self) -> str:
        """The process's name in its loop (graph.loop_processes), e.g. ``pump``."""
        return self.name.split('/', 1)[-1]


@dataclass
class Graph:
    """A running graph."""

    out: Path
    procs: list[Proc] = field(default_factory=list)
    stoppers: list[threading.Thread] = field(default_factory=list)   # stop_in_background
    shm_before: frozenset[str] = field(default_factory=shm.segments)   # graph/shm.py
    reclaimed: list[str] = field(default_factory=list)    # segments its nodes left behind

    def alive(self, names: Sequence[str] | None = None) -> list[Proc]:
        return [p for p in self.procs if (names is None or p.name in names)
                and p.popen.poll() is None]

    def loops(self) -> list[str]:
        """The control loops (a live view is not one: it ends with the last loop)."""
        return list(dict.fromkeys(p.loop for p in self.procs
                                  if p.role == graph.PATIENT))


def ros_env(domain_id: int | None = None, base: Mapping[str, str] | None = None) -> dict[str, str]:
    """Environment for the nodes: loopback-only discovery and an isolated domain."""
    env = dict(os.environ if base is None else base)
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    if domain_id is not None:
        env['ROS_DOMAIN_ID'] = str(graph.check_domain_id(domain_id))
    elif 'ROS_DOMAIN_ID' not in env:
        env['ROS_DOMAIN_ID'] = str(graph.random_domain_id())
    else:
        try:
            graph.check_domain_id(env['ROS_DOMAIN_ID'])
        except ValueError as exc:
            raise ParameterError(f'ROS_DOMAIN_ID: {exc}') from None
    env.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
    env.setdefault('FASTDDS_DEFAULT_PROFILES_FILE', str(graph.FASTDDS_PROFILE))
    from fluid_ros import blas
    blas.set_env(env)                      # one BLAS thread per node (fluid_ros/blas.py)
    env['PYTHONUNBUFFERED'] = '1'
    env[orphans.ENV] = str(os.getpid())    # a node ends if this launcher dies (graph.orphans)
    return env


def command(spec: graph.NodeLaunch, params_file: Path) -> list[str]:
    """Command line of one node (graph.NodeLaunch), the way ``ros2 run`` passes --ros-args."""
    cmd = [sys.executable, '-m', 'fluid_ros.nodes', spec.executable, '--ros-args']
    if spec.namespace:
        cmd += ['-r', f'__ns:={spec.namespace}']
    for src, dst in spec.remappings:
        cmd += ['-r', f'{src}:={dst}']
    cmd += ['--params-file', str(params_file)]
    for name, value in spec.parameters:
        cmd += ['-p', f'{name}:={_ros_value(value)}']
    return cmd


def _ros_value(value: Any) -> str:
    """A parameter value as ``-p name:=value`` takes it (YAML)."""
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, (list, tuple)):
        return '[' + ','.join(_ros_value(v) for v in value) + ']'
    return str(value)


def node_command(exe: str, namespace: str, params_file: Path,
                 extra: Sequence[str] = ()) -> list[str]:
    """Command line of one node of a loop in ``namespace``, plus ``extra`` ``--ros-args``.

    Its clock remapped, sim time unless it is the patient (tests, benchmarks).
    """
    return command(graph.loop_node(exe, exe, namespace), params_file) + list(extra)


def external_command(user_cmd: Sequence[str], spec: graph.NodeLaunch,
                     params_file: Path) -> list[str]:
    """An outside controller's command line: the user's, plus the loop's ``--ros-args``.

    Its namespace, its node name (graph.EXTERNAL_CONTROLLER), the loop's clock, the
    parameter file and sim time: a node that passes its arguments to ``rclpy.init`` (or
    ``rclcpp::init``) takes them, as every ``ros2 run`` node does.
    """
    ros_args = command(spec, params_file)[4:]            # from '--ros-args' on
    return [*user_cmd, ros_args[0], '-r', f'__node:={graph.EXTERNAL_CONTROLLER}',
            *ros_args[1:]]


def start(params: Mapping[str, Any], controllers: Sequence[str], out: Path,
          env: Mapping[str, str], record: bool = True,
          live: tuple[str, int] | None = None, spawn: str | Spawner = DEFAULT_SPAWN,
          external: Mapping[str, Sequence[str] | None] | None = None,
          loop_params: Mapping[str, Mapping[str, Any]] | None = None) -> Graph:
    """Write OUT/params.yaml and start every node of every loop (and the live view).

    ``loop_params``: loop → its own overrides (the CLI lets only ``sensor.*`` differ),
    written to ``OUT/params-LOOP.yaml`` for that loop's nodes.

    ``external``: loop name → an outside controller's command line (started with the
    loop's ``--ros-args``: :func:`external_command`), or None for one the user starts
    (``wait``: its command line is printed).

    ``live``: (host, port) of the Foxglove WebSocket server of ``nodes/live.py``; it starts
    first, so that a client connecting early sees every loop from its first sample.
    ``spawn``: ``fork`` or ``exec`` (module docstring), or a :class:`Spawner` made earlier
    (``fluid-ros launch`` starts its fork server before its pre-flight checks, so that the
    server's imports overlap them).
    """
    for ctrl in controllers if record else ():
        bag = bag_dir(out, ctrl, bool(params.get('graph.sessions_file')))
        # the recorder would refuse it, and the loop wait for its recorder until the
        # discovery timeout: say so now
        if bag.exists() and (not bag.is_dir() or any(bag.iterdir())):
            raise ParameterError(f'{bag}: holds a recording already (a bag is never '
                                 'overwritten): choose another output directory')
    out.mkdir(parents=True, exist_ok=True)
    (out / 'logs').mkdir(exist_ok=True)
    files = write_params(out, params, loop_params or {})
    g = Graph(out)
    spawn_node = spawn if isinstance(spawn, Spawner) else \
        Spawner(spawn, executables(controllers, record, live is not None), env)
    try:
        _start_nodes(g, spawn_node, files, controllers, out, env, record, live,
                     external or {}, bool(params.get('graph.sessions_file')))
    except BaseException:
        stop(g)                 # never half a graph left running: what started is stopped
        raise
    return g


def checked_params(params: Mapping[str, Any],
                   loop_params: Mapping[str, Mapping[str, Any]]) -> dict[str, dict[str, Any]]:
    """The launch's validated parameters ('') and each loop's own: loop → its set.

    Each set's sensor is built too: one that reads what the patient does not model is
    refused (ParameterError) before anything starts.
    """
    from fluid_ros.run import factory, schema
    checked = {}
    for loop, over in [('', {}), *loop_params.items()]:
        checked[loop] = schema.validate({**params, **over})
        factory.sensor(checked[loop])
    return checked


def write_params(out: Path, params: Mapping[str, Any],
                 loop_params: Mapping[str, Mapping[str, Any]]) -> dict[str, Path]:
    """OUT/params.yaml ('') and each loop's own OUT/params-LOOP.yaml: loop → its file.

    Every set is checked first (:func:`checked_params`), so nothing is written for a launch
    that cannot run.
    """
    from fluid_ros.run import scenarios
    files = {}
    for loop, values in checked_params(params, loop_params).items():
        files[loop] = out / (f'params-{loop}.yaml' if loop else 'params.yaml')
        files[loop].write_text(scenarios.render_yaml(values, header='Effective parameters '
                               f"of this launch{f', loop {loop}' if loop else ''}."),
                               encoding='utf-8')
    return files


def _start_nodes(g: Graph, spawn_node: Spawner, files: Mapping[str, Path],
                 controllers: Sequence[str],
                 out: Path, env: Mapping[str, str], record: bool,
                 live: tuple[str, int] | None,
                 external: Mapping[str, Sequence[str] | None] | None = None,
                 multi: bool = False) -> None:
    """Start the live view (if any), then every loop's processes (graph.loop_processes).

    ``files``: the launch's parameter file ('') and any loop's own (loop → its file).
    """
    external = external or {}
    if live is not None:
        cmd = command(graph.live_launch(tuple(controllers), *live), files[''])
        spawn_node(g, f'{graph.LIVE}/{graph.LIVE}', cmd, out / 'logs' / f'{graph.LIVE}.log', env)
    for ctrl in controllers:
        params_file = files.get(ctrl, files[''])
        for spec in graph.loop_launch(ctrl, record, str(bag_dir(out, ctrl, multi)),
                                      str(params_file)):
            log = out / 'logs' / f'{ctrl}_{spec.name}.log'
            if spec.executable != graph.EXTERNAL_CONTROLLER:
                spawn_node(g, f'{ctrl}/{spec.name}', command(spec, params_file), log, env)
            elif external.get(ctrl) is not None:
                spawn_node(g, f'{ctrl}/{spec.name}', external_command(
                    external[ctrl], spec, params_file), log, env, external=True)
            else:
                print(f'loop {ctrl}: waiting for your controller node '
                      f'{spec.namespace}/{graph.EXTERNAL_CONTROLLER}; start it with\n  '
                      f"YOUR_COMMAND {' '.join(external_command([], spec, params_file))}\n"
                      f"  ROS_DOMAIN_ID={env.get('ROS_DOMAIN_ID')} "
                      f"ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST "
                      f"(within graph.discovery_timeout_s)", flush=True)


RECORDER_DRAIN_TIMEOUT_S = 15.0


def stop(g: Graph, grace_s: float = 5.0, loop: str | None = None,
         drain: bool = False) -> None:
    """SIGINT, then SIGTERM, then SIGKILL whatever still runs (of ``loop``); the pumps first.

    The actuator stops first (its last words are STP), so nothing after the session —
    e.g. the pump's safe state when its controller exits — is dosed or recorded. The
    recorders go last; with ``drain`` (the session ended) each is first given time to
    finish on its own, once its queue is drained. Stopping the whole graph first waits for
    the loops already being stopped (:func:`stop_in_background`).
    """
    if loop is None:
        for t in g.stoppers:
            t.join()
    mine = [p for p in g.procs if loop is None or p.loop == loop]
    pumps = [p.name for p in mine if p.role == graph.PUMP]
    recorders = [p.name for p in mine if p.role == graph.RECORDER]
    others = [p.name for p in mine if p.name not in pumps and p.name not in recorders]
    _stop(g, pumps, grace_s)
    _stop(g, others, grace_s)
    # a recorder ends itself once the session end is in and its queue is drained
    # (nodes/recorder.py); only one that does not is stopped
    deadline = time.monotonic() + (RECORDER_DRAIN_TIMEOUT_S if drain else 0.0)
    while g.alive(recorders) and time.monotonic() < deadline:
        time.sleep(POLL_S)
    _stop(g, recorders, grace_s)
    if loop is None and not g.alive():
        g.reclaimed += shm.reclaim(g.shm_before)


def stop_in_background(g: Graph, loop: str) -> None:
    """Stop one loop whose session ended (drained, :func:`stop`) in a thread of its own.

    Its nodes' teardown takes a few tenths of a second; meanwhile the launcher goes on
    watching the other loops, and reads the finished bags.
    """
    t = threading.Thread(target=stop, args=(g,), kwargs={'loop': loop, 'drain': True},
                         name=f'stop {loop}')
    t.start()
    g.stoppers.append(t)


def wait_for_bags(g: Graph) -> None:
    """Wait until every loop's recorder has ended: its bag is then finished.

    Each ends itself once its session end is recorded; :func:`stop` ends one that does not.
    """
    recorders = [p.name for p in g.procs if p.role == graph.RECORDER]
    while g.alive(recorders) and any(t.is_alive() for t in g.stoppers):
        time.sleep(POLL_S)


def _stop(g: Graph, names: Sequence[str] | None, grace_s: float) -> None:
    for sig, wait in ((signal.SIGINT, grace_s), (signal.SIGTERM, 3.0), (signal.SIGKILL, 2.0)):
        live = g.alive(names)
        if not live:
            return
        if sig != signal.SIGINT:    # they ignored SIGINT: their stacks into their logs first
            _signal(live, signal.SIGUSR1)           # (faulthandler, nodes/process.py)
            time.sleep(0.2)
        _signal(live, sig)
        deadline = time.monotonic() + wait
        while g.alive(names) and time.monotonic() < deadline:
            time.sleep(POLL_S)


def _signal(procs: Sequence[Proc], sig: int) -> None:
    for p in procs:
        p.stopped_by_us = True
        try:
            p.popen.send_signal(sig)
        except ProcessLookupError:
            pass


class Progress:
    """A live line per loop while the graph runs, read from the nodes' own output.

    The patient prints ``progress t_min=… true_bv_ml=… measured_bv_ml=… dose_ml_min=…`` per
    control period and every node ``health <node> <level> <message>`` when its health changes
    (nodes/base.py); this reads the new lines of the patient's and the pump's logs. On a
    terminal: one tqdm bar per loop; otherwise a plain line per loop every ``every_s``.
    """

    def __init__(self, g: Graph, params: Mapping[str, Any], every_s: float = 10.0,
                 stream: Any = None) -> None:
        self.g, self.every_s = g, every_s
        self.stream = stream if stream is not None else sys.stderr
        self.n = round(params['scenario.duration_min'] / params['scenario.control_period_min'])
        self.h_min = params['scenario.control_period_min']
        self.paced = params['graph.mode'] == 'paced'
        self.rate = params['graph.real_time_factor']
        self.state: dict[str, dict[str, Any]] = {loop: {'pump': 'starting'} for loop in g.loops()}
        self._pos: dict[Path, int] = {}
        self._last_print = 0.0
        self._t0: dict[str, float] = {}
        self._bars: dict[str, Any] = {}
        if getattr(self.stream, 'isatty', lambda: False)():
            from tqdm import tqdm
            self._bars = {loop: tqdm(total=self.n, desc=loop, unit='step', position=i,
                                     file=self.stream, leave=True, dynamic_ncols=True)
                          for i, loop in enumerate(self.state)}

    def _new_lines(self, path: Path) -> list[str]:
        try:
            with open(path, 'rb') as fh:
                fh.seek(self._pos.get(path, 0))
                data = fh.read()
        except OSError:
            return []
        cut = data.rfind(b'\n') + 1            # whole lines only
        self._pos[path] = self._pos.get(path, 0) + cut
        return data[:cut].decode('utf-8', 'replace').splitlines()

    def _read(self, loop: str) -> None:
        st = self.state[loop]
        logs = self.g.out / 'logs'
        for line in self._new_lines(logs / f'{loop}_{graph.PATIENT}.log'):
            if line.startswith('progress '):
                try:
                    st.update({k: float(v) for k, v in
                               (kv.split('=', 1) for kv in line.split()[1:])})
                except ValueError:
                    continue
                self._t0.setdefault(loop, time.monotonic())
        for line in self._new_lines(logs / f'{loop}_{graph.PUMP}.log'):
            words = line.split(' ', 3)     # the pump's own, not its supervisor's (same log)
            if words[:2] == ['health', graph.PUMP] and len(words) == 4:
                st['pump'] = words[3]

    def line(self, loop: str) -> str:
        """``rhc  t 12/60 min  BV 4123 true / 4101 measured mL  dose 58.3 mL/min  pump …``."""
        st = self.state[loop]
        if 't_min' not in st:
            return f'{loop:<4} waiting for the loop to start  pump {st["pump"]}'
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

    def update(self) -> None:
        """Read what is new; redraw the bars, or print the lines when due."""
        for loop in self.state:
            self._read(loop)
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
                self._read(loop)
                print(self.line(loop), file=self.stream, flush=True)


def wait_for_patients(g: Graph, timeout_s: float, progress: Progress | None = None) -> bool:
    """True if every patient ended the session before the timeout.

    Each loop is stopped as soon as its own patient has ended (in the background:
    :func:`stop_in_background`): its controller would otherwise miss the samples that no
    longer come and command its fallback, and the recorder would keep that post-session
    traffic.
    """
    pending = g.loops()
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        for loop in list(pending):
            if not g.alive([f'{loop}/{graph.PATIENT}']):
                stop_in_background(g, loop)
                pending.remove(loop)
        if progress is not None:
            progress.update()
        if not pending:
            if progress is not None:
                progress.close()
            return True
        # a failed node of the loop ends the wait (the loop cannot go on); a failed recorder
        # does not: the patient is kept safe by its loop, the launch reports the failure
        others_dead = [p for p in g.procs if p.loop in pending and p.role != graph.RECORDER
                       and p.popen.poll() not in (None, 0)]
        if others_dead:
            for loop in {p.loop for p in others_dead if p.role in graph.CONTROLLER_NODES}:
                await_safe_state(g, loop)
            break
        time.sleep(2 * POLL_S)
    if progress is not None:
        progress.close()
    return False


# A controller that died: how long its pump may take to enter its safe state (liveliness
# lease + its confirmation, graph.COMMAND_LEASE_S and nodes/pump.py, with margin) and to
# have that report recorded, before the loop is stopped [s].
SAFE_STATE_WAIT_S = 3.0           # assumed (lease 0.5 + confirmation 0.2, with margin)
SAFE_STATE_RECORD_S = 0.5         # assumed
SAFE_STATE_LOG = ('safe state', 'pump stopped')     # the pump's log line of its safe state


def await_safe_state(g: Graph, loop: str) -> bool:
    """Wait until the loop's pump has logged its safe state (then its report is recorded).

    The pump publishes its safe rate when it enters the safe state; stopping it first would
    leave no record of that (its last words need no ROS). True if it was seen in time.
    """
    pump = next((p for p in g.procs if p.loop == loop and p.role == graph.PUMP), None)
    deadline = time.monotonic() + SAFE_STATE_WAIT_S
    while pump is not None and pump.popen.poll() is None and time.monotonic() < deadline:
        try:
            text = pump.log.read_text(encoding='utf-8', errors='replace')
        except OSError:
            text = ''
        if any(s in line for line in text.splitlines()[-50:] for s in SAFE_STATE_LOG
               if '[ERROR]' in line or '[WARN]' in line):
            time.sleep(SAFE_STATE_RECORD_S)
            return True
        time.sleep(5 * POLL_S)
    return False


def failures(g: Graph) -> list[str]:
    """Nodes that failed: non-zero exit, or needed more than SIGINT to stop."""
    bad = []
    for p in g.procs:
        rc = p.popen.returncode
        if rc is None:
            bad.append(f'{p.name}: still running')
        elif rc not in (0, -signal.SIGINT, -graph.TEARDOWN_HUNG_SIGNAL) \
                and not (p.stopped_by_us and rc == 0):
            why = ' (it refused an intrusion: see the ERROR "intrusion refused" lines)' \
                if rc == INTRUSION_STATUS else ''
            bad.append(f'{p.name}: exit status {rc}{why} (log: {p.log})' + log_tail(p.log))
    return bad


def warnings(g: Graph) -> list[str]:
    """What ended cleanly but not wholly: hung DDS teardowns, segments left behind.

    A node whose work ended cleanly but whose teardown hung (nodes/process.run); the
    shared-memory segments of nodes that ended without destroying their participant,
    removed by :func:`stop` (graph/shm.py).
    """
    hung = [f'{p.name}: its DDS teardown hung after a clean finish; ended without it '
            f'(stacks in {p.log})' for p in g.procs
            if p.popen.returncode == -graph.TEARDOWN_HUNG_SIGNAL]
    left = [f'{len(g.reclaimed)} Fast DDS shared-memory segment(s) left in {shm.SHM_DIR} '
            f'by nodes that ended without destroying their participant: removed '
            f'({", ".join(g.reclaimed)})'] if g.reclaimed else []
    return hung + left


INTRUSION_STATUS = 4    # nodes/common.EXIT_INTRUSION (no rclpy here)
LOG_TAIL_LINES = 60     # a failed node's stacks (faulthandler) fit, so CI output shows them


def log_tail(path: Path, lines: int = LOG_TAIL_LINES) -> str:
    """The last ``lines`` of a node's log, each on its own indented line ('' if none)."""
    try:
        with open(path, 'rb') as f:
            f.seek(0, os.SEEK_END)
            f.seek(max(0, f.tell() - 200 * lines))
            tail = f.read().decode('utf-8', 'replace').splitlines()[-lines:]
    except OSError:
        return ''
    return ''.join(f'\n    | {line}' for line in tail)


def bag_dir(out: Path, loop: str, multi: bool = False) -> Path:
    """Where a loop records: ``OUT/LOOP/bag``; ``multi`` sessions: ``OUT/LOOP/sessions``.

    ``sessions`` holds a bag per session (nodes/recorder.py).
    """
    return out / loop / ('sessions' if multi else 'bag')


def session_timeout_s(params: Mapping[str, Any]) -> float:
    """Wall time a run may take before the launcher gives up on it."""
    if params['graph.mode'] == 'paced':
        return params['scenario.duration_min'] * 60.0 / params['graph.real_time_factor'] + 60.0
    return 600.0
