"""Executors, deadline spin loops and the ``main()`` shared by the node executables.

Facts about this rclpy (Jazzy) that shape the helpers: ``rclpy.experimental.EventsExecutor`` is
much faster than the classic executors but its ``spin*()`` calls without a timeout never run a
callback (nor see Ctrl-C), and the classic executors' ``spin_until_future_complete`` leaks on long
runs; so everything here spins with finite timeouts: :func:`spin_for` (the loops) and
:func:`spin_until` (waits on a predicate). A node executable handles SIGINT and SIGTERM itself
(:class:`StopSignals`): the loops end between two callbacks, and the context goes down only after
the node is destroyed, so that no callback ever publishes on a shut-down context.
"""
from __future__ import annotations

import contextlib
import faulthandler
import gc
import os
import re
import signal
import sys
import tempfile
import threading
import time
from types import MappingProxyType
from typing import Callable, Iterator, Mapping, Sequence

import rclpy
from rclpy.clock import Clock
from rclpy.clock_type import ClockType
from rclpy.context import Context
from rclpy.exceptions import NameValidationException, ParameterException, ParameterUninitializedException
from rclpy.executors import (Executor, ExternalShutdownException, MultiThreadedExecutor,
                             SingleThreadedExecutor)
from rclpy.experimental import EventsExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future

from ..core.config_files import check_parameter_file_size
from ..core.params import ParameterError

EXECUTORS = ("events", "single", "multi")

#: What this rclpy's EventsExecutor raises from spin_once when a KeyboardInterrupt hits while it
#: converts an event's argument to Python: a Ctrl-C, exit 0 (see :class:`StopSignals`).
SHUTDOWN_RACE = "Unable to convert call argument"

#: What rclpy raises when creating an entity on a context that has been shut down.
RCLError = _rclpy.RCLError

#: The clock of the slice timers: wall time, whatever use_sim_time says.
_STEADY = Clock(clock_type=ClockType.STEADY_TIME)

#: Longest a single spin_once waits, so that shutdown and predicates are seen promptly.
SPIN_SLICE = 0.1

#: Seconds the middleware teardown of a node executable may take before the process gives up on
#: it (see :func:`bounded_teardown`).
TEARDOWN_TIMEOUT = 15.0


def make_executor(kind: str = "events", context: Context | None = None) -> Executor:
    """``events`` (EventsExecutor, the default), ``single`` or ``multi`` on ``context``."""
    if kind == "events":
        return EventsExecutor(context=context)
    if kind == "single":
        return SingleThreadedExecutor(context=context)
    if kind == "multi":
        return MultiThreadedExecutor(context=context)
    raise ValueError(f"unknown executor {kind!r}; choose one of {', '.join(EXECUTORS)}")


def spin_until(executor: Executor, predicate: Callable[[], bool], timeout: float,
               slice_sec: float = 0.01) -> bool:
    """Spin until ``predicate()`` holds or ``timeout`` s pass; whether it holds.

    The predicate is evaluated after every callback: for waits (discovery, a reply), not for
    the loop itself (see :func:`spin_for`)."""
    deadline = time.monotonic() + timeout
    while not predicate():
        stop_if_signalled()
        remaining = deadline - time.monotonic()
        if remaining <= 0.0:
            return predicate()
        executor.spin_once(timeout_sec=min(slice_sec, remaining))
    return True


def is_events_executor(executor: Executor) -> bool:
    """Whether ``executor`` is this rclpy's (C++) EventsExecutor."""
    return isinstance(executor, _rclpy.EventsExecutor)


def spin_for(executor: Executor, seconds: float, until: Future | None = None) -> bool:
    """Run callbacks for about ``seconds``, or until ``until`` is done; whether it is done.

    On the EventsExecutor this is one ``spin_until_future_complete``: the callbacks run back to
    back inside its C++ loop, without a Python round trip per event. Its timeout is only honoured when the executor
    goes idle, so a one-shot timer ends the slice (a lock-step loop is never idle), and so does
    ``until`` when it completes. The classic executors, whose
    ``spin_until_future_complete`` leaks over long runs, get a ``spin_once`` deadline loop.
    """
    stop_if_signalled()
    if until is not None and until.done():
        return True
    nodes = list(executor.get_nodes()) if is_events_executor(executor) else []
    if nodes:
        end_of_slice = Future()

        def end(*_) -> None:
            if not end_of_slice.done():
                end_of_slice.set_result(None)

        try:
            timer = nodes[0].create_timer(max(seconds, 1.0e-6), end, clock=_STEADY)
        except RCLError:
            if nodes[0].context.ok():
                raise
            return until is not None and until.done()      # shut down (Ctrl-C, SIGTERM) meanwhile
        if until is not None:
            until.add_done_callback(end)
        try:
            executor.spin_until_future_complete(end_of_slice, timeout_sec=max(seconds, 0.0))
        finally:
            nodes[0].destroy_timer(timer)
            if until is not None:
                until.remove_done_callback(end)
        stop_if_signalled()
        return until is not None and until.done()
    deadline = time.monotonic() + seconds
    while until is None or not until.done():
        stop_if_signalled()
        remaining = deadline - time.monotonic()
        if remaining <= 0.0:
            break
        executor.spin_once(timeout_sec=min(SPIN_SLICE, remaining))
    return until is not None and until.done()


def spin_forever(executor: Executor, context: Context | None = None) -> None:
    """Spin until the context shuts down (Ctrl-C), in finite slices."""
    ctx = context or rclpy.get_default_context()
    while ctx.ok():
        spin_for(executor, SPIN_SLICE)


def freeze_startup_objects() -> None:
    """Collect once, then move every object alive now out of the garbage collector's reach.

    Called when a node is built and before it starts its loop: the collector then never scans
    the interpreter's, rclpy's and the node's long-lived objects again, so its occasional passes
    over the loop's short-lived objects stay short (fewer multi-100-us pauses at 1 kHz).
    """
    gc.collect()
    gc.freeze()


def use_realtime_priority(node: Node, priority: int) -> bool:
    """SCHED_FIFO at ``priority`` for every thread of this process (those started later by them
    inherit it); whether it applied. 0 leaves the scheduling alone; a refusal (no CAP_SYS_NICE,
    no rtprio limit) is logged as a warning and changes nothing."""
    if priority <= 0:
        return False
    logger = node.get_logger()
    threads = _threads()
    try:
        for tid in threads:
            os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(priority))
    except OSError as exc:
        normal_scheduling()                  # all or nothing
        logger.warning(f"realtime_priority {priority}: SCHED_FIFO refused ({exc.strerror}); running with the "
                       "normal scheduler (grant CAP_SYS_NICE or an rtprio limit in limits.conf)")
        return False
    logger.info(f"realtime_priority {priority}: SCHED_FIFO for the {len(threads)} threads of this process")
    return True


def _threads() -> list[int]:
    return sorted(int(t) for t in os.listdir("/proc/self/task"))


def normal_scheduling() -> None:
    """Every thread of this process back on the normal scheduler (undoes :func:`use_realtime_priority`)."""
    for tid in _threads():
        try:
            os.sched_setscheduler(tid, os.SCHED_OTHER, os.sched_param(0))
        except OSError:                      # a thread that just ended
            pass


def parameter_value(node: Node, name: str):
    """A parameter's value; None for an unset (uninitialized) one such as an empty list."""
    try:
        return node.get_parameter(name).value
    except ParameterUninitializedException:
        return None


class StopSignals:
    """SIGINT and SIGTERM while a node executable runs: recorded, and acted on between callbacks.

    rclpy's own handlers (disabled by :func:`run_node`) shut the context down inside the signal
    handler, wherever the process is: a callback half way then publishes on a shut-down context
    (a ``[FATAL] Exception in ... callback`` line from the EventsExecutor, a spurious
    ``rejected.internal_error``), and Python's default SIGINT handler raises KeyboardInterrupt into
    whatever code runs (a ``Future.__del__``, the EventsExecutor converting an event's argument:
    the :data:`SHUTDOWN_RACE` error). This handler only records the signal; the spin helpers
    (:func:`stop_if_signalled`, between callbacks, at least every :data:`SPIN_SLICE` s) then raise
    ExternalShutdownException, and :func:`run_node` tears down with the context still valid."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self) -> None:
        self.received: int | None = None
        self._previous: dict[int, object] = {}

    def __call__(self, signum, frame) -> None:
        self.received = signum

    def __enter__(self) -> StopSignals:
        global _stop_signals
        if threading.current_thread() is threading.main_thread():
            self._previous = {sig: signal.signal(sig, self) for sig in self.SIGNALS}
            _stop_signals = self
        return self

    def __exit__(self, *exc_info) -> None:
        global _stop_signals
        for sig, previous in self._previous.items():
            signal.signal(sig, previous)
        self._previous = {}
        if _stop_signals is self:
            _stop_signals = None

    def explains(self, exc: BaseException) -> bool:
        """Whether ``exc`` is how this rclpy reports a shutdown during dispatch: a callback that ran
        on after the context went down (its publish fails), or the race above."""
        if isinstance(exc, RCLError) and not rclpy.ok():
            return True
        return isinstance(exc, RuntimeError) and SHUTDOWN_RACE in str(exc) and (
            self.received is not None or not rclpy.ok())


#: The handler of the node executable running in this process, if any.
_stop_signals: StopSignals | None = None


def stop_if_signalled() -> None:
    """Raise ExternalShutdownException if SIGINT or SIGTERM came (outside any callback: the
    spin helpers call it between slices)."""
    if _stop_signals is not None and _stop_signals.received is not None:
        raise ExternalShutdownException()


def ros_params_files(argv: Sequence[str]) -> list[str]:
    """The files ``--params-file FILE`` names inside the ``--ros-args ... [--]`` sections of ``argv``."""
    files, in_ros_args = [], False
    tokens = iter(argv)
    for token in tokens:
        if token == "--ros-args":
            in_ros_args = True
        elif token == "--":
            in_ros_args = False
        elif in_ros_args and token == "--params-file":
            path = next(tokens, None)
            if path is not None:
                files.append(path)
    return files


@contextlib.contextmanager
def _stderr_held() -> Iterator[list[bool]]:
    """Holds what is written to file descriptor 2 (C code included) in the block; the yielded
    list's first item says whether to write it out at the end (True) or drop it."""
    replay = [True]
    sys.stderr.flush()
    try:
        saved = os.dup(2)
    except OSError:                          # no stderr at all: nothing to hold
        yield replay
        return
    with tempfile.TemporaryFile() as held:
        os.dup2(held.fileno(), 2)
        try:
            yield replay
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            if replay[0]:
                held.seek(0)
                os.write(2, held.read())


def init_refused(args: Sequence[str] | None) -> str | None:
    """``rclpy.init(args=args)``; None, or one line saying why the arguments were refused.

    A ``--params-file`` over the size limit is refused before rcl reads it. rcl refuses a bad
    ``-p``, ``-r``, ``--log-level`` or parameter file with an RCLError carrying its source
    locations, after logging "Failed to parse global arguments"; that line is dropped and the
    reason kept."""
    try:
        for path in ros_params_files(sys.argv if args is None else args):
            check_parameter_file_size(path)
    except ParameterError as exc:
        return str(exc)
    with _stderr_held() as replay:
        try:
            rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
        except RCLError as exc:
            replay[0] = False
            reason = re.sub(r",? at /\S+:\d+", "", str(exc)).removeprefix("failed to initialize rcl: ")
            reason = reason.replace(". Error: error not set", "")
            return "invalid ROS arguments: " + " ".join(reason.split())
    return None


def run_node(factory: Callable[[], Node], args: Sequence[str] | None = None, *,
             startup_errors: Mapping[type[Exception], int] = MappingProxyType({ParameterError: 2}),
             body: Callable[[Node, Executor], int | None] | None = None,
             finish: Callable[[Node], int | None] | None = None) -> int:
    """``main()`` of a node executable in the demo_nodes_py style; the process exit code.

    Initializes rclpy with ``args`` (arguments rcl refuses: one line, exit 2; see
    :func:`init_refused`) and builds the node: an override rclpy refuses (a wrong type, an
    invalid name) is one line and exit 2, an exception listed in
    ``startup_errors`` is logged and gives its exit code (default: a parameter error gives 2).
    Then ``body(node, executor)`` runs on the executor the node's ``executor_kind`` names (if it
    has one; else an EventsExecutor; default body: spin until Ctrl-C or shutdown) and gives the exit code (None: 0). Ctrl-C ends it cleanly. However it ended,
    ``finish(node)`` runs (a non-zero result replaces the code), then the node is destroyed.
    """
    status = 0
    with StopSignals() as signals:
        refused = init_refused(args)
        if refused is not None:
            rclpy.logging.get_logger("circhyd_ros").fatal(refused)
            return 2
        node = None
        executor = None
        try:
            if signals.received is not None:
                return 0
            try:
                node = factory()
            except (ParameterException, NameValidationException) as exc:    # rclpy's checks of -p, -r values
                rclpy.logging.get_logger("circhyd_ros").fatal(f"invalid ROS arguments: {exc}")
                return 2
            except tuple(startup_errors) as exc:
                rclpy.logging.get_logger("circhyd_ros").fatal(str(exc))
                return next(code for kind, code in startup_errors.items() if isinstance(exc, kind))
            executor = make_executor(getattr(node, "executor_kind", "events"))
            executor.add_node(node)
            freeze_startup_objects()
            if body is None:
                spin_forever(executor)
            else:
                status = body(node, executor) or 0
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        except RuntimeError as exc:
            if not signals.explains(exc):
                raise
        finally:
            if node is not None and finish is not None:
                status = finish(node) or status
            with bounded_teardown():
                if executor is not None:
                    executor.shutdown(timeout_sec=1.0)
                if node is not None:
                    node.destroy_node()
                rclpy.try_shutdown()
    return status


class bounded_teardown:
    """Ends the process (status 1, every thread's stack on stderr) if the block takes longer than
    :data:`TEARDOWN_TIMEOUT`.

    For the middleware teardown at exit, after the node's own work is done and its files are
    closed. Fast DDS 2.14 can deadlock there: rmw's ``destroy_participant`` waits in
    ``DomainParticipant::set_listener`` while a discovery thread, handling a peer's endpoint
    that went away at the same moment (peers stopped together), waits for the listener's mutex.
    The GIL is held throughout, so only faulthandler's C watchdog thread can end it."""

    def __init__(self, timeout: float = TEARDOWN_TIMEOUT):
        self.timeout = timeout

    def __enter__(self) -> bounded_teardown:
        faulthandler.dump_traceback_later(self.timeout, exit=True, file=sys.stderr)
        return self

    def __exit__(self, *exc_info) -> None:
        faulthandler.cancel_dump_traceback_later()
