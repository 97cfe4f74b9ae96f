"""Every parameter path through the real parameter services, plus declaration and start-up checks."""
from __future__ import annotations

import math
import re
from pathlib import Path

import pytest
from rcl_interfaces.msg import ParameterType
from rclpy.parameter import Parameter
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from circhyd_ros.core.control.afsmc import Afsmc, AfsmcParameters
from circhyd_ros.core.control.pid import Pid
from circhyd_ros.core.control.registry import LAWS
from circhyd_ros.core.params import ParameterError, PlantParameters, TimingParameters
from circhyd_ros.ros import interfaces as names
from circhyd_ros.ros.controller_node import ControllerNode
from circhyd_ros.ros.filter_node import AngleFilter
from circhyd_ros.ros.node_params import DEFAULT_JOINT_NAME, NODE_PARAMETER_GROUPS
from circhyd_ros.ros.parameters import ros_name
from circhyd_ros.ros.plant_node import PlantSimulator

DEFAULT_C1 = AfsmcParameters().c1


def _step(ros, node: ControllerNode, k: int = 0) -> None:
    """Feed the controller one joint_states sample and wait until it has processed it."""
    if not hasattr(ros, "_js_pub"):
        ros._js_pub = ros.probe.create_publisher(JointState, names.JOINT_STATES, names.LOOP_QOS)
        assert ros.spin_until(lambda: ros._js_pub.get_subscription_count() > 0)
    before = node.updates
    msg = JointState(name=[DEFAULT_JOINT_NAME], position=[0.0], velocity=[0.0], effort=[0.0])
    msg.header.stamp = names.ns_to_stamp(k * 1_000_000)
    ros._js_pub.publish(msg)
    assert ros.spin_until(lambda: node.updates > before)


@pytest.fixture
def controller(ros):
    return ros.add(ControllerNode)


def test_declared_from_specs(ros, controller):
    expected = {ros_name(prefix, spec.name): spec
                for prefix, cls in NODE_PARAMETER_GROUPS["controller"].items() for spec in cls.specs()}
    declared = set(controller.list_parameters([], 0).names)
    assert set(expected) <= declared
    c1 = controller.describe_parameter("afsmc.c1")
    assert c1.type == ParameterType.PARAMETER_DOUBLE
    assert "[1/s^2]" in c1.description
    rng = c1.floating_point_range[0]
    spec = expected["afsmc.c1"]
    assert (rng.from_value, rng.to_value) == (spec.low, spec.high)
    law = controller.describe_parameter("law")
    assert ", ".join(LAWS) in law.additional_constraints
    assert controller.describe_parameter("timing.sample_period").read_only
    assert controller.get_parameter("afsmc.c1").value == DEFAULT_C1


def test_valid_change_applies_at_next_step_and_is_logged(ros, controller, capfd):
    _step(ros, controller, 0)
    [result] = ros.set_parameters(controller, afsmc__c1=DEFAULT_C1 + 400.0)
    assert result.successful, result.reason
    assert controller.controller.params.c1 == DEFAULT_C1          # not yet: between two steps
    _step(ros, controller, 1)
    assert controller.controller.params.c1 == DEFAULT_C1 + 400.0
    assert ros.get_parameters(controller, "afsmc.c1") == [DEFAULT_C1 + 400.0]
    assert "afsmc.c1" in capfd.readouterr().err


@pytest.mark.parametrize("name, value, reason", [
    ("afsmc.c1", -1.0, "out of range"),                     # negative gain
    ("afsmc.switching_gain", math.nan, "range"),            # NaN
    ("pid.kp", 1.0e9, "out of range"),                      # above the maximum
    ("afsmc.phi_1_min", 1.0e-3, "phi_1_min"),               # phi_min > phi_max
    ("law", "lqr", "must be one of " + ", ".join(LAWS)),  # unknown law
    ("timing.sample_period", 2.0e-3, "read-only"),          # read_only
    ("afsmc.c1", True, "Wrong parameter type"),             # bool for a double
    ("reference.kind", "square", "must be one of"),
    ("plant.valve_limit", 0.0, "out of range"),
    ("reference.sines_frequencies_hz", [-5.0, 1.0e9], "sines_frequencies_hz[0] = -5.0 is below its minimum"),
    ("reference.sines_amplitudes_deg", [10.0, 1.0e300], "sines_amplitudes_deg[1] = 1e+300 is above its maximum"),
])
def test_invalid_change_rejected_with_reason_and_nothing_changes(ros, controller, name, value, reason):
    before = controller.get_parameter(name).value
    law_before = controller.law
    [result] = ros.set_parameters(controller, **{name.replace(".", "__"): value})
    assert not result.successful
    assert reason in result.reason
    assert ros.get_parameters(controller, name) == [before]
    _step(ros, controller)
    assert controller.law == law_before
    assert controller.controller.params == AfsmcParameters()


def test_a_string_with_a_nul_is_rejected(ros, controller):
    """In-process (``node.set_parameters``; the service's CDR would cut the string at the NUL): a
    joint name with a NUL could go into no message, so it is refused, not left to fail per sample."""
    [result] = controller.set_parameters([Parameter("joint_name", value="hip\x00joint")])
    assert not result.successful and "joint_name must not contain a NUL character" in result.reason
    assert controller.get_parameter("joint_name").value == DEFAULT_JOINT_NAME


def test_non_finite_rejected_with_or_without_a_range(ros, controller):
    plant = ros.add(PlantSimulator, autostart=False)
    [result] = ros.set_parameters(plant, plant__supply_pressure=math.inf)        # rclpy's range check
    assert not result.successful and "out of range" in result.reason
    [result] = ros.set_parameters(controller, reference__sines_phases=[0.0, math.nan])   # no range: ours
    assert not result.successful and "finite" in result.reason
    assert list(controller.get_parameter("reference.sines_phases").value) == [0.0, 0.0]


def test_int_for_double_is_coerced(ros, controller):
    [result] = ros.set_parameters(controller, afsmc__c1=4000)
    assert result.successful, result.reason
    assert controller.get_parameter("afsmc.c1").type_ == Parameter.Type.DOUBLE
    assert controller.get_parameter("afsmc.c1").value == 4000.0
    [result] = ros.set_parameters(controller, reference__sines_phases=[0, 1])
    assert result.successful, result.reason
    assert list(controller.get_parameter("reference.sines_phases").value) == [0.0, 1.0]


def test_double_for_int_rejected(ros):
    plant = ros.add(PlantSimulator, autostart=False)
    [result] = ros.set_parameters(plant, plant__substeps=5.5)
    assert not result.successful
    assert "Wrong parameter type" in result.reason
    assert plant.get_parameter("plant.substeps").value == PlantParameters().substeps


def test_cross_field_change_needs_the_atomic_service(ros, controller):
    low, high = 3.0e-5, 4.0e-5          # both above the default phi_1_max
    assert low > AfsmcParameters().phi_1_max
    result = ros.set_parameters_atomically(controller, {"afsmc.phi_1_min": low, "afsmc.phi_1_max": high,
                                                        "afsmc.phi_1_initial": low})
    assert result.successful, result.reason
    _step(ros, controller)
    p = controller.controller.params
    assert (p.phi_1_min, p.phi_1_max, p.phi_1_initial) == (low, high, low)


def test_atomic_rejection_changes_nothing(ros, controller):
    result = ros.set_parameters_atomically(controller, {"afsmc.c2": 50.0, "afsmc.gain_min": 1.0,
                                                        "afsmc.gain_max": 0.5})
    assert not result.successful
    assert "gain_min" in result.reason and "nothing was changed" in result.reason
    assert controller.get_parameter("afsmc.c2").value == AfsmcParameters().c2


def test_law_switch_live(ros, controller):
    _step(ros, controller, 0)
    assert isinstance(controller.controller, Afsmc)
    [result] = ros.set_parameters(controller, law="pid")
    assert result.successful
    _step(ros, controller, 1)
    assert isinstance(controller.controller, Pid)


def test_parameters_not_owned_pass_through(ros, controller):
    [result] = ros.set_parameters(controller, use_sim_time=True)
    assert result.successful, result.reason
    assert controller.get_parameter("use_sim_time").value is True


def test_overrides_coerced_and_validated_at_start(ros):
    node = ros.add(ControllerNode, parameter_overrides=[Parameter("afsmc.c1", value=3000),
                                                        Parameter("law", value="smc")])
    assert node.get_parameter("afsmc.c1").value == 3000.0
    assert node.law == "smc"


@pytest.mark.parametrize("override, message", [
    (Parameter("afsmc.c11", value=1.0), "unknown parameter(s) afsmc.c11 (did you mean afsmc.c1?)"),
    (Parameter("law", value="lqr"), "must be one of"),
    (Parameter("afsmc.c1", value=-1.0), "below its minimum"),
    (Parameter("filter.bandwidth_hz", value=40.0), "unknown parameter"),   # belongs to angle_filter
])
def test_bad_overrides_fail_start_up_with_reason(ros, override, message):
    with pytest.raises(ParameterError, match="node controller") as err:
        ros.add(ControllerNode, parameter_overrides=[override])
    assert message in str(err.value)


def test_params_file(ros, tmp_path):
    path = tmp_path / "params.yaml"
    path.write_text("/**/angle_filter:\n  ros__parameters:\n    filter:\n      bandwidth_hz: 25\n"
                    "    timing:\n      computation_delay: 0.0001\n")
    node = ros.add(AngleFilter, cli_args=["--ros-args", "--params-file", str(path)])
    assert node.get_parameter("filter.bandwidth_hz").value == 25.0
    bad = tmp_path / "bad.yaml"
    bad.write_text("/**/angle_filter:\n  ros__parameters:\n    filter:\n      bandwith_hz: 25.0\n")
    with pytest.raises(ParameterError, match="filter.bandwith_hz"):
        ros.add(AngleFilter, cli_args=["--ros-args", "--params-file", str(bad)])


def test_plant_changes_apply_between_samples(ros):
    """A change lands between two samples, all of it at once: the next sample integrates with every
    new value (valve limit and computation delay together), none of the old."""
    plant = ros.add(PlantSimulator, autostart=False,
                    parameter_overrides=[Parameter("lockstep", value=True)])
    plant.start()
    steps = []
    step = plant._plant.step

    def spy(command, delay):
        steps.append((plant._plant.params.valve_limit, delay))
        return step(command, delay)
    plant._plant.step = spy
    results = ros.set_parameters(plant, plant__valve_limit=5.0, timing__computation_delay=1.0e-4,
                                 lockstep=False)
    assert [r.successful for r in results] == [True, True, False]
    assert "read-only" in results[2].reason
    assert plant._plant.params.valve_limit == PlantParameters().valve_limit      # not yet: mid-sample
    assert plant._timing.computation_delay == TimingParameters().computation_delay
    plant._on_command(serialize_message(Float64(data=7.0)))      # the answer to sample 0
    assert steps == [(5.0, 1.0e-4)]
    assert plant._state.applied_command == 5.0                   # clamped to the new limit
    assert plant.stats.clamped == 1
    assert plant.lockstep


@pytest.mark.parametrize("name", ["defaults.yaml", "paper_gains.yaml", "case2_payload.yaml"])
def test_the_shipped_parameter_files_load_into_namespaced_nodes(ros, name):
    """``--params-file config/<name>`` gives a node in a namespace every value of the file (rcl
    would take a bare ``plant_sim:`` key for ``/plant_sim`` only and ignore it here, silently)."""
    from circhyd_ros.core.config_files import read_parameter_file

    path = Path(__file__).resolve().parents[2] / "config" / name
    nodes = {"plant_sim": PlantSimulator, "angle_filter": AngleFilter, "controller": ControllerNode}
    for key, values in read_parameter_file(path).items():
        node_name = key.rsplit("/", 1)[-1]
        node = ros.add(nodes[node_name], namespace=ros.namespace + "/left_hip",
                       cli_args=["--ros-args", "--params-file", str(path)], **(
                           {"autostart": False} if node_name == "plant_sim" else {}))
        got = {n: node.get_parameter(n).value for n in values}
        assert got == {n: (float(v) if isinstance(got[n], float) else v) for n, v in values.items()}, key


def test_no_private_rclpy_attribute_is_read():
    """Overrides and declared names come through rclpy's public API (list_parameters, get_parameters)."""
    package = Path(__file__).resolve().parents[2] / "circhyd_ros"
    private = re.compile(r"\._(parameter_overrides|parameters|descriptors)\b")
    hits = [f"{p.relative_to(package)}:{n}" for p in package.rglob("*.py")
            for n, line in enumerate(p.read_text().splitlines(), 1) if private.search(line)]
    assert not hits, hits
