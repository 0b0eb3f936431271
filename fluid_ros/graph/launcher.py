"""``fluid-ros launch``: the node graph as separate OS processes (no rclpy here).

For each controller a complete loop — patient, controller, pump (managed; its
``supervisor``, in the pump's process, configures and activates it: graph.loop_processes),
recorder — runs in its own namespace (``/rhc``, ``/pid``) with its own sim clock
(``/clock`` remapped to ``/<ns>/clock``), all from one effective parameter file written
to ``OUT/params.yaml``. The nodes start as graph/spawn.py says. Each loop then follows its
start-up and shutdown state machine (graph/startup.py), fed by what its nodes report on
the ROS graph (a monitor: nodes/monitor.py) and by their processes' exits: a loop whose
session ended is stopped at once (its pump first; SIGINT, then SIGTERM, then SIGKILL) — a
loop that finished early must not run on, unfed, while another is still going — and one
that failed is stopped once its pump is safe. The launch exits non-zero if any node
failed (graph/outcome.py).
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any, Mapping, Protocol, Sequence

from fluid_ros import graph
from fluid_ros.errors import ParameterError
from fluid_ros.graph import outcome, startup
from fluid_ros.graph.processes import Graph, Proc, stop, stop_in_background
from fluid_ros.graph.progress import Progress
from fluid_ros.graph.spawn import (
    DEFAULT_SPAWN,
    POLL_S,
    Spawner,
    command,
    executables,
    external_command,
)


def start(params: Mapping[str, Any], controllers: Sequence[str], out: Path,
          env: Mapping[str, str], record: bool = True,
          live: tuple[str, int] | None = None, spawn: str | Spawner = DEFAULT_SPAWN,
          external: Mapping[str, Sequence[str] | None] | None = None,
          loop_params: Mapping[str, Mapping[str, Any]] | None = None) -> Graph:
    """Write OUT/params.yaml and start every node of every loop (and the live view).

    Nothing is written while a loop's bag directory holds a recording already, nor while a
    parameter set is invalid. If starting the nodes fails, whatever started is stopped
    (:func:`stop`) before the error propagates: never half a graph left running.

    Parameters
    ----------
    params : Mapping[str, Any]
        The launch's parameters, validated and written to ``OUT/params.yaml``.
    controllers : Sequence[str]
        The loops, one per controller (``rhc``, ``pid``, or an outside controller's name).
    out : Path
        The output directory OUT: the parameter files, ``logs/``, each loop's recording.
    env : Mapping[str, str]
        The nodes' environment (:func:`fluid_ros.graph.spawn.ros_env`).
    record : bool, optional
        Whether each loop has a recorder. Default True.
    live : tuple of (str, int), optional
        (host, port) of the Foxglove WebSocket server of ``nodes/live.py``; it starts
        first, so that a client connecting early sees every loop from its first sample.
        Default None: no live view.
    spawn : str or Spawner, optional
        ``fork`` or ``exec`` (graph/spawn.py), or a :class:`Spawner` made earlier
        (``fluid-ros launch`` starts its fork server before its pre-flight checks, so that
        the server's imports overlap them). Default ``DEFAULT_SPAWN``.
    external : Mapping[str, Sequence[str] or None], optional
        Loop name → an outside controller's command line (started with the loop's
        ``--ros-args``: :func:`external_command`), or None for one the user starts
        (``wait``: its command line is printed).
    loop_params : Mapping[str, Mapping[str, Any]], optional
        Loop → its own overrides (the CLI lets only ``sensor.*`` differ), written to
        ``OUT/params-LOOP.yaml`` for that loop's nodes.

    Returns
    -------
    Graph
        The running graph: every started process, its log.

    Raises
    ------
    ParameterError
        When a loop's bag directory (:func:`bag_dir`) exists and is not an empty directory
        (a bag is never overwritten). Also, from :func:`write_params` and
        :class:`Spawner`, for an invalid parameter set or ``spawn`` mode.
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

    Parameters
    ----------
    params : Mapping[str, Any]
        The launch's parameters.
    loop_params : Mapping[str, Mapping[str, Any]]
        Loop → its own overrides, applied on top of ``params``.

    Returns
    -------
    dict of str to dict
        ``''`` → the launch's validated set, and each loop of ``loop_params`` → its own
        (``params`` with its overrides, validated).

    Raises
    ------
    ParameterError
        From the schema's validation or the sensor's construction, for a set that cannot
        run.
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

    Parameters
    ----------
    out : Path
        The output directory OUT (must exist).
    params : Mapping[str, Any]
        The launch's parameters.
    loop_params : Mapping[str, Mapping[str, Any]]
        Loop → its own overrides.

    Returns
    -------
    dict of str to Path
        ``''`` → ``OUT/params.yaml``, and each loop of ``loop_params`` →
        ``OUT/params-LOOP.yaml``.

    Raises
    ------
    ParameterError
        From :func:`checked_params`, for a set that cannot run.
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
        _spawn(g, spawn_node, f'{graph.LIVE}/{graph.LIVE}', cmd,
               out / 'logs' / f'{graph.LIVE}.log', env)
    for ctrl in controllers:
        params_file = files.get(ctrl, files[''])
        for spec in graph.loop_launch(ctrl, record, str(bag_dir(out, ctrl, multi)),
                                      str(params_file)):
            log = out / 'logs' / f'{ctrl}_{spec.name}.log'
            if spec.executable != graph.EXTERNAL_CONTROLLER:
                _spawn(g, spawn_node, f'{ctrl}/{spec.name}', command(spec, params_file), log,
                       env)
            elif external.get(ctrl) is not None:
                _spawn(g, spawn_node, f'{ctrl}/{spec.name}', external_command(
                    external[ctrl], spec, params_file), log, env, external=True)
            else:
                print(f'loop {ctrl}: waiting for your controller node '
                      f'{spec.namespace}/{graph.EXTERNAL_CONTROLLER}; start it with\n  '
                      f"YOUR_COMMAND {' '.join(external_command([], spec, params_file))}\n"
                      f"  ROS_DOMAIN_ID={env.get('ROS_DOMAIN_ID')} "
                      f"ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST "
                      f"(within graph.discovery_timeout_s)", flush=True)


def _spawn(g: Graph, spawn_node: Spawner, name: str, cmd: list[str], log: Path,
           env: Mapping[str, str], external: bool = False) -> None:
    g.procs.append(Proc(name, spawn_node(name, cmd, log, env, external), log))


class Reports(Protocol):
    """What the loops' nodes reported since the last call (nodes/monitor.py's ``Monitor``)."""

    def reports(self) -> list[startup.Report]: ...


def wait_for_loops(g: Graph, params: Mapping[str, Any], monitor: Reports,
                   progress: Progress | None = None, timeout_s: float | None = None,
                   deadlines: startup.Deadlines | None = None
                   ) -> dict[str, startup.LoopMachine]:
    """Drive each loop's state machine (graph/startup.py) until every one is terminal.

    Parameters
    ----------
    g : Graph
        The started graph (:func:`start`).
    params : mapping
        The launch's parameters (the deadlines: :class:`startup.Deadlines`).
    monitor : Reports
        The nodes' reports (health, steps, session ends).
    progress : Progress, optional
        The live progress line, fed the same reports.
    timeout_s : float, optional
        The launch's own limit [s] (default :func:`session_timeout_s`), then ``abort``.
    deadlines : startup.Deadlines, optional
        Each state's deadline (default: from ``params``).

    Returns
    -------
    dict
        Loop → its machine, DONE or FAILED (``reasons``). Each loop's bag is finished;
        the rest may still be stopping (:func:`stop` joins them).
    """
    now = time.monotonic()
    deadlines = deadlines or startup.Deadlines.from_params(params)
    follow = _Follower(g, {loop: startup.LoopMachine(loop, deadlines, now)
                           for loop in g.loops()}, progress)
    abort_at = now + (session_timeout_s(params) if timeout_s is None else timeout_s)
    while not all(m.done for m in follow.machines.values()):
        follow.take(monitor.reports())
        follow.exits()
        follow.tick(time.monotonic(), abort_at)
        time.sleep(2 * POLL_S)
    if progress is not None:
        progress.close()
    return follow.machines


class _Follower:
    """The loops' machines fed and acted on: what :func:`wait_for_loops` does each turn."""

    def __init__(self, g: Graph, machines: dict[str, startup.LoopMachine],
                 progress: Progress | None) -> None:
        self.g, self.machines, self.progress = g, machines, progress
        # (loop, node) → that node's first and latest ERROR reports (the cause, the end);
        # (loop, '') → the loop's
        self.errors: dict[tuple[str, str], list[str]] = {}
        self.exited: set[str] = set()

    def on(self, m: startup.LoopMachine, event: startup.Event | None, why: str = '') -> None:
        """Feed one event; stop the loop if it entered DRAINING or FAILING."""
        self.act(m, None if event is None else m.handle(event, time.monotonic(), why))

    def act(self, m: startup.LoopMachine, entered: startup.State | None) -> None:
        if entered in (startup.State.DRAINING, startup.State.FAILING):
            stop_in_background(self.g, m.loop, drain=entered is startup.State.DRAINING)

    def take(self, reports: Sequence[startup.Report]) -> None:
        """The monitor's reports: events, the loop's last error, the progress line's."""
        for r in reports:
            if r.loop in self.machines:
                if r.level >= 2:
                    for key in ((r.loop, r.node), (r.loop, '')):
                        seen, msg = self.errors.setdefault(key, []), f'{r.node}: {r.message}'
                        seen[1:] = [] if seen[:1] == [msg] else [msg]
                if self.progress is not None:
                    self.progress.report(r)
                self.on(self.machines[r.loop], r.event)

    def exits(self) -> None:
        """Each process that ended since the last turn, as its loop's event."""
        for p in self.g.procs:
            if p.loop in self.machines and p.name not in self.exited \
                    and p.popen.poll() is not None:
                self.exited.add(p.name)
                errors = next((self.errors[(p.loop, n)] for n in graph.process_nodes(p.role)
                               if (p.loop, n) in self.errors), None)
                if errors is None:       # its log, only if the monitor heard none of its own
                    logged = outcome.first_error(p.log) if p.popen.returncode else None
                    errors = [logged] if logged else self.errors.get((p.loop, ''))
                self.on(self.machines[p.loop], _exit_event(p),
                        f'{p.name}: exit status {p.popen.returncode}'
                        + (f' (error: {"; then ".join(errors)})' if errors else ''))

    def tick(self, now: float, abort_at: float) -> None:
        """Closed recordings, the launch's timeout, each state's deadline."""
        for loop, m in self.machines.items():
            if m.state in (startup.State.DRAINING, startup.State.FAILING) and \
                    _recording_closed(self.g, loop):
                self.on(m, startup.Event.BAG_CLOSED)
            elif now > abort_at and not m.done:
                self.on(m, startup.Event.ABORT, f'the launch timed out ({now - abort_at:.0f} '
                        's past its limit)')
            self.act(m, m.poll(now))
        if self.progress is not None:
            self.progress.update({loop: m.state for loop, m in self.machines.items()})


def _exit_event(p: Proc) -> startup.Event | None:
    """What a node's exit means to its loop (a recorder's failure is reported at the end)."""
    rc = p.popen.returncode
    if p.role == graph.PATIENT:
        return startup.Event.PATIENT_DONE if rc == 0 else startup.Event.NODE_FAILED
    if rc == 0 or p.role == graph.RECORDER:
        return None
    return startup.Event.CONTROLLER_FAILED if p.role in graph.CONTROLLER_NODES \
        else startup.Event.NODE_FAILED


def _recording_closed(g: Graph, loop: str) -> bool:
    """The loop's recorder has ended (its bag is finished); without one, all its nodes."""
    mine = [p for p in g.procs if p.loop == loop]
    recorders = [p for p in mine if p.role == graph.RECORDER]
    return not any(p.popen.poll() is None for p in (recorders or mine))


def bag_dir(out: Path, loop: str, multi: bool = False) -> Path:
    """Where a loop records: ``OUT/LOOP/bag``; ``multi`` sessions: ``OUT/LOOP/sessions``.

    ``sessions`` holds a bag per session (nodes/recorder.py).

    Parameters
    ----------
    out : Path
        The launch's output directory OUT.
    loop : str
        The loop's name.
    multi : bool, optional
        Whether the loop runs several sessions (``graph.sessions_file``). Default False.

    Returns
    -------
    Path
        ``OUT/LOOP/sessions`` if ``multi``, else ``OUT/LOOP/bag``.
    """
    return out / loop / ('sessions' if multi else 'bag')


def session_timeout_s(params: Mapping[str, Any]) -> float:
    """Wall time a run may take before the launcher gives up on it.

    Parameters
    ----------
    params : Mapping[str, Any]
        The launch's parameters (``graph.mode``; if paced, ``scenario.duration_min`` and
        ``graph.real_time_factor``).

    Returns
    -------
    float
        The limit [s]: a paced run's scenario duration at its real-time factor plus 60 s;
        600 s in any other mode.
    """
    if params['graph.mode'] == 'paced':
        return params['scenario.duration_min'] * 60.0 / params['graph.real_time_factor'] + 60.0
    return 600.0
