"""What every node executable shares: rclpy start-up, the executor loop, signals,
dying with the launcher, and the readiness barrier (/fcp/ready).

Executor: ``rclpy.experimental.EventsExecutor`` (about 4x the callbacks per second of
SingleThreadedExecutor, docs/graph.md), driven by ``spin_once(timeout)`` in a loop that
also checks a stop flag.  Measured here: ``EventsExecutor.spin()`` neither returns on
SIGINT/SIGTERM nor idles (it used 40-75 % of a core with nothing to do), and
``spin_until_future_complete`` without a timeout did not return when a timer completed
the future; ``spin_once(timeout_sec=...)`` idles at ~0 % CPU and delivers ~55,000
callbacks per second, as fast as anything else.
"""
from __future__ import annotations

import ctypes
import json
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterable

from fcp_gait_ros.ros.topics import READY, ready_qos

__all__ = ["StopFlag", "init_context", "make_executor", "spin_until", "die_with_parent",
           "ReadyReporter", "split_ros_args", "fail", "EXIT_USAGE", "shutdown", "exit_process",
           "HARD_STOP_EXTRA_S"]

EXIT_USAGE = 2


class StopFlag:
    """Set by SIGINT/SIGTERM (or by code); ``reason`` says which."""

    def __init__(self):
        self.stopped = False
        self.reason = ""
        self._callbacks: list[Callable[[], None]] = []

    def set(self, reason: str = "stopped") -> None:
        if not self.stopped:
            self.stopped, self.reason = True, reason
            for cb in self._callbacks:
                try:
                    cb()
                except Exception:
                    pass

    def on_stop(self, callback: Callable[[], None]) -> None:
        self._callbacks.append(callback)

    def install(self) -> StopFlag:
        """SIGINT and SIGTERM set the flag (main thread only)."""
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                signal.signal(sig, lambda signum, frame: self.set(signal.Signals(signum).name))
        return self

    def __bool__(self) -> bool:
        return self.stopped


def split_ros_args(argv: list[str]) -> tuple[list[str], list[str]]:
    """(own arguments, ROS arguments incl. '--ros-args' ... [--]) of a command line."""
    if "--ros-args" not in argv:
        return list(argv), []
    i = argv.index("--ros-args")
    rest = argv[i:]
    if "--" in rest:
        j = rest.index("--")
        return list(argv[:i]) + rest[j + 1:], rest[:j]
    return list(argv[:i]), rest


def init_context(args: list[str] | None = None):
    """A fresh initialised rclpy context (rclpy's own signal handlers off: StopFlag does it)."""
    # rclpy only when a node starts: the direct launcher imports this module (StopFlag) without ROS
    import rclpy
    from rclpy.signals import SignalHandlerOptions
    context = rclpy.Context()
    rclpy.init(args=args, context=context, signal_handler_options=SignalHandlerOptions.NO)
    return context


def prepare_start(msg_types: Iterable[type]) -> None:
    """The part of a node's start that needs no rclpy context, done ahead (the fork server
    before it forks, a warm spare before it waits): the type support of ``msg_types`` and
    of the types rclpy's ``Node`` uses itself (parameter events, the type description
    service), each of which imports its modules when first loaded, and the
    configuration's validators, built when first used (core/schema.py SCHEMA) with
    pydantic's plugin lookup.  Measured: a leg forked without it imported some 130
    modules of its own (rosidl's parser, geometry_msgs, importlib.metadata) and built the
    validators, 8.5 MB more of its own memory (29 against 20.7 MB PSS)."""
    from rcl_interfaces.msg import ParameterEvent  # rclpy only for ROS: see init_context
    from rclpy.type_support import check_for_type_support, check_is_valid_srv_type
    from type_description_interfaces.srv import GetTypeDescription

    from fcp_gait_ros.core.config import load_config
    for msg_type in (*msg_types, ParameterEvent):
        check_for_type_support(msg_type)
    check_is_valid_srv_type(GetTypeDescription)
    load_config()


def make_executor(context=None):
    from rclpy.experimental import EventsExecutor  # rclpy only for ROS: see init_context
    return EventsExecutor(context=context)


def spin_until(executor, done: Callable[[], bool], period_s: float = 0.2,
               context=None) -> None:
    """Spin until ``done()`` (checked after every callback batch and every ``period_s``)."""
    while not done():
        if context is not None and not context.ok():
            return
        executor.spin_once(timeout_sec=period_s)


#: SIGALRM ends a node's process this long after :func:`shutdown`'s own watchdog would
#: (before the launcher's SIGTERM, 5 s after its SIGINT) [s]
HARD_STOP_EXTRA_S = 0.5


def exit_process(code: int | None) -> None:
    """End a node's process now with ``code`` (None: 0): stdout and stderr flushed, then
    ``os._exit`` -- no interpreter teardown.  For the ``__main__`` of the node executables,
    after :func:`shutdown`: everything a node writes (summary, history, logs) is written
    by then.  Measured: 2 of 25 processes-layout runs had a leg whose process, after
    logging its stop, ignored SIGINT and SIGTERM until the launcher's SIGKILL 8 s later,
    and printed nothing of the shutdown watchdog.  py-spy showed such a leg in
    ``Node.destroy_node`` -> ``rcl_node_fini`` -> Fast DDS ``destroy_participant`` ->
    ``DomainParticipant::set_listener``, waiting with the GIL held; the interpreter's
    own teardown runs no thread either."""
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except Exception:
            pass
    os._exit(0 if code is None else int(code))


def shutdown(executor, closers: Iterable[Callable[[], None]], context, grace_s: float = 3.0,
             exit_code: int = 0) -> None:
    """Tear down: executor first, then each node (``closers``), then the context.

    A watchdog thread ends the process with ``exit_code`` if that takes longer than
    ``grace_s`` (seen once in ~500 node shut-downs: destroy_node blocking after a run;
    the process must still go away on SIGINT, not wait for the launcher's SIGKILL).
    A thread cannot help where the block holds the GIL, so SIGALRM, whose default
    action ends the process in the kernel, is armed for ``HARD_STOP_EXTRA_S`` later and
    disarmed when the tear-down returns (only where SIGALRM has its default action: a
    process that handles it, e.g. pytest-timeout's, keeps its own).  A node's entry
    point then leaves with :func:`exit_process`, before the interpreter's teardown,
    where no thread helps either.
    """
    def watchdog():
        time.sleep(grace_s)
        try:
            sys.stderr.write(f"shutdown took longer than {grace_s:.1f} s; exiting\n")
            sys.stderr.flush()
        finally:
            os._exit(exit_code)
    threading.Thread(target=watchdog, daemon=True, name="shutdown-watchdog").start()
    alarm = threading.current_thread() is threading.main_thread() \
        and signal.getsignal(signal.SIGALRM) is signal.SIG_DFL
    if alarm:
        signal.setitimer(signal.ITIMER_REAL, grace_s + HARD_STOP_EXTRA_S)
    try:
        _tear_down(executor, closers, context)
    finally:
        if alarm:
            signal.setitimer(signal.ITIMER_REAL, 0.0)


def _tear_down(executor, closers: Iterable[Callable[[], None]], context) -> None:
    if executor is not None:
        try:
            executor.shutdown(timeout_sec=1.0)
        except TypeError:
            executor.shutdown()
        except Exception:
            pass
    for close in closers:
        try:
            close()
        except Exception:
            pass
    if context is not None and context.ok():
        context.try_shutdown()


def die_with_parent(sig: int = signal.SIGTERM) -> None:
    """Ask the kernel to send ``sig`` to this process when its parent dies (Linux
    prctl PR_SET_PDEATHSIG), so a killed launcher leaves no orphan node behind.  The
    launcher sets FCP_PARENT_PID; if that parent is already gone, exit now."""
    parent = os.environ.get("FCP_PARENT_PID")
    if not parent:
        return
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        PR_SET_PDEATHSIG = 1
        libc.prctl(PR_SET_PDEATHSIG, int(sig), 0, 0, 0)
    except (OSError, AttributeError):  # pragma: no cover - not Linux
        pass
    if str(os.getppid()) != parent:
        # the launcher died between fork and prctl
        os._exit(128 + int(sig))


def fail(prog: str, message: str, code: int = EXIT_USAGE) -> int:
    """One clean line on stderr, the exit code to return."""
    print(f"{prog}: error: {' '.join(str(message).split())}", file=sys.stderr, flush=True)
    return code


class ReadyReporter:
    """Publishes the node's name on /fcp/ready (transient local) once every endpoint the
    lockstep protocol needs is matched: each publisher has at least the subscribers the
    graph needs, each subscription at least its publishers.

    Matching on the writer's side is what makes the first messages safe: a reliable
    writer that has matched a reader delivers every later sample to it.  Until then a
    volatile sample would be lost and the lockstep would wait for a deadline.  The check
    runs on a 50 ms timer during start-up only; ``also`` is a further condition of the
    node's own (a restarted operator: the command in force restored).
    """

    def __init__(self, node, publishers: Iterable[tuple[object, int]],
                 subscriptions: Iterable[tuple[object, int]], period_s: float = 0.05,
                 on_ready: Callable[[], None] | None = None, also: Callable[[], bool] | None = None):
        from std_msgs.msg import String  # ROS messages only for a node: see init_context
        self.node = node
        self.publishers = [(p, n) for p, n in publishers if n > 0]
        self.subscriptions = [(s, n) for s, n in subscriptions if n > 0]
        self.ready = False
        self.on_ready = on_ready
        self.also = also                 # a further condition of the node's (a restored operator)
        self._pub = node.create_publisher(String, READY, ready_qos())
        self._msg = String()
        self._timer = node.create_timer(period_s, self._check)

    def missing(self) -> list[str]:
        """Endpoints not yet matched, e.g. 'pub /fcp/leg_L3/command 0/1'."""
        out = []
        for p, n in self.publishers:
            k = p.get_subscription_count()
            if k < n:
                out.append(f"pub {p.topic_name} {k}/{n}")
        for s, n in self.subscriptions:
            k = s.get_publisher_count()
            if k < n:
                out.append(f"sub {s.topic_name} {k}/{n}")
        return out

    def _check(self) -> None:
        if self.ready or self.missing() or (self.also is not None and not self.also()):
            return
        self.ready = True
        self._timer.cancel()
        self.node.destroy_timer(self._timer)
        self._msg.data = json.dumps({"node": self.node.get_fully_qualified_name(),
                                     "pid": os.getpid()})
        self._pub.publish(self._msg)
        if self.on_ready is not None:
            self.on_ready()
