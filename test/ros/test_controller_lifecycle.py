"""The controller as a managed node, driven through the lifecycle services ``ros2 lifecycle`` calls.

A separate client node calls ``<controller>/change_state`` and ``<controller>/get_state``
(:class:`~circhyd_ros.ros.lifecycle.LifecycleClient`) while a probe plays the filter (stamped
``joint_states``) and reads ``valve_command``: nothing is answered while unconfigured, exactly
0.0 while inactive, the law's command while active, computed again here with the pure core
(the reference restarting at activation, the resume ramp when estimates came while disarmed),
0 V at once on deactivate and on shutdown; transitions the state does not offer are refused and
the node lives on; /diagnostics is never OK while disarmed.  The executable with
``autostart:=false`` is armed, disarmed and ended (exit 0) by ``shutdown`` from another process.
"""
from __future__ import annotations

import math
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from circhyd_ros.core.control.registry import make_controller
from circhyd_ros.core.control.step import control_step
from circhyd_ros.core.differentiators import StateEstimate
from circhyd_ros.core.params import ReferenceParameters, TimingParameters, ValveLimitParameters
from circhyd_ros.core.reference import JoinedReference
from circhyd_ros.ros import interfaces as names
from circhyd_ros.ros.controller_node import ControllerNode
from circhyd_ros.ros.health import status_name
from circhyd_ros.ros.lifecycle import LifecycleClient
from circhyd_ros.ros.node_params import DEFAULT_JOINT_NAME, NODE_PARAMETER_GROUPS, ControllerNodeParameters

pytestmark = pytest.mark.ros

REPO_ROOT = Path(__file__).resolve().parents[2]
T = TimingParameters().sample_period
PERIOD_NS = round(T * 1e9)
LAW = ControllerNodeParameters().law
RAMP = ControllerNodeParameters().resume_ramp_time
RAMP_SAMPLES = round(RAMP / T)


class Filter:
    """The probe as the angle filter: one stamped estimate at a time, the controller's answer awaited."""

    def __init__(self, ros):
        self.ros = ros
        self.pub = ros.probe.create_publisher(JointState, names.JOINT_STATES, names.LOOP_QOS)
        self.commands: list[float] = []
        self.diagnostics: list[DiagnosticStatus] = []
        self._subs = [ros.probe.create_subscription(Float64, names.VALVE_COMMAND,
                                                    lambda m: self.commands.append(m.data), names.LOOP_QOS),
                      ros.probe.create_subscription(DiagnosticArray, names.DIAGNOSTICS, self._on_diag, 10)]
        self.base_ns = ros.probe.get_clock().now().nanoseconds // PERIOD_NS * PERIOD_NS
        self.k = 0                      # the next estimate's sample index

    def _on_diag(self, msg: DiagnosticArray) -> None:
        self.diagnostics.extend(msg.status)

    @staticmethod
    def state(k: int) -> tuple[float, float, float]:
        return 0.05 * math.sin(0.01 * k), 0.3 * math.cos(0.02 * k), -2.0 * math.sin(0.03 * k)

    def send(self, answered: bool = True) -> tuple[float, float, float]:
        """Publish the next estimate; with ``answered``, wait for its command."""
        x = self.state(self.k)
        stamp = self.base_ns + self.k * PERIOD_NS
        msg = JointState(name=[DEFAULT_JOINT_NAME], position=[x[0]], velocity=[x[1]], effort=[x[2]])
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
        before = len(self.commands)
        self.pub.publish(msg)
        self.k += 1
        if answered:
            assert self.ros.spin_until(lambda: len(self.commands) > before, 5.0), f"estimate {self.k - 1} unanswered"
            assert len(self.commands) == before + 1
        return x

    def connected(self, node: ControllerNode) -> bool:
        return self.pub.get_subscription_count() > 0 and self._subs[0].get_publisher_count() > 0

    def status_of(self, node: ControllerNode, since: int) -> DiagnosticStatus:
        name = status_name(node)
        assert self.ros.spin_until(lambda: any(s.name == name for s in self.diagnostics[since:]), 5.0)
        return [s for s in self.diagnostics[since:] if s.name == name][-1]


class CoreLaw:
    """The law of the node's defaults in the pure core, stepped on the same estimates."""

    def __init__(self):
        group = NODE_PARAMETER_GROUPS["controller"][LAW]()
        self.law = make_controller(LAW, group, T, ValveLimitParameters().valve_limit)
        self.reference = JoinedReference.from_params(ReferenceParameters())

    def command(self, x: tuple[float, float, float], k: int, scale: float = 1.0) -> float:
        """The command for estimate ``x`` at sample ``k`` since activation (at k = 0 the reference
        joins the joint where it is, as the node's does at each activation)."""
        if k == 0:
            self.reference.join(0.0, x[0])
        return control_step(self.law, StateEstimate(*x), self.reference.sample(k * T), scale).command


def _controller(ros, **overrides) -> ControllerNode:
    """autostart false; on sim time with no /clock (as in lock-step before the first /clock): the
    estimate watchdog then runs on the stamps, so that a slow test machine cannot trip it."""
    params = [Parameter("autostart", value=False), Parameter("diagnostics_period", value=0.1),
              Parameter("use_sim_time", value=True)]
    params += [Parameter(k, value=v) for k, v in overrides.items()]
    return ros.add(ControllerNode, parameter_overrides=params)


def test_states_through_the_lifecycle_services(ros):
    node = _controller(ros)
    client = LifecycleClient(ros.node("lifecycle_client"), node.get_fully_qualified_name(), ros.executor)
    filt = Filter(ros)
    assert client.get_state() == "unconfigured"

    # Unconfigured: no topics, nothing answered; a transition it does not offer is refused.
    assert not client.change_state("activate")
    assert not client.change_state("deactivate")
    by_id = ros.probe.create_client(ChangeState, f"{node.get_fully_qualified_name()}/change_state")
    request = ChangeState.Request(transition=Transition(id=Transition.TRANSITION_ACTIVATE))
    assert not ros.wait(by_id.call_async(request)).success       # by id: rclpy alone would raise
    assert client.get_state() == "unconfigured"
    ros.spin_for(0.3)
    assert filt.pub.get_subscription_count() == 0
    filt.send(answered=False)
    ros.spin_for(0.2)
    assert filt.commands == []

    # Inactive: every accepted estimate answered with exactly 0.0; /diagnostics WARN, disarmed.
    assert client.change_state("configure")
    assert client.get_state() == "inactive"
    assert ros.spin_until(lambda: filt.connected(node), 5.0)
    mark = len(filt.diagnostics)
    for _ in range(20):
        filt.send()
    assert filt.commands == [0.0] * 20
    status = filt.status_of(node, mark)
    assert status.level == DiagnosticStatus.WARN and status.message.startswith("inactive (disarmed)")
    assert {kv.key: kv.value for kv in status.values}["lifecycle_state"] == "inactive"
    assert not client.change_state("deactivate") and client.get_state() == "inactive"

    # Active: the law's commands; the reference restarts at activation, and since estimates came
    # while disarmed the command ramps in over resume_ramp_time.
    core = CoreLaw()
    assert client.change_state("activate")
    assert client.get_state() == "active"
    start = len(filt.commands)
    expected = []
    for j in range(RAMP_SAMPLES + 30):
        x = filt.send()
        expected.append(core.command(x, j, min((j + 1) / RAMP_SAMPLES, 1.0)))
    got = filt.commands[start:]
    assert got == pytest.approx(expected, rel=1e-9, abs=1e-12)
    assert got[0] != 0.0 and abs(got[RAMP_SAMPLES + 5]) > 10 * abs(got[0])   # ramped in, then the full command
    assert not client.change_state("configure") and not client.change_state("cleanup")
    assert client.get_state() == "active"
    mark = len(filt.diagnostics)
    core.command(filt.send(), RAMP_SAMPLES + 30)           # the core stays in step
    assert "disarmed" not in filt.status_of(node, mark).message

    # Deactivate: 0 V at once (no estimate needed), then 0.0 at every estimate.
    before = len(filt.commands)
    assert client.change_state("deactivate")
    assert ros.spin_until(lambda: len(filt.commands) > before, 5.0)
    assert filt.commands[before:] == [0.0]
    for _ in range(10):
        filt.send()
    assert filt.commands[before:] == [0.0] * 11

    # Active again: the law's state kept, its sample-to-sample memory cleared, the reference and
    # the ramp starting again.
    core.law.reset_memory()
    assert client.change_state("activate")
    start = len(filt.commands)
    expected = [core.command(filt.send(), j, min((j + 1) / RAMP_SAMPLES, 1.0)) for j in range(RAMP_SAMPLES + 10)]
    assert filt.commands[start:] == pytest.approx(expected, rel=1e-9, abs=1e-12)

    # Shutdown from active: 0 V at once, then nothing (the topics are gone), finalized.
    before = len(filt.commands)
    assert client.change_state("shutdown")
    assert ros.spin_until(lambda: len(filt.commands) > before, 5.0)
    assert filt.commands[before:] == [0.0]
    assert client.get_state() == "finalized"
    assert not client.change_state("configure")
    ros.spin_for(0.3)
    filt.send(answered=False)
    ros.spin_for(0.3)
    assert filt.commands[before:] == [0.0]


def test_activated_before_any_estimate_the_law_starts_unramped(ros):
    """As in run_experiment's graph: armed before the loop runs, the first command is the law's."""
    node = _controller(ros)
    client = LifecycleClient(ros.node("lifecycle_client"), node.get_fully_qualified_name(), ros.executor)
    client.require("configure", "activate")
    filt = Filter(ros)
    assert ros.spin_until(lambda: filt.connected(node), 5.0)
    core = CoreLaw()
    expected = [core.command(filt.send(), j) for j in range(5)]
    assert filt.commands == expected
    # cleanup releases everything; configure again builds the law (and the stamp checks) afresh
    client.require("deactivate", "cleanup")
    assert client.get_state() == "unconfigured"
    assert ros.spin_until(lambda: filt.pub.get_subscription_count() == 0, 5.0)
    client.require("configure", "activate")
    assert ros.spin_until(lambda: filt.connected(node), 5.0)
    start = len(filt.commands)
    core = CoreLaw()
    expected = [core.command(filt.send(), j) for j in range(5)]
    assert filt.commands[start:] == expected


def test_executable_with_autostart_false_is_driven_from_another_process(ros, tmp_path):
    env = dict(os.environ, PYTHONPATH=str(REPO_ROOT), PYTHONUNBUFFERED="1")
    log = tmp_path / "controller.log"
    with open(log, "w") as out:
        proc = subprocess.Popen([sys.executable, "-m", "circhyd_ros.ros.controller_node", "--ros-args",
                                 "-r", f"__ns:={ros.namespace}", "-p", "autostart:=false"],
                                cwd=REPO_ROOT, env=env, stdout=out, stderr=subprocess.STDOUT)
    try:
        client = LifecycleClient(ros.probe, f"{ros.namespace}/controller", ros.executor)
        assert client.wait_for_services(20.0), log.read_text()
        assert client.get_state() == "unconfigured"
        assert not client.change_state("activate")
        by_id = ros.probe.create_client(ChangeState, f"{ros.namespace}/controller/change_state")
        request = ChangeState.Request(transition=Transition(id=Transition.TRANSITION_DEACTIVATE))
        assert not ros.wait(by_id.call_async(request)).success
        client.require("configure", "activate", "deactivate", "activate")
        assert client.get_state() == "active"
        assert client.change_state("shutdown")
        deadline = time.monotonic() + 10.0
        while proc.poll() is None and time.monotonic() < deadline:
            ros.spin_for(0.05)
        assert proc.returncode == 0, log.read_text()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    text = log.read_text()
    assert "lifecycle transition id 4 refused: not available in state 'unconfigured'" in text
    assert "Traceback" not in text
