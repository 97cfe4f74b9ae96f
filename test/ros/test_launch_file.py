"""launch/hip.launch.py, loaded against test/launch_stub.py (``ros2 launch`` is not installable here).

It declares the documented arguments, starts only executables setup.py installs, and every node
it starts accepts the parameters it is given: the real node classes are built (private
Context) with the resolved parameter file and parameters, as ``ros2 launch`` would start them,
so a misspelt parameter, a wrong type or an invalid value fails here.
"""
from __future__ import annotations

from pathlib import Path

import pytest
import rclpy
from rclpy.context import Context
from rclpy.parameter import Parameter

from circhyd_ros.core.params import ParameterError
from circhyd_ros.ros.controller_node import ControllerNode
from circhyd_ros.ros.filter_node import AngleFilter
from circhyd_ros.ros.plant_node import PlantSimulator
from circhyd_ros.ros.recorder_node import RecorderNode
from test.launch_stub import DeclareLaunchArgument, load_launch_description, resolve
from test.test_package_build import console_scripts

REPO_ROOT = Path(__file__).resolve().parents[2]
LAUNCH_FILE = REPO_ROOT / "launch" / "hip.launch.py"
#: Share directory of the package as FindPackageShare finds it: the repository's config/ is
#: installed as share/circhyd_ros/config (test_package_build checks that).
SHARE = {"circhyd_ros": REPO_ROOT}
ARGUMENTS = {"namespace", "params_file", "lockstep", "record", "record_path", "autostart"}
NODE_CLASSES = {"plant_sim": PlantSimulator, "angle_filter": AngleFilter, "controller": ControllerNode,
                "recorder": RecorderNode}


@pytest.fixture(scope="module")
def description():
    return load_launch_description(LAUNCH_FILE)


def started(description, **arguments):
    return {n.executable: n for n in resolve(description, arguments, SHARE)}


def test_declares_the_documented_arguments(description):
    declared = {e.name: e for e in description.entities if isinstance(e, DeclareLaunchArgument)}
    assert set(declared) == ARGUMENTS
    assert all(e.description for e in declared.values())
    for name in ARGUMENTS:
        assert name in LAUNCH_FILE.read_text().split('"""')[1], f"launch file docstring omits {name}"


def test_starts_only_installed_executables_of_this_package(description):
    scripts = console_scripts()
    everything = started(description, record="true")
    assert set(everything) == set(NODE_CLASSES)
    for node in everything.values():
        assert node.package == "circhyd_ros" and node.executable in scripts, node
        assert scripts[node.executable].split(":")[0] == NODE_CLASSES[node.executable].__module__


def test_defaults_start_the_real_time_loop_without_recorder(description):
    nodes = started(description)
    assert set(nodes) == {"plant_sim", "angle_filter", "controller"}
    assert nodes["plant_sim"].parameters == {"lockstep": False}
    assert nodes["angle_filter"].parameters == {"use_sim_time": False}
    assert nodes["controller"].parameters == {"use_sim_time": False, "autostart": True}
    assert [n for n, node in nodes.items() if node.lifecycle] == ["controller"]
    for node in nodes.values():
        assert node.namespace == "" and node.parameter_files == [REPO_ROOT / "config" / "defaults.yaml"]


def test_lockstep_puts_the_others_on_sim_time_and_the_recorder_on_the_ros_clock(description, tmp_path):
    nodes = started(description, lockstep="true", record="true", namespace="/left_hip",
                    record_path=str(tmp_path / "left.mcap"))
    assert nodes["plant_sim"].parameters["lockstep"] is True
    assert all(nodes[n].parameters["use_sim_time"] is True for n in ("angle_filter", "controller", "recorder"))
    assert nodes["recorder"].parameters == {"path": str(tmp_path / "left.mcap"), "namespace": "/left_hip",
                                            "use_sim_time": True, "clock": "ros", "arm": "controller"}
    assert {n.namespace for n in nodes.values()} == {"/left_hip"}
    with pytest.raises(ValueError, match="lockstep"):
        started(description, lockstep="yes")


def _build(node, context: Context):
    """The node class of ``node`` built as ros2 launch would start it (params file, then dicts)."""
    cls = NODE_CLASSES[node.executable]
    cli_args = ["--ros-args"] + [a for f in node.parameter_files for a in ("--params-file", str(f))]
    overrides = [Parameter(name, value=value) for name, value in node.parameters.items()]
    return cls(node_name=node.name, namespace=node.namespace or None, context=context, cli_args=cli_args,
               parameter_overrides=overrides)


@pytest.mark.parametrize("arguments", [
    {},
    {"lockstep": "true", "record": "true", "namespace": "/right_hip", "params_file": "config/paper_gains.yaml"},
], ids=["defaults", "lockstep-recorded"])
def test_every_started_node_accepts_its_parameters(description, tmp_path, arguments):
    arguments = dict(arguments)
    if "params_file" in arguments:
        arguments["params_file"] = str(REPO_ROOT / arguments["params_file"])
    arguments["record_path"] = str(tmp_path / "run.mcap")
    context = Context()
    rclpy.init(context=context, args=[])
    built = []
    try:
        for node in started(description, **arguments).values():
            try:
                ros_node = _build(node, context)
            except ParameterError as exc:
                pytest.fail(f"{node.executable} refuses the launch file's parameters: {exc}")
            built.append(ros_node)
            for name, value in node.parameters.items():
                assert ros_node.has_parameter(name), f"{node.executable} has no parameter {name}"
                assert ros_node.get_parameter(name).value == value, (node.executable, name)
            assert ros_node.get_namespace() == (node.namespace or "/")
    finally:
        for ros_node in reversed(built):
            if isinstance(ros_node, RecorderNode):
                ros_node.recorder.close()
            ros_node.destroy_node()
        context.try_shutdown()


@pytest.mark.parametrize("autostart", ["true", "false"])
def test_the_controller_is_a_lifecycle_node_that_autostarts_unless_told(description, autostart):
    node = started(description, autostart=autostart)["controller"]
    assert node.lifecycle and node.parameters["autostart"] is (autostart == "true")
    context = Context()
    rclpy.init(context=context, args=[])
    try:
        controller = _build(node, context)
        try:
            assert controller.active is (autostart == "true")              # configured and activated
            assert (controller.health is None) is (autostart == "false")    # unconfigured: no topics yet
        finally:
            controller.destroy_node()
    finally:
        context.try_shutdown()
    with pytest.raises(ValueError, match="autostart"):
        started(description, autostart="yes")


@pytest.mark.parametrize("autostart", ["true", "false"])
def test_recorded_the_recorder_arms_the_controller_unless_autostart_is_off(description, autostart):
    nodes = started(description, record="true", autostart=autostart)
    assert nodes["controller"].parameters["autostart"] is False
    assert nodes["recorder"].parameters["arm"] == ("controller" if autostart == "true" else "")
    assert started(description, record="false")["controller"].parameters["autostart"] is True
