"""One node process: start, spin, and every way out (``run``).

A process builds its nodes, spins them on one executor until one is done, SIGINT or
SIGTERM, then says their last words and tears ROS down under a deadline (:func:`run`).
"""

from __future__ import annotations

import sys
from typing import Callable, Sequence

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node

from fluid_ros import graph
from fluid_ros.errors import ParameterError
from fluid_ros.nodes.common import EXIT_BAD_PARAMETERS, EXIT_FAULT, EXIT_INTRUSION
from fluid_ros.nodes.guarded import Guarded

MAX_TAKE_ERRORS = 10      # in a row: then the middleware is broken, not one message


def _spin(nodes: Sequence[Node]) -> int:
    """Spin until one node is ``done`` (or forever), surviving a failed take inside rclpy.

    rclpy can raise RuntimeError while *taking* a message (seen: a pybind11 conversion
    error under a 100 Hz flood): one lost message is what the watchdogs are for, while a
    dead pump driver ends the therapy. Repeated errors end the process: returns 3 then,
    else 0.
    """
    context = nodes[0].context
    executor = SingleThreadedExecutor(context=context)
    for node in nodes:
        executor.add_node(node)
        if isinstance(node, Guarded):
            node.seal()
    done = [d for d in (getattr(n, 'done', None) for n in nodes) if d is not None]
    errors = 0
    try:
        while rclpy.ok(context=context) and not any(d.done() for d in done):
            try:
                executor.spin_once(timeout_sec=0.1)
                errors = 0
            except RuntimeError as exc:
                errors += 1
                nodes[0].get_logger().error(f'rclpy failed to deliver a message ({exc}); '
                                            f'{errors} in a row')
                if errors >= MAX_TAKE_ERRORS:
                    return EXIT_FAULT
    finally:
        executor.shutdown()
    return 0


def _exit_code(nodes: Sequence[Node]) -> int:
    """The process's status: the worst (highest) of its nodes' ``exit_code``.

    ``EXIT_INTRUSION`` if a node refused an intrusion and nothing worse happened.
    """
    return max((max(int(getattr(n, 'exit_code', 0)),
                    EXIT_INTRUSION if getattr(n, 'intrusions', 0) else 0) for n in nodes),
               default=0)


SHUTDOWN_TIMEOUT_S = 3.0    # for rclpy's own shutdown, once the node's last words are said


def _last_words(node: Node | None) -> None:
    """The node's ``last_words()``, once: :func:`run` calls this on every exit path."""
    hook = getattr(node, 'last_words', None)
    if hook is None or getattr(node, '_last_words_said', False):
        return
    node._last_words_said = True
    try:
        hook()
    except Exception as exc:  # noqa: BLE001 - last words must not mask the exit
        print(f'fluid_ros: shutdown hook failed: {exc}', file=sys.stderr)


def run(factory: Callable[[], Node] | Sequence[Callable[[], Node]],
        args: list[str] | None = None) -> int:
    """Spin a node until it finishes, SIGINT or SIGTERM; clean shutdown; exit status.

    ``factory``: one node's, or several, built in that order and composed in this process
    (one executor, one context: one DDS participant), in the manner of ros2/examples'
    ``composed.py``; the process ends when any of them is done, its status the worst of
    theirs, and each says its last words in the order given.
    A node may set ``node.done`` (an rclpy Future) to end on its own, with
    ``node.exit_code``. ``node.last_words()`` runs once on every exit path, before the
    context's shutdown where it can: for a recorder's bag, a pump's stop. It must not need
    ROS (a signal may have shut the context down already). Then rclpy shuts down, and the
    nodes and the context (the DDS participant) are destroyed: if that has not returned
    within ``SHUTDOWN_TIMEOUT_S`` (destroying a node can hang inside the middleware: seen in
    ``destroy_publisher`` and ``destroy_node``), every thread's stack goes to the log and the
    process ends, its last words said: by ``graph.TEARDOWN_HUNG_SIGNAL`` after a clean run
    (the launcher reports it as a warning: the node's work is done), with status 1 after a
    failed one. Parameter errors print one line and return 2; a node stopped while it is
    being built returns 0. The process then exits through the
    interpreter's teardown: an ``os._exit`` here was tried and left Fast DDS's shared-memory
    port locks held (its threads still run until the teardown), which blocked another
    process's publish for good.
    """
    # Long (72 lines) on purpose: every exit path of a node in one place, with the order
    # that keeps its output safe.
    import faulthandler
    import gc
    import signal

    from rclpy.impl.implementation_singleton import rclpy_implementation

    # type_supports: the type supports (and, with the first, rosidl_generator_py, lark and
    # hashlib) load now, before rclpy starts DDS threads: loaded beside them, a node
    # segfaulted in hashlib's OpenSSL import (2 of 30 exec-spawned launches here; the ROS
    # wheels bring their own OpenSSL 1.1). Forked nodes have them from the fork server.
    from fluid_ros import blas
    from fluid_ros.graph import orphans
    from fluid_ros.nodes import type_supports  # noqa: F401
    orphans.die_with_launcher()   # started by a launcher: end with it (SIGKILL included)
    faulthandler.enable()      # a native crash leaves the Python stacks in the node's log
    # and a hang too: the launcher sends SIGUSR1 before it escalates past SIGINT
    faulthandler.register(signal.SIGUSR1, all_threads=True)
    blas.single_thread()
    factories = [factory] if callable(factory) else list(factory)
    nodes: list[Node] = []
    code = 0
    try:
        ctx = rclpy.init(args=args if args is not None else sys.argv)
    except Exception as exc:  # noqa: BLE001 - rcl reports bad --ros-args / params files so
        print(f'fluid_ros: cannot start: {exc}', file=sys.stderr)
        return EXIT_BAD_PARAMETERS
    try:
        with ctx:
            try:
                try:
                    for make in factories:
                        nodes.append(make())
                except ParameterError as exc:
                    print(f'fluid_ros: parameter error: {exc}', file=sys.stderr)
                    return EXIT_BAD_PARAMETERS
                except rclpy_implementation.RCLError as exc:
                    if ctx.context.ok():
                        raise
                    # stopped while starting (e.g. the launcher ends a failed loop)
                    print(f'fluid_ros: stopped while starting ({exc})', file=sys.stderr)
                    return 0
                code = max(_spin(nodes), _exit_code(nodes))
            except (KeyboardInterrupt, ExternalShutdownException):
                code = _exit_code(nodes)
            finally:
                for node in nodes:
                    _last_words(node)
                sys.stdout.flush()
                sys.stderr.flush()
                _teardown_deadline(code)
                # The nodes go here, before rclpy's shutdown, as rclpy's own shutdown would
                # destroy them, but on every path: rclpy does so only while the context is
                # still up, not after a SIGINT. A node left alive defers the context's
                # destruction, and a forked node ends in os._exit without any teardown: its
                # participant's shared-memory segment stayed in /dev/shm (6 of 10 per launch).
                for node in reversed(nodes):
                    node.destroy_node()
        # The DDS participant goes now, under that timer, not in the interpreter's teardown:
        # its garbage collection is where nodes hung after a clean shutdown (stack:
        # "Garbage-collecting", then SIGTERM from the launcher).
        ctx.context.destroy()
        gc.collect()
    except (KeyboardInterrupt, ExternalShutdownException):
        code = _exit_code(nodes)
    finally:
        faulthandler.cancel_dump_traceback_later()
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        for node in nodes:
            _last_words(node)
    return code


def _teardown_deadline(code: int) -> None:
    """Bound the DDS teardown to come: stacks at ``SHUTDOWN_TIMEOUT_S``, then the end.

    Both act from outside the interpreter (faulthandler's own thread, the kernel's timer):
    a hang inside a middleware call need not give the GIL back. After a clean run the
    process ends by ``graph.TEARDOWN_HUNG_SIGNAL`` (default action), after a failed one
    with faulthandler's status 1, so the failure is not hidden behind the hang.
    """
    import faulthandler
    import signal
    faulthandler.dump_traceback_later(SHUTDOWN_TIMEOUT_S, exit=code != 0)
    if code == 0:
        signal.signal(graph.TEARDOWN_HUNG_SIGNAL, signal.SIG_DFL)
        signal.setitimer(signal.ITIMER_REAL, SHUTDOWN_TIMEOUT_S + 0.2)
