"""How a launch's node processes start: their environment, command lines, the fork server.

Each node is its own OS process either way. With ``exec`` each one is a fresh interpreter
running the ``ros2 run`` command line (:func:`node_command`); with ``fork`` (the default
where the platform has it) one stdlib fork server imports the node modules once and forks
every node from it, before any of them initialises rclpy or DDS. Why: ten interpreters
each importing numpy, CasADi and rclpy were most of a lockstep run's wall time on two
cores (bench/bench_graph.py measures both). DDS stays on this machine:
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` unless set, a fresh ``ROS_DOMAIN_ID`` unless
given (:func:`ros_env`). No rclpy here.
"""

from __future__ import annotations

import multiprocessing
import os
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any, Mapping, Sequence

from fluid_ros import graph
from fluid_ros.errors import ParameterError
from fluid_ros.graph import orphans

SPAWN_MODES = ('fork', 'exec')
POLL_S = 0.01     # how often a process's exit is looked for while it is awaited [s]
DEFAULT_SPAWN = 'fork' if 'forkserver' in multiprocessing.get_all_start_methods() else 'exec'


class Forked:
    """A node forked by the fork server: the part of ``subprocess.Popen`` the launcher uses.

    Thread-safe, as ``subprocess.Popen`` is: the loops are stopped from threads of their own
    (:func:`stop_in_background`), and multiprocessing reads a child's exit status from the
    fork server's pipe, where two concurrent readers could each get part of it.

    Parameters
    ----------
    process : multiprocessing.process.BaseProcess
        The started process of the fork server's context.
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
    """The executables a launch of these loops starts (the fork server preloads them).

    Parameters
    ----------
    controllers : Sequence[str]
        The launch's loops.
    record : bool, optional
        Whether the loops have recorders. Default True.
    live : bool, optional
        Whether the launch has the live view. Default False.

    Returns
    -------
    list of str
        Each loop's executables in start order (an outside controller's left out), then
        ``graph.LIVE`` if ``live``.
    """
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

    Parameters
    ----------
    exes : Sequence[str]
        The executables whose modules it preloads (keys of ``graph.EXECUTABLES``), besides
        ``graph.PRELOAD_MODULES``.
    env : Mapping[str, str]
        The environment the server starts under (this process's is restored after).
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
    """Starts node processes: ``exec`` (a fresh interpreter each) or ``fork`` (fork server).

    Parameters
    ----------
    mode : str
        ``fork`` or ``exec`` (``SPAWN_MODES``). With ``fork`` the fork server is started at
        once (:func:`start_fork_server`).
    exes : Sequence[str]
        The executables the fork server preloads (:func:`executables`); unused with
        ``exec``.
    env : Mapping[str, str]
        The environment the fork server starts under; unused with ``exec``.

    Raises
    ------
    ParameterError
        When ``mode`` is not one of ``SPAWN_MODES``.
    """

    def __init__(self, mode: str, exes: Sequence[str], env: Mapping[str, str]) -> None:
        if mode not in SPAWN_MODES:
            raise ParameterError(f'spawn: {mode!r} is not one of {SPAWN_MODES}')
        self.mode = mode
        if mode == 'fork':
            self._ctx = multiprocessing.get_context('forkserver')
            start_fork_server(exes, env)

    def __call__(self, name: str, cmd: list[str], log: Path, env: Mapping[str, str],
                 external: bool = False) -> subprocess.Popen | Forked:
        """Start one node from its ``python -m fluid_ros.nodes EXE --ros-args …`` line.

        ``external``: an outside controller's own command line, always exec'd. Its output
        goes to ``log``; the process is returned.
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
        return popen


def ros_env(domain_id: int | None = None, base: Mapping[str, str] | None = None) -> dict[str, str]:
    """Environment for the nodes: loopback-only discovery and an isolated domain.

    Besides ``ROS_DOMAIN_ID``: ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``,
    ``RMW_IMPLEMENTATION`` and ``FASTDDS_DEFAULT_PROFILES_FILE`` (``graph.FASTDDS_PROFILE``)
    unless set, one BLAS thread per node, unbuffered output, and this process's pid as the
    nodes' launcher (graph/orphans.py).

    Parameters
    ----------
    domain_id : int, optional
        The ROS domain id to use. Default None: the one ``base`` names if any (checked),
        else a fresh one reserved on this host (:func:`graph.random_domain_id`).
    base : Mapping[str, str], optional
        The environment to start from. Default None: this process's.

    Returns
    -------
    dict of str to str
        The nodes' environment.

    Raises
    ------
    ParameterError
        When the ``ROS_DOMAIN_ID`` of ``base`` is not a valid domain id.
    ValueError
        From :func:`graph.check_domain_id`, when ``domain_id`` is not a valid domain id.
    """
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
    """Command line of one node (graph.NodeLaunch), the way ``ros2 run`` passes --ros-args.

    Parameters
    ----------
    spec : graph.NodeLaunch
        The node: its executable, namespace, remappings and parameters.
    params_file : Path
        The parameter file (``--params-file``); the node's own parameters follow it
        (``-p``).

    Returns
    -------
    list of str
        ``[python, -m, fluid_ros.nodes, EXE, --ros-args, ...]``.
    """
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

    Parameters
    ----------
    exe : str
        The node's executable (also its name).
    namespace : str
        The loop's namespace, e.g. ``'/rhc'``.
    params_file : Path
        The parameter file.
    extra : Sequence[str], optional
        More ``--ros-args`` arguments, appended. Default none.

    Returns
    -------
    list of str
        The command line (:func:`command`), then ``extra``.
    """
    return command(graph.loop_node(exe, exe, namespace), params_file) + list(extra)


def external_command(user_cmd: Sequence[str], spec: graph.NodeLaunch,
                     params_file: Path) -> list[str]:
    """An outside controller's command line: the user's, plus the loop's ``--ros-args``.

    Its namespace, its node name (graph.EXTERNAL_CONTROLLER), the loop's clock, the
    parameter file and sim time: a node that passes its arguments to ``rclpy.init`` (or
    ``rclcpp::init``) takes them, as every ``ros2 run`` node does.

    Parameters
    ----------
    user_cmd : Sequence[str]
        The outside controller's own command line.
    spec : graph.NodeLaunch
        Its node in the loop (``graph.loop_launch``).
    params_file : Path
        The loop's parameter file.

    Returns
    -------
    list of str
        ``user_cmd``, then ``--ros-args`` with the node's name remapped to
        ``graph.EXTERNAL_CONTROLLER`` and the rest of :func:`command`'s arguments.
    """
    ros_args = command(spec, params_file)[4:]            # from '--ros-args' on
    return [*user_cmd, ros_args[0], '-r', f'__node:={graph.EXTERNAL_CONTROLLER}',
            *ros_args[1:]]
