"""run_node's lifecycle: how a Ctrl-C ends a node, and the exit codes.

Each case runs in its own interpreter (run_node initializes the default context and installs
signal handlers); the body stands in for an EventsExecutor dispatch interrupted by SIGINT.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[2]

SCRIPT = textwrap.dedent("""
    import os, signal, sys, time
    from rclpy.node import Node
    from std_msgs.msg import Float64
    from circhyd_ros.ros.runtime import SHUTDOWN_RACE, run_node

    CASE = sys.argv[1]

    if CASE == "explains":                     # with the context still up, as in the race
        import rclpy
        from circhyd_ros.ros.runtime import StopSignals
        rclpy.init()
        race = RuntimeError(SHUTDOWN_RACE + " '0' to Python object")
        flag = StopSignals()
        verdicts = [flag.explains(race)]
        flag.received = signal.SIGINT
        verdicts += [flag.explains(race), flag.explains(RuntimeError("other")), rclpy.ok()]
        from circhyd_ros.ros.runtime import RCLError
        verdicts.append(flag.explains(RCLError("publisher's context is invalid")))   # context up: real
        rclpy.shutdown()
        verdicts.append(flag.explains(RCLError("publisher's context is invalid")))   # after shutdown
        print(verdicts)
        sys.exit(0)

    def body(node, executor):
        if CASE in ("late_callback", "sigterm"):  # a signal, then a callback publishes, then a spin
            from circhyd_ros.ros.runtime import spin_for
            pub = node.create_publisher(Float64, "late", 10)
            os.kill(os.getpid(), signal.SIGINT if CASE == "late_callback" else signal.SIGTERM)
            time.sleep(0.2)                      # not interrupted: the handler only records the signal
            print("slept through the signal, context up:", node.context.ok(), flush=True)
            pub.publish(Float64())               # the context stays up until the node is destroyed
            spin_for(executor, 10.0)             # the loop ends here, between callbacks
            print("not reached", flush=True)
        if CASE == "real_error":
            raise RuntimeError(SHUTDOWN_RACE + " '0' to Python object")
        if CASE == "exit_code":
            return 3

    def finish(node):
        print("finish ran", flush=True)
        return 4 if CASE == "finish_fails" else None

    sys.exit(run_node(lambda: Node("runtime_probe"), ["--ros-args"], body=body, finish=finish))
""")


def _run(case: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [str(REPO_ROOT), os.environ.get("PYTHONPATH")])))
    return subprocess.run([sys.executable, "-c", SCRIPT, case], cwd=REPO_ROOT, env=env, capture_output=True,
                          text=True, timeout=60)


@pytest.mark.parametrize("case", ["late_callback", "sigterm"])
def test_a_signal_ends_the_loop_between_callbacks_with_the_context_still_up(case):
    """SIGINT or SIGTERM: a callback running meanwhile still publishes on a valid context (none
    of rclpy's handlers shut it down under it); the next spin ends the loop; a clean exit."""
    started = time.monotonic()
    done = _run(case)
    assert done.returncode == 0, done.stderr
    assert "slept through the signal, context up: True" in done.stdout and "finish ran" in done.stdout
    assert "not reached" not in done.stdout and time.monotonic() - started < 8.0
    assert "Traceback" not in done.stderr and "FATAL" not in done.stderr, done.stderr


def test_the_race_error_counts_as_ctrl_c_only_after_a_sigint_while_the_context_is_up():
    done = _run("explains")
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "[False, True, False, True, False, True]"


@pytest.mark.parametrize("case, code", [("real_error", 1), ("exit_code", 3), ("finish_fails", 4)])
def test_other_errors_and_codes_are_not_swallowed(case, code):
    done = _run(case)
    assert done.returncode == code, done.stderr
    assert "finish ran" in done.stdout
    if case == "real_error":
        assert "RuntimeError: Unable to convert call argument" in done.stderr


# -- spin_for: slices end even when the executor is never idle -----------------------------------
class PingPong:
    """A topic whose every message is answered by the next one: the executor never goes idle
    (as in lock-step). After ``stop_after`` s it stops, so that a broken slice still ends."""

    def __init__(self, ros, stop_after: float = 20.0):
        from std_msgs.msg import Float64
        self.count = 0
        self._stop_at = time.monotonic() + stop_after
        self._pub = ros.probe.create_publisher(Float64, "ping", 10)
        ros.probe.create_subscription(Float64, "ping", self._on_ping, 10)
        assert ros.spin_until(lambda: self._pub.get_subscription_count() > 0)
        self._pub.publish(Float64())

    def _on_ping(self, msg) -> None:
        self.count += 1
        if time.monotonic() < self._stop_at:
            self._pub.publish(msg)


@pytest.mark.parametrize("kind", ["events", "single"])
def test_spin_for_returns_under_constant_load_and_runs_the_callbacks(kind):
    from rclpy.task import Future

    from circhyd_ros.ros.runtime import spin_for
    from test.ros.conftest import RosHarness
    ros = RosHarness(kind)
    try:
        ping = PingPong(ros)
        t0 = time.monotonic()
        assert spin_for(ros.executor, 0.05) is False          # no future: never "done"
        elapsed = time.monotonic() - t0
        assert elapsed < 5.0, f"a 0.05 s slice took {elapsed:.1f} s (the EventsExecutor ignores its timeout when busy)"
        assert ping.count > 10
        done = Future()
        done.set_result(True)
        assert spin_for(ros.executor, 10.0, done) is True      # already done: at once
        pending = Future()
        timer = ros.probe.create_timer(0.02, lambda: pending.done() or pending.set_result(1))
        t1 = time.monotonic()
        assert spin_for(ros.executor, 30.0, pending) is True   # ends when the future completes
        assert time.monotonic() - t1 < 10.0
        ros.probe.destroy_timer(timer)
    finally:
        ros.close()


def test_spin_for_after_the_context_shut_down_returns_quietly():
    # A SIGTERM may shut the context down between a loop's ok() check and its next slice.
    from circhyd_ros.ros.runtime import spin_for
    from test.ros.conftest import RosHarness
    ros = RosHarness("events")
    try:
        ros.probe
        ros.context.shutdown()
        assert spin_for(ros.executor, 0.05) is False
    finally:
        ros.close()


# -- realtime_priority -------------------------------------------------------------------------
def _policies(pid: int) -> dict[int, tuple[int, int]]:
    """(policy, priority) of every thread of process ``pid``."""
    out = {}
    for tid in os.listdir(f"/proc/{pid}/task"):
        try:
            out[int(tid)] = (os.sched_getscheduler(int(tid)), os.sched_getparam(int(tid)).sched_priority)
        except OSError:          # a thread that just ended
            pass
    return out


@pytest.mark.parametrize("priority", [0, 7])
def test_realtime_priority_puts_every_thread_of_the_node_on_sched_fifo_or_says_why_not(tmp_path, priority):
    log = tmp_path / "filter.log"
    with open(log, "w") as out:
        proc = subprocess.Popen([sys.executable, "-m", "circhyd_ros.ros.filter_node", "--ros-args",
                                 "-r", f"__ns:=/rt_{os.getpid()}_{priority}", "-p", f"realtime_priority:={priority}"],
                                cwd=REPO_ROOT, stdout=out, stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + 20.0
        while "angle_filter ready" not in log.read_text() and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.05)
        time.sleep(0.3)                                    # the executor's threads are up
        policies = _policies(proc.pid)
        text = log.read_text()
    finally:
        proc.send_signal(signal.SIGINT)
        code = proc.wait(20)
    assert code == 0 and "angle_filter ready" in text, text
    assert len(policies) > 3                               # main, executor timers, DDS threads
    if priority == 0:
        assert "realtime_priority" not in text and set(policies.values()) == {(os.SCHED_OTHER, 0)}
    elif "SCHED_FIFO for the" in text:                     # allowed here (root, CAP_SYS_NICE or rtprio)
        assert set(policies.values()) == {(os.SCHED_FIFO, priority)}, policies
    else:                                                  # refused: said so, and nothing changed
        assert "SCHED_FIFO refused" in text and set(policies.values()) == {(os.SCHED_OTHER, 0)}, text


# -- bounded_teardown --------------------------------------------------------------------------
@pytest.mark.parametrize("hangs", [True, False])
def test_a_teardown_that_hangs_holding_the_gil_ends_the_process_with_its_stacks(hangs):
    code = textwrap.dedent(f"""
        import ctypes, time
        from circhyd_ros.ros.runtime import bounded_teardown
        with bounded_teardown(0.5):
            # a C call that keeps the GIL, like the rcl_node_fini that Fast DDS deadlocks
            ctypes.PyDLL(None).sleep({30 if hangs else 0})
        time.sleep(1.0)             # after the block the watchdog is off
        print("left the block")
    """)
    start = time.monotonic()
    proc = subprocess.run([sys.executable, "-c", code], cwd=REPO_ROOT, capture_output=True, text=True, timeout=60)
    took = time.monotonic() - start
    if hangs:
        assert proc.returncode == 1 and took < 20.0, (proc.returncode, took)
        assert "Timeout (0:00:00.500000)!" in proc.stderr and "left the block" not in proc.stdout, proc.stderr
    else:
        assert proc.returncode == 0 and "left the block" in proc.stdout and proc.stderr == "", proc.stderr
