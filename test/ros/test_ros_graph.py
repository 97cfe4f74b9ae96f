"""The graph: lock-step equivalence with the pure core, topics and stamps, reset, namespaces, robustness."""
from __future__ import annotations

import dataclasses
import math
import time

import numpy as np
import pytest
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray
from std_srvs.srv import Trigger

from circhyd_ros.core.closed_loop import SERIES, ExperimentConfig, default_controller_parameters, simulate
from circhyd_ros.core.control.smc import SmcParameters
from circhyd_ros.core.params import FilterParameters, ReferenceParameters
from circhyd_ros.ros import interfaces as names
from circhyd_ros.ros import plant_node
from circhyd_ros.ros.controller_node import ControllerNode
from circhyd_ros.ros.filter_node import AngleFilter
from circhyd_ros.ros.graph import run_graph
from circhyd_ros.ros.node_params import DEFAULT_JOINT_NAME
from circhyd_ros.ros.plant_node import PlantSimulator

LOCKSTEP = [Parameter("lockstep", value=True)]
SIM_TIME = [Parameter("use_sim_time", value=True)]


@pytest.mark.parametrize("law, duration", [("afsmc", 1.5), ("pid", 0.5)])
def test_lockstep_reproduces_the_pure_core(law, duration):
    config = ExperimentConfig(law=law, duration=duration)
    core = simulate(config)
    graph = run_graph(config)
    for name in SERIES:
        np.testing.assert_allclose(graph[name], core[name], rtol=1e-12, atol=1e-15, err_msg=name, equal_nan=True)
    assert graph.metrics == core.metrics


def test_lockstep_recording_holds_every_published_message(tmp_path):
    """run_graph(record_dir=...) records every sample of every loop topic, equal to the run."""
    from rclpy.serialization import deserialize_message
    from std_msgs.msg import Float64

    from circhyd_ros.bag import BagReader

    config = ExperimentConfig(duration=0.6)
    graph = run_graph(config, record_dir=tmp_path, compression="zstd")
    rec = graph.metrics["recording"]
    assert rec["complete"] and rec["dropped"] == 0
    counts = BagReader(tmp_path / "run.mcap").message_counts()
    assert counts == rec["counts"]
    loop = [t for t in counts if not t.endswith(("/diagnostics", "/parameter_events")) or "controller" in t]
    assert len(loop) == 7                                   # six loop topics and /clock
    for topic in loop:
        assert counts[topic] == (60 if topic == "/clock" else 600), topic     # /clock: clock_period 10 ms
    command_topic = next(t for t in counts if t.endswith("/valve_command"))
    recorded = [deserialize_message(m.data, Float64).data
                for m in BagReader(tmp_path / "run.mcap").messages([command_topic])]
    np.testing.assert_array_equal(recorded, graph["command"])
    core = simulate(config)
    assert {k: v for k, v in graph.metrics.items() if k != "recording"} == core.metrics


def test_lockstep_recording_waits_for_a_slow_disk_instead_of_dropping(tmp_path, monkeypatch):
    """Lock-step outruns a slow file (simulated time): the graph waits for the writer, drops nothing."""
    import time

    from circhyd_ros.bag import writer as bag_writer
    from circhyd_ros.ros import graph as graph_module

    write = bag_writer.McapBagWriter.write

    def slow_write(self, *args, **kwargs):
        time.sleep(2.0e-4)                  # 0.2 ms a message, GIL released: a slow disk
        return write(self, *args, **kwargs)

    init = bag_writer.ThreadedBagWriter.__init__
    monkeypatch.setattr(bag_writer.McapBagWriter, "write", slow_write)
    monkeypatch.setattr(bag_writer.ThreadedBagWriter, "__init__",
                        lambda self, path, **kw: init(self, path, **{**kw, "queue_size": 3000}))
    monkeypatch.setattr(graph_module, "RECORD_BACKLOG", 1000)
    config = ExperimentConfig(duration=1.5, law="pid")      # ~10,500 messages, ~2 s of writing
    result = run_graph(config, record_dir=tmp_path, namespace="/slow_disk")
    rec = result.metrics["recording"]
    assert rec["dropped"] == 0 and rec["complete"]
    loop = {t: n for t, n in rec["counts"].items() if t.startswith("/slow_disk/")}
    assert len(loop) == 6 and set(loop.values()) == {1500} and rec["counts"]["/clock"] == 150, rec["counts"]
    # and the pauses changed nothing: no lock-step timeout, the pure core's numbers
    assert {k: v for k, v in result.metrics.items() if k != "recording"} == simulate(config).metrics


def test_lockstep_with_other_groups():
    smc = SmcParameters()
    controllers = {**default_controller_parameters(), "smc": dataclasses.replace(smc, c2=0.8 * smc.c2)}
    config = ExperimentConfig(law="smc", duration=0.4, controllers=controllers,
                              filter=FilterParameters(method="levant"),
                              reference=ReferenceParameters(kind="step", step_start=0.1, step_duration=0.2))
    config = dataclasses.replace(config, plant=dataclasses.replace(config.plant, valve_limit=2.0,
                                                                   payload_mass_kg=10.0))
    core = simulate(config)
    graph = run_graph(config)
    np.testing.assert_allclose(graph["command"], core["command"], rtol=1e-12, atol=1e-15)
    assert graph.metrics == core.metrics


def test_realtime_graph_runs():
    config = ExperimentConfig(duration=0.5)
    result = run_graph(config, realtime=True)
    stats = result.metrics["ros_graph"]
    # A loaded machine may be late now and then, or stall past a tick: its sample is then skipped.
    assert stats["samples"] + stats["skipped"] == 500 and stats["answers"] >= 450 and stats["lost"] == 0
    command = result["command"]
    assert np.count_nonzero(np.isnan(command)) == stats["skipped"] == result.metrics["samples_missing"]
    assert np.isfinite(command[~np.isnan(result["angle"])]).all()
    # Same loop, only the command timing differs (measured arrival instead of the fixed delay).
    assert result.metrics["rms_error_deg"] <= 2.0 * simulate(config).metrics["rms_error_deg"] + 0.5


def _lockstep_graph(ros, **plant_kwargs):
    plant = ros.add(PlantSimulator, parameter_overrides=LOCKSTEP, autostart=False, **plant_kwargs)
    filt = ros.add(AngleFilter, parameter_overrides=SIM_TIME)
    ctrl = ros.add(ControllerNode, parameter_overrides=SIM_TIME)
    return plant, filt, ctrl


def test_topics_and_stamps(ros):
    plant, _, ctrl = _lockstep_graph(ros, max_samples=20)
    seen: dict[str, list] = {t: [] for t in ("measured", "estimate", "command", "reference", "diag", "truth")}
    p = ros.probe
    qos = names.LOOP_QOS
    subs = [p.create_subscription(JointState, names.MEASURED_JOINT_STATES, seen["measured"].append, qos),
            p.create_subscription(JointState, names.JOINT_STATES, seen["estimate"].append, qos),
            p.create_subscription(Float64, names.VALVE_COMMAND, seen["command"].append, qos),
            p.create_subscription(JointState, names.REFERENCE, seen["reference"].append, qos),
            p.create_subscription(Float64MultiArray, names.CONTROLLER_DIAGNOSTICS, seen["diag"].append, qos),
            p.create_subscription(Float64MultiArray, names.GROUND_TRUTH, seen["truth"].append, qos)]
    # Both ends: the readers see the writers, and the writers of the topics published only when
    # read have had their matched events.
    assert ros.spin_until(lambda: plant.connected() and all(s.get_publisher_count() for s in subs)
                          and plant.truth_readers.count and ctrl.reference_readers.count
                          and ctrl.diagnostic_readers.count)
    plant.start()
    assert ros.spin_until(lambda: all(len(v) >= 20 for v in seen.values()))
    stamps = [names.stamp_to_ns(m.header.stamp) for m in seen["measured"]]
    assert stamps == [k * 1_000_000 for k in range(20)]                       # sample time, from 0
    for topic in ("estimate", "reference"):
        assert [names.stamp_to_ns(m.header.stamp) for m in seen[topic]] == stamps
        assert all(list(m.name) == [DEFAULT_JOINT_NAME] for m in seen[topic])
    est = seen["estimate"][5]
    assert len(est.position) == len(est.velocity) == len(est.effort) == 1   # x3 in effort
    diag = [names.decode_labelled(m) for m in seen["diag"]]
    assert list(diag[0]) == list(names.DIAGNOSTIC_FIELDS)
    assert [d["stamp_sec"] * 1e9 + d["stamp_nanosec"] for d in diag] == stamps
    assert [d["command"] for d in diag] == [m.data for m in seen["command"]]
    truth = [names.decode_labelled(m) for m in seen["truth"]]
    assert list(truth[0]) == list(names.GROUND_TRUTH_FIELDS)
    assert [t["measured_angle"] for t in truth] == [m.position[0] for m in seen["measured"]]
    limit = ctrl.get_parameter("plant.valve_limit").value
    assert all(math.isfinite(m.data) and abs(m.data) <= limit for m in seen["command"])
    assert plant.stats.timeouts == 0 and plant.finished


def test_reset_service(ros):
    plant, _, ctrl = _lockstep_graph(ros, max_samples=300)
    client = ros.probe.create_client(Trigger, names.RESET_SERVICE)
    assert ros.spin_until(lambda: plant.connected() and client.service_is_ready())
    plant.start()
    assert ros.spin_until(lambda: plant.finished, 10.0)
    initial = ctrl.controller.params
    assert ctrl.controller.phi_hat != [initial.phi_1_initial, initial.phi_2_initial, initial.phi_3_initial]
    response = ros.wait(client.call_async(Trigger.Request()))
    assert response.success and "afsmc" in response.message
    assert ctrl.controller.phi_hat == [initial.phi_1_initial, initial.phi_2_initial, initial.phi_3_initial]


def test_namespace_remap_moves_the_whole_graph(ros):
    args = ["--ros-args", "-r", "__ns:=/left_hip"]
    plant = ros.add(PlantSimulator, namespace=None, cli_args=args)
    ros.add(AngleFilter, namespace=None, cli_args=args)
    ctrl = ros.add(ControllerNode, namespace=None, cli_args=args)
    assert plant.get_fully_qualified_name() == "/left_hip/plant_sim"
    assert ros.spin_until(lambda: ctrl.updates >= 20)
    topics = dict(plant.get_topic_names_and_types())
    for topic in ("measured_joint_states", "joint_states", "valve_command", "reference",
                  "controller/diagnostics", "plant/ground_truth"):
        assert f"/left_hip/{topic}" in topics, topic
    services = dict(plant.get_service_names_and_types())
    assert "/left_hip/controller/reset" in services
    assert "/left_hip/controller/set_parameters" in services


def test_malformed_messages_are_dropped_and_counted(ros):
    filt = ros.add(AngleFilter)
    ctrl = ros.add(ControllerNode)
    plant = ros.add(PlantSimulator, parameter_overrides=LOCKSTEP, autostart=False)
    p = ros.probe
    measured = p.create_publisher(JointState, names.MEASURED_JOINT_STATES, names.LOOP_QOS)
    states = p.create_publisher(JointState, names.JOINT_STATES, names.LOOP_QOS)
    command = p.create_publisher(Float64, names.VALVE_COMMAND, names.LOOP_QOS)
    assert ros.spin_until(lambda: measured.get_subscription_count() and states.get_subscription_count() >= 1
                          and command.get_subscription_count())
    for msg in (JointState(name=["other_joint"], position=[0.1]), JointState(name=[DEFAULT_JOINT_NAME]),
                JointState(name=[DEFAULT_JOINT_NAME], position=[math.nan])):
        measured.publish(msg)
    for msg in (JointState(name=[DEFAULT_JOINT_NAME], position=[0.1], velocity=[0.0]),
                JointState(name=[DEFAULT_JOINT_NAME], position=[0.1], velocity=[math.inf], effort=[0.0])):
        states.publish(msg)
    assert ros.spin_until(lambda: filt.dropped == 3 and ctrl.dropped == 2)
    assert filt.updates == 0 and ctrl.updates == 0
    plant.start()
    command.publish(Float64(data=math.nan))
    assert ros.spin_until(lambda: plant.stats.rejected == 1)
    assert plant.sample_index == 1 and plant._command == 0.0    # held the last valid command


def test_lockstep_plant_ignores_use_sim_time_for_its_own_timers(ros):
    """A params file giving every node use_sim_time must not freeze the plant (it is the clock)."""
    plant = ros.add(PlantSimulator, max_samples=50,
                    parameter_overrides=LOCKSTEP + SIM_TIME)     # autostart: starts once connected
    ros.add(AngleFilter, parameter_overrides=SIM_TIME)
    ros.add(ControllerNode, parameter_overrides=SIM_TIME)
    assert ros.spin_until(lambda: plant.finished, 10.0)
    assert plant.stats.answers == 50 and plant.stats.timeouts == 0


def _plant_filter_and_a_mute_controller(ros):
    """A lock-step plant (autostart) and a filter, and a valve_command writer that reads no
    joint_states: the plant's own links are up, the filter -> controller link is not."""
    plant = ros.add(PlantSimulator, max_samples=50, parameter_overrides=LOCKSTEP)
    ros.add(AngleFilter, parameter_overrides=SIM_TIME)
    ros.probe.create_publisher(Float64, names.VALVE_COMMAND, names.LOOP_QOS)
    assert ros.spin_until(plant.connected, 10.0)
    return plant


def test_lockstep_autostart_waits_for_the_filter_to_controller_link(ros, monkeypatch):
    """Not only for a valve_command writer: else sample 0 can reach the filter before the
    controller reads joint_states, and wait lockstep_timeout for its answer."""
    monkeypatch.setattr(plant_node, "CHAIN_WAIT", 60.0)     # so that the test cannot pass on the fallback
    plant = _plant_filter_and_a_mute_controller(ros)
    ros.spin_for(0.5)
    assert not plant.started and not plant.loop_visible()
    ros.add(ControllerNode, parameter_overrides=SIM_TIME)
    assert ros.spin_until(lambda: plant.finished, 10.0)
    assert plant.loop_visible()
    assert plant.stats.answers == 50 and plant.stats.timeouts == 0


def _truth_probe(ros, plant) -> dict[int, float]:
    """The plant's true angle by sample index, filled by a probe matched to plant/ground_truth."""
    angles: dict[int, float] = {}

    def on_truth(msg) -> None:
        d = names.decode_labelled(msg)
        angles[round((int(d["stamp_sec"]) * 1_000_000_000 + int(d["stamp_nanosec"])) / 1e6)] = d["angle"]
    ros.probe.create_subscription(Float64MultiArray, names.GROUND_TRUTH, on_truth, names.LOOP_QOS)
    assert ros.spin_until(lambda: plant._truth_pub.get_subscription_count() > 0, 10.0)
    return angles


def _assert_reproduces_the_pure_core(angles: dict[int, float], samples: int) -> None:
    core = simulate(ExperimentConfig(duration=samples * 1e-3))
    assert sorted(angles) == list(range(samples))
    np.testing.assert_allclose([angles[k] for k in range(samples)], core["angle"], rtol=1e-12, atol=1e-15)


def test_lockstep_resends_sample_0_until_the_loop_answers_instead_of_timing_out(ros):
    """Between processes the filter and the controller can match seconds after the plant saw
    both: sample 0 goes out again (the filter answers it again) and the run still starts at 0."""
    plant = ros.add(PlantSimulator, max_samples=50, autostart=False,
                    parameter_overrides=LOCKSTEP + [Parameter("lockstep_timeout", value=0.2)])
    ros.add(AngleFilter, parameter_overrides=SIM_TIME)
    ros.probe.create_publisher(Float64, names.VALVE_COMMAND, names.LOOP_QOS)     # no reader of joint_states
    estimates: list[JointState] = []
    ros.probe.create_subscription(JointState, names.JOINT_STATES, estimates.append, names.LOOP_QOS)
    angles = _truth_probe(ros, plant)
    assert ros.spin_until(lambda: plant.connected(), 10.0)
    plant.start()
    ros.spin_for(0.9)                                          # well beyond lockstep_timeout
    assert plant.stats.timeouts == 0 and plant.sample_index == 0
    assert plant.health.events["start_resends"] >= 2 and len(estimates) >= 3
    assert {names.stamp_to_ns(m.header.stamp) for m in estimates} == {0}
    assert len({(m.position[0], m.velocity[0], m.effort[0]) for m in estimates}) == 1   # the same answer
    ros.add(ControllerNode, parameter_overrides=SIM_TIME)       # the late joiner
    assert ros.spin_until(lambda: plant.finished, 10.0)
    ros.spin_for(0.3)                                          # an answer to a stray copy would come by now
    assert plant.stats.answers == 50 and plant.stats.timeouts == 0 and plant.stats.extra == 0
    _assert_reproduces_the_pure_core(angles, 50)


@pytest.mark.parametrize("first_answer", ["lost", "late"])
def test_lockstep_start_survives_a_lost_or_late_first_answer(ros, first_answer):
    """The controller's answer to sample 0 never reaches the plant, or only 0.1 s after the answer to
    the re-sent sample 0: the re-sent sample 0 gets the same estimate and the same command again
    (from their caches); the late original is not taken as an answer to a later sample (the run
    is long enough to be still going 0.1 s on); the run is the pure core's."""
    samples = 2000
    plant = ros.add(PlantSimulator, max_samples=samples, autostart=False, parameter_overrides=LOCKSTEP)
    filt = ros.add(AngleFilter, parameter_overrides=SIM_TIME)
    ctrl = ros.add(ControllerNode, parameter_overrides=SIM_TIME)
    publish, held = ctrl._command_pub.publish, []

    answered_ns: list[int] = []

    def deliver_late() -> None:
        # 0.1 s after the plant took the answer to its re-sent sample 0: within its 0.25 s wait
        if not answered_ns and plant.stats.answers >= 1:
            answered_ns.append(time.monotonic_ns())
        if answered_ns and time.monotonic_ns() - answered_ns[0] >= 100_000_000:
            late.cancel()
            publish(held[0])

    def first_held(data) -> None:
        if held:
            publish(data)
            return
        held.append(data)                   # the first answer: lost, or sent late
    late = ros.probe.create_timer(0.01, deliver_late) if first_answer == "late" else None
    ctrl._command_pub.publish = first_held
    angles = _truth_probe(ros, plant)
    assert ros.spin_until(lambda: plant.connected() and ctrl.connected() and filt.subscribers() >= 1, 10.0)
    plant.start()
    assert ros.spin_until(lambda: plant.finished, 10.0)
    ros.spin_for(0.3)
    assert held and plant.health.events["start_resends"] >= 1 and plant.stats.timeouts == 0
    assert filt.health.events["resends_answered"] >= 1 and ctrl.health.events["resends_answered"] >= 1
    assert ctrl.health.rejected.get("stamp_repeated", 0) == 0
    assert plant.stats.answers == samples and plant.stats.extra == (1 if first_answer == "late" else 0)
    _assert_reproduces_the_pure_core(angles, samples)


def test_lockstep_autostart_starts_without_the_link_after_chain_wait(ros, monkeypatch):
    """A joint_states remapped where the plant cannot see it must not keep the loop from starting."""
    monkeypatch.setattr(plant_node, "CHAIN_WAIT", 0.4)
    plant = _plant_filter_and_a_mute_controller(ros)
    connected_at = time.monotonic()
    assert ros.spin_until(lambda: plant.started, 5.0)
    assert time.monotonic() - connected_at >= 0.3        # waited (from its first check after connecting)
    assert not plant.loop_visible()


def _lockstep_graph_with_clock_probe(ros, plant_params: list[Parameter], max_samples: int):
    """A lock-step graph, connected, not started, and the list the probe fills with /clock times (ns)."""
    from rclpy.time import Time
    from rosgraph_msgs.msg import Clock

    plant = ros.add(PlantSimulator, autostart=False, max_samples=max_samples,
                    parameter_overrides=LOCKSTEP + plant_params)
    ros.add(AngleFilter, parameter_overrides=SIM_TIME)
    ctrl = ros.add(ControllerNode, parameter_overrides=SIM_TIME)
    got: list[int] = []
    sub = ros.probe.create_subscription(Clock, names.CLOCK, lambda m: got.append(Time.from_msg(m.clock).nanoseconds),
                                        names.CLOCK_QOS)
    assert ros.spin_until(lambda: plant.connected() and sub.get_publisher_count() > 0, 10.0)
    return plant, ctrl, got


@pytest.mark.parametrize("clock_period, every", [(None, 10), (0.001, 1), (0.003, 3), (0.0, 1)])
def test_lockstep_clock_goes_out_every_clock_period(ros, clock_period, every):
    params = [Parameter("clock_period", value=clock_period)] if clock_period is not None else []
    plant, ctrl, got = _lockstep_graph_with_clock_probe(ros, params, max_samples=50)
    plant.start()
    assert ros.spin_until(lambda: plant.finished and len(got) == len(range(0, 50, every)), 10.0)
    assert got == [k * 1_000_000 for k in range(0, 50, every)]
    assert ctrl.get_clock().now().nanoseconds == got[-1]          # the nodes' sim time follows it


def test_lockstep_clock_period_changes_live(ros):
    plant, _, got = _lockstep_graph_with_clock_probe(ros, [], max_samples=100_000)
    plant.start()
    assert ros.spin_until(lambda: len(got) >= 20, 10.0)
    [result] = ros.set_parameters(plant, clock_period=0.002)
    assert result.successful
    changed_at = len(got)
    assert ros.spin_until(lambda: len(got) >= changed_at + 20, 10.0)
    steps = np.diff(got) // 1_000_000
    assert set(steps[:19]) == {10} and set(steps[-10:]) == {2}       # 10 ms, then every other sample
    assert set(steps) <= {2, 4, 6, 8, 10} and list(steps) == sorted(steps, reverse=True)   # one switch
    [rejected] = ros.set_parameters(plant, clock_period=-0.001)
    assert not rejected.successful and plant._local.clock_period == 0.002


def test_progress_is_reported():
    # Progress is looked at between 0.05 s spin slices and reported per simulated second: 6 s
    # leave at least one report before the end below 20,000 steps/s (about 5,000 here).
    fractions = []
    run_graph(ExperimentConfig(duration=6.0, law="pid"), progress=fractions.append)
    assert fractions[-1] == 1.0 and fractions == sorted(fractions) and len(fractions) >= 2
