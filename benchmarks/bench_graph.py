#!/usr/bin/env python3
"""Timing of the ROS graph (plant_sim, angle_filter, controller) on this machine: prints, never asserts.

For each executor (EventsExecutor, SingleThreadedExecutor):

* idle, one process: CPU of the three nodes connected with no sample flowing (their timers and
  the middleware);
* the timing floor: period jitter p99 of a 1 kHz loop with no work (``bench_wakeup.py``'s
  ``time.sleep`` loop and bare rclpy timer), measured next to the graph because it drifts;
* the bare graph (``bench_wakeup.BareGraph``): the graph's three nodes, topics and QoS with no
  work in them, in real time (the same figures as the real graph's) and in lock-step: what the
  executor, DDS and three Python callbacks cost on this machine now, i.e. the issue's bare
  prototype re-measured; the real graph's excess over it is the cost of its own code;
* real time, one process, ``--seconds`` s: commands answered before the next tick, tick period
  jitter p50/p99, measurement->command latency p50/p99 (measured by the plant), lost messages,
  CPU of one core;
* real time, three processes (the plant here, filter and controller as child processes with
  the same executor kind): latency p99, in time, lost, CPU of the three;
* lock-step, one process: simulated steps per second of the three nodes alone (with the plant's
  default ``clock_period`` and with ``/clock`` at every sample) and of ``run_graph`` (with its
  recorder; over the whole call and steady), after the bare graph's.

``--realtime-priority N`` runs the real-time nodes with their ``realtime_priority`` parameter
(SCHED_FIFO; needs the privilege, else each node warns and runs normally); ``--hogs N`` keeps N
busy processes running during the real-time sections (a loaded machine; their CPU is not counted).

``--repeat N`` runs each section N times, alternating, and prints the median and range of every
figure (this VM's timing drifts by tens of percent within minutes, so one run proves
little).

Run: ``AMENT_PREFIX_PATH=$VIRTUAL_ENV python benchmarks/bench_graph.py --seconds 60``.  Set
ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST (done here if unset) and a ROS_DOMAIN_ID of your own.
"""
from __future__ import annotations

import argparse
import contextlib
import math
import os
import resource
import signal
import statistics
import subprocess
import sys
import time
import uuid
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
REPO_ROOT = Path(__file__).resolve().parents[1]
if str(REPO_ROOT) not in sys.path:
    sys.path.insert(0, str(REPO_ROOT))

import numpy as np  # noqa: E402
import rclpy  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402

from circhyd_ros.core.closed_loop import ExperimentConfig  # noqa: E402
from circhyd_ros.core.params import TimingParameters  # noqa: E402
from circhyd_ros.ros.node_params import PlantNodeParameters  # noqa: E402
from circhyd_ros.ros import interfaces as names  # noqa: E402
from circhyd_ros.ros.controller_node import ControllerNode  # noqa: E402
from circhyd_ros.ros.filter_node import AngleFilter  # noqa: E402
from circhyd_ros.ros.graph import run_graph  # noqa: E402
from circhyd_ros.ros.plant_node import PlantSimulator  # noqa: E402
from circhyd_ros.ros.runtime import (make_executor, normal_scheduling, run_node, spin_for,  # noqa: E402
                                     spin_until, use_realtime_priority)

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_wakeup import BareGraph, answer_figures, bare_graph, bare_timer_jitter_us, busy_processes, sleep_loop_jitter_us  # noqa: E402

EXECUTOR_NAMES = {"events": "EventsExecutor", "single": "SingleThreadedExecutor"}
CHILDREN = {"filter": AngleFilter, "controller": ControllerNode}
BARE_CHILDREN = {"bare_relay": "relay", "bare_answerer": "answerer"}
_CLK_TCK = os.sysconf("SC_CLK_TCK")


def _cpu_self() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def _cpu_pid(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / _CLK_TCK


def _window(seconds: float) -> int:
    """Statistics samples to keep for a run of ``seconds`` (with margin)."""
    return int(1.1 * seconds / TimingParameters().sample_period) + 10


def _namespace() -> str:
    return f"/bench_{uuid.uuid4().hex[:8]}"


def _commands_sent(controller: ControllerNode) -> int:
    """valve_command messages the controller published: answers and watchdog nulls."""
    return controller.updates + controller.health.events["null_commands"]


class TimedPlant(PlantSimulator):
    """plant_sim that also keeps the instant of every sample's publication and of every command's
    arrival, for :func:`bench_wakeup.answer_figures` (the bare graph keeps the same); otherwise the
    same node."""

    def __init__(self, **kwargs):
        self.published_ns: list[int] = []
        self.arrived_ns: list[int] = []
        super().__init__(**kwargs)
        publish = self.step.publish

        def timed_publish() -> None:
            before = self.stats.samples
            publish()
            if self.stats.samples != before:
                self.published_ns.append(self.step.published_ns)
        self.step.publish = timed_publish

    def _on_command(self, data: bytes) -> None:
        if self.started:
            self.arrived_ns.append(time.monotonic_ns())
        super()._on_command(data)


#: The figures of a real-time run, as (key, label, unit, format) in the order printed.
FIGURES = (("in_time", "in time, n-th answer to n-th sample", "%", "{:.3f}"),
           ("plant_in_time", "in time, as the plant counts", "%", "{:.3f}"),
           ("jitter_p50", "period jitter p50", "us", "{:.1f}"), ("jitter_p99", "period jitter p99", "us", "{:.1f}"),
           ("latency_p50", "latency p50, n-th to n-th", "us", "{:.1f}"),
           ("latency_p99", "latency p99, n-th to n-th", "us", "{:.1f}"),
           ("plant_latency_p99", "latency p99, as the plant counts", "us", "{:.1f}"),
           ("unanswered", "samples without an answer", "", "{:.0f}"),
           ("extra", "commands beyond one per sample", "", "{:.0f}"),
           ("skipped", "ticks missed in stalls (not published)", "", "{:.0f}"),
           ("lost", "valve commands lost", "", "{:.0f}"), ("cpu", "CPU of one core", "%", "{:.1f}"))


def _print_run(title: str, ticks: int, wall: float, figures: dict[str, float], notes: dict[str, str]) -> None:
    """One run's :data:`FIGURES` (those it has), with ``notes`` after the figure of that key."""
    print(f"  {title}: {ticks} ticks in {wall:.1f} s")
    for key, label, unit, fmt in FIGURES:
        if key in figures:
            value = "n/a" if math.isnan(figures[key]) else fmt.format(figures[key])
            note = f"   ({notes[key]})" if key in notes else ""
            print(f"    {label:36s} {value:>9s} {unit}{note}")


def _report(title: str, plant: TimedPlant, wall: float, cpu: float, sent: int | None,
            watchdog_checks: int | None = None) -> dict[str, float]:
    """Print one run; its figures (:data:`FIGURES`). ``sent``: valve commands the controller
    published (None: unknown); ``watchdog_checks``: the controller's estimate-watchdog checks."""
    s = plant.stats.summary(plant.sample_period)
    received = int(s["answers"] + s["extra"])      # a late answer counts as extra: not lost
    figures = {**answer_figures(plant.published_ns, plant.arrived_ns), "jitter_p50": s["jitter_p50_us"],
               "jitter_p99": s["jitter_p99_us"], "skipped": float(s["skipped"]),
               "lost": math.nan if sent is None else float(sent - received),
               "cpu": 100.0 * cpu / wall}
    notes = {"plant_in_time": f"the plant's own count: late {s['late']:.0f}, {100.0 * s['in_time_fraction']:.3f} %",
             "lost": f"sent {sent}, received {received}"}
    if figures["extra"] or figures["unanswered"]:
        notes["extra"] = "not one answer per sample (the controller's watchdog nulls a stall): no n-th to n-th figures"
    _print_run(title, int(s["samples"]), wall, figures, notes)
    if watchdog_checks is not None:
        print(f"    controller watchdog checks           {watchdog_checks:9d}   (the timer sleeps while estimates flow)")
    return figures


def _print_reports(nodes) -> None:
    """How long the nodes' /diagnostics reports took (each goes out in its loop's slack)."""
    parts = [f"{node.get_name()} {node.health.reports} x {node.health.report_ns * 1e-3 / node.health.reports:.0f} us "
             f"(longest {node.health.longest_report_ns * 1e-3:.0f})" for node in nodes if node.health.reports]
    print(f"    /diagnostics reports            {'; '.join(parts) or 'none'}")


def _print_spread(title: str, runs: list[dict[str, float]]) -> None:
    """Median and range of each figure over repeated runs."""
    print(f"  {title}, {len(runs)} runs: median (min - max)")
    for key, label, unit, fmt in FIGURES:
        values = sorted(r[key] for r in runs if r and key in r and not math.isnan(r[key]))
        if values:
            spread = f"{fmt.format(statistics.median(values))} ({fmt.format(values[0])} - {fmt.format(values[-1])})"
            print(f"    {label:32s} {spread} {unit}")


def _drain_and_stop(ex, plant: PlantSimulator) -> None:
    plant.max_samples = plant.sample_index + 1       # publish nothing more
    spin_for(ex, 0.2)


def _priority(priority: int) -> list[Parameter]:
    return [Parameter("realtime_priority", value=priority)] if priority else []


@contextlib.contextmanager
def _one_process_graph(kind: str, plant_params: list[Parameter], node_params: list[Parameter],
                       plant_class: type[PlantSimulator] = PlantSimulator, **plant_kwargs):
    """plant_sim, angle_filter and controller on one executor of a private context, connected
    (None instead if they do not connect within 10 s); torn down on exit."""
    ctx = Context()
    rclpy.init(context=ctx, args=[])
    ns = _namespace()
    ex = make_executor(kind, ctx)
    nodes = []
    try:
        plant = plant_class(context=ctx, namespace=ns, autostart=False, parameter_overrides=plant_params,
                            **plant_kwargs)
        nodes = [plant, AngleFilter(context=ctx, namespace=ns, parameter_overrides=node_params),
                 ControllerNode(context=ctx, namespace=ns, parameter_overrides=node_params)]
        for node in nodes:
            ex.add_node(node)
        yield (ex, *nodes) if spin_until(ex, plant.connected, 10.0) else None
    finally:
        ex.shutdown(timeout_sec=1.0)
        for node in nodes:
            node.destroy_node()
        ctx.try_shutdown()


def idle_graph(kind: str, seconds: float) -> None:
    """CPU of the three nodes in one process, connected, with the plant not started: the cost of
    the graph's own timers and of the middleware when no sample flows."""
    with _one_process_graph(kind, [], []) as graph:
        if graph is None:
            print("  idle graph: did not connect")
            return
        ex = graph[0]
        spin_for(ex, 1.0)
        cpu0, t0 = _cpu_self(), time.monotonic()
        spin_for(ex, seconds)
        wall, cpu = time.monotonic() - t0, _cpu_self() - cpu0
        print(f"  idle graph, one process (connected, plant not started): CPU {100.0 * cpu / wall:.1f} % of one core "
              f"over {wall:.1f} s")


def timing_floor(kind: str, seconds: float, priority: int = 0) -> None:
    """Period jitter of a 1 kHz loop with no work, measured now: a ``time.sleep`` loop and a bare
    rclpy steady timer on this executor (bench_wakeup.py's floor), for the plant's tick to be read
    against. This VM's floor drifts within minutes, so it is measured next to the graph, under the
    same load (``--hogs``) and scheduling (``--realtime-priority``) as the real-time runs."""
    ctx = Context()
    rclpy.init(context=ctx, args=[])
    ex = make_executor(kind, ctx)
    node = rclpy.create_node("bench_floor", context=ctx, namespace=_namespace())
    try:
        use_realtime_priority(node, priority)
        sleep_p99 = float(np.percentile(sleep_loop_jitter_us(seconds), 99))
        ex.add_node(node)
        timer_p99 = float(np.percentile(bare_timer_jitter_us(ex, node, seconds), 99))
    finally:
        normal_scheduling()
        ex.shutdown(timeout_sec=1.0)
        node.destroy_node()
        ctx.try_shutdown()
    print(f"  timing floor, no work, {seconds:g} s each: period jitter p99 {sleep_p99:.1f} us (time.sleep loop), "
          f"{timer_p99:.1f} us (bare rclpy timer)")


def realtime_bare_graph(kind: str, seconds: float, priority: int = 0) -> dict[str, float]:
    """The graph's shape with no work (bench_wakeup.BareGraph), one process, real time: what the
    executor, DDS and three Python callbacks cost here now, for the real graph to be read against."""
    with bare_graph(kind) as (graph, ex):
        if graph is None:
            print("  bare graph, one process: did not connect")
            return {}
        try:
            use_realtime_priority(graph.nodes[0], priority)
            wall, cpu = _timed_run(ex, graph.start, seconds)
            graph.stop()
            spin_for(ex, 0.1)
        finally:
            normal_scheduling()
        figures = {**graph.figures(), "cpu": 100.0 * cpu / wall}
    _print_bare("one process", len(graph.ticks), wall, figures)
    return figures


def _print_bare(where: str, ticks: int, wall: float, figures: dict[str, float]) -> None:
    _print_run(f"bare graph, no work, {where}", ticks, wall, figures, {"unanswered": "lost on any hop"})


def realtime_one_process(kind: str, seconds: float, priority: int = 0) -> dict[str, float]:
    rt = _priority(priority)
    try:
        with _one_process_graph(kind, rt, rt, plant_class=TimedPlant, stats_window=_window(seconds)) as graph:
            if graph is None:
                print("  real time, one process: graph did not connect")
                return {}
            ex, plant, _, controller = graph
            wall, cpu = _timed_run(ex, plant.start, seconds)
            checks = controller.watchdog.checks
            _drain_and_stop(ex, plant)
            figures = _report("real time, one process", plant, wall, cpu, _commands_sent(controller), checks)
            _print_reports(graph[1:])
            return figures
    finally:
        normal_scheduling()


def _timed_run(ex, start: Callable[[], None], seconds: float,
               children: Sequence[subprocess.Popen] = ()) -> tuple[float, float]:
    """``start()`` the loop and spin ``ex`` for ``seconds``: the wall seconds and the CPU seconds
    of this process and ``children`` meanwhile."""
    def cpu() -> float:
        return _cpu_self() + sum(_cpu_pid(c.pid) for c in children)
    cpu0, t0 = cpu(), time.monotonic()
    start()
    spin_for(ex, seconds)
    return time.monotonic() - t0, cpu() - cpu0


def _kill(children: Sequence[subprocess.Popen]) -> None:
    for child in children:
        if child.poll() is None:
            child.kill()
            child.wait()


def _spawn_children(names: Iterable[str], kind: str, namespace: str, priority: int) -> list[subprocess.Popen]:
    """This script as child processes (``--child NAME``), one per name, in ``namespace``."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [str(REPO_ROOT), os.environ.get("PYTHONPATH")])))
    return [subprocess.Popen([sys.executable, __file__, "--child", name, "--executor", kind, "--namespace", namespace,
                              "--realtime-priority", str(priority)],
                             env=env, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
            for name in names]


def _stop_children(children: list[subprocess.Popen], ex) -> None:
    """SIGINT each child, spinning ``ex`` meanwhile (their last messages still arrive); kill the
    ones still running after 10 s."""
    for child in children:
        if child.poll() is None:
            child.send_signal(signal.SIGINT)
    spin_until(ex, lambda: all(c.poll() is not None for c in children), 10.0)
    _kill(children)


def realtime_bare_three_processes(kind: str, seconds: float, priority: int = 0) -> dict[str, float]:
    """The bare graph (bench_wakeup.BareGraph) as three processes: the ticker here, relay and
    answerer as child processes, as the real graph's three-process run."""
    ns = _namespace()
    children = _spawn_children(BARE_CHILDREN, kind, ns, priority)
    try:
        with bare_graph(kind, namespace=ns, parts=("ticker",), connect_timeout=30.0) as (graph, ex):
            if graph is None:
                print("  bare graph, three processes: did not connect")
                return {}
            use_realtime_priority(graph.nodes[0], priority)
            spin_for(ex, 1.0)
            wall, cpu = _timed_run(ex, graph.start, seconds, children)
            graph.stop()
            spin_for(ex, 0.2)
            _stop_children(children, ex)
            figures = {**graph.figures(), "cpu": 100.0 * cpu / wall}
    finally:
        normal_scheduling()
        _kill(children)
    _print_bare("three processes", len(graph.ticks), wall, figures)
    return figures


def realtime_three_processes(kind: str, seconds: float, priority: int = 0) -> dict[str, float]:
    ns = _namespace()
    children = _spawn_children(CHILDREN, kind, ns, priority)
    ctx = Context()
    rclpy.init(context=ctx, args=[])
    ex = make_executor(kind, ctx)
    plant = None
    try:
        plant = TimedPlant(context=ctx, namespace=ns, autostart=False, stats_window=_window(seconds),
                           parameter_overrides=_priority(priority))
        ex.add_node(plant)
        # Connected, filter to controller too (as the plant sees the graph): wait for the children.
        def connected() -> bool:
            return (plant.connected() and plant.count_publishers(names.JOINT_STATES) > 0
                    and plant.count_subscribers(names.JOINT_STATES) > 0)
        if not spin_until(ex, connected, 30.0):
            print("  real time, three processes: graph did not connect")
            return {}
        spin_for(ex, 1.0)
        wall, cpu = _timed_run(ex, plant.start, seconds, children)
        _drain_and_stop(ex, plant)
        # Stop the children while the plant still reads: the controller's last (watchdog) commands
        # arrive, and its count of commands sent is its last line.
        _stop_children(children, ex)
        sent = None
        for line in children[list(CHILDREN).index("controller")].communicate(timeout=10)[0].splitlines():
            if line.startswith("commands sent "):
                sent = int(line.split()[-1])
        return _report("real time, three processes", plant, wall, cpu, sent)
    finally:
        ex.shutdown(timeout_sec=1.0)
        if plant is not None:
            plant.destroy_node()
        ctx.try_shutdown()
        normal_scheduling()
        _kill(children)


def lockstep_three_nodes(kind: str, seconds: float, clock_period: float | None = None) -> float:
    """Simulated steps per second of the three nodes alone in lock-step (NaN if they do not
    connect); ``clock_period``: the plant's (None: its default)."""
    config = ExperimentConfig(duration=seconds)
    plant_params = [Parameter("lockstep", value=True)]
    if clock_period is not None:
        plant_params.append(Parameter("clock_period", value=clock_period))
    with _one_process_graph(kind, plant_params, [Parameter("use_sim_time", value=True)],
                            max_samples=config.samples) as graph:
        if graph is None:
            return math.nan
        ex, plant = graph[:2]
        t0 = time.monotonic()
        plant.start()
        spin_for(ex, 10.0 * seconds + 30.0, plant.done)
        wall = time.monotonic() - t0
        if plant.stats.timeouts:
            print(f"    ({plant.stats.timeouts} lock-step timeouts)")
        return plant.sample_index / wall


def lockstep_run_graph(kind: str, seconds: float) -> tuple[float, float]:
    """Steps per second of ``run_graph`` (its recorder included): over the whole call, set-up and
    teardown included, and steady (between its first and last progress report)."""
    config = ExperimentConfig(duration=seconds)
    reports: list[tuple[float, float]] = []
    t0 = time.monotonic()
    run_graph(config, executor=kind, progress=lambda f: reports.append((time.monotonic(), f)))
    wall = time.monotonic() - t0
    (t_first, f_first), (t_last, f_last) = reports[0], reports[-1]
    steady = (f_last - f_first) * config.samples / (t_last - t_first) if t_last > t_first else math.nan
    return config.samples / wall, steady


def lockstep_bare_graph(kind: str, seconds: float) -> float:
    """Steps per second of the graph's shape with no work (bench_wakeup.BareGraph) in lock-step."""
    with bare_graph(kind, lockstep=True, samples=ExperimentConfig(duration=seconds).samples) as (graph, ex):
        if graph is None:
            return math.nan
        t0 = time.monotonic()
        graph.start()
        spin_for(ex, 10.0 * seconds + 30.0, graph.done)
        return graph.answered / (time.monotonic() - t0)


LOCKSTEP_FIGURES = (("bare", "bare graph, no work"),
                    ("default", f"three nodes, /clock every {PlantNodeParameters().clock_period * 1e3:g} ms"),
                    ("every", "three nodes, /clock every sample"),
                    ("graph", "run_graph, set-up included"), ("steady", "run_graph, steady"))


def lockstep(kind: str, seconds: float, repeat: int = 1) -> None:
    """Lock-step steps per second: the three nodes with the plant's default clock_period and with
    /clock at every sample, and run_graph; median and range over ``repeat`` alternating runs."""
    runs: dict[str, list[float]] = {key: [] for key, _ in LOCKSTEP_FIGURES}
    period = TimingParameters().sample_period
    for _ in range(max(repeat, 1)):
        runs["bare"].append(lockstep_bare_graph(kind, seconds))
        runs["default"].append(lockstep_three_nodes(kind, seconds))
        runs["every"].append(lockstep_three_nodes(kind, seconds, clock_period=period))
        graph, steady = lockstep_run_graph(kind, seconds)
        runs["graph"].append(graph)
        runs["steady"].append(steady)
    print(f"  lock-step, {seconds:g} simulated s" + (f", {repeat} runs: median (min - max)" if repeat > 1 else "")
          + "  [steps/s]")
    for key, label in LOCKSTEP_FIGURES:
        values = sorted(runs[key])
        spread = f" ({values[0]:.0f} - {values[-1]:.0f})" if len(values) > 1 else ""
        print(f"    {label:34s} {statistics.median(values):8.0f}{spread}")


def child(name: str, kind: str, namespace: str, priority: int) -> int:
    """One node of a three-process run in this process (``--child NAME``), until SIGINT.

    Through the nodes' own ``run_node``: SIGINT shuts the context down and ends the spin without
    raising into a callback half way, so the controller's count of commands sent, its last line,
    is exact."""
    def make():
        if name in BARE_CHILDREN:
            node = BareGraph(None, namespace, parts=(BARE_CHILDREN[name],)).nodes[0]
            use_realtime_priority(node, priority)
        else:
            node = CHILDREN[name](namespace=namespace, parameter_overrides=_priority(priority))
        node.executor_kind = kind          # the executor run_node spins it on
        return node

    def finish(node) -> None:
        if isinstance(node, ControllerNode):
            print(f"commands sent {_commands_sent(node)}", flush=True)

    return run_node(make, [], finish=finish)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    parser.add_argument("--seconds", type=float, default=60.0, help="real-time run length (default 60)")
    parser.add_argument("--lockstep-seconds", type=float, default=5.0, help="simulated lock-step seconds")
    parser.add_argument("--executors", default="events,single", help="comma-separated: events, single")
    parser.add_argument("--skip", default="", help="comma-separated sections to skip: idle,floor,bare,one,three,lockstep")
    parser.add_argument("--realtime-priority", type=int, default=0,
                        help="SCHED_FIFO priority of the real-time nodes (their realtime_priority; default 0: off)")
    parser.add_argument("--hogs", type=int, default=0, help="busy processes running during the real-time sections")
    parser.add_argument("--repeat", type=int, default=1,
                        help="run each section (real time, lock-step) this many times, alternating, and print the "
                             "median and range of each figure: this VM's timing drifts by tens of percent within "
                             "minutes")
    parser.add_argument("--child", choices=sorted([*CHILDREN, *BARE_CHILDREN]), help=argparse.SUPPRESS)
    parser.add_argument("--executor", default="events", help=argparse.SUPPRESS)
    parser.add_argument("--namespace", default="/", help=argparse.SUPPRESS)
    args = parser.parse_args()
    sys.stdout.reconfigure(line_buffering=True)
    if args.child:
        return child(args.child, args.executor, args.namespace, args.realtime_priority)
    skip = set(filter(None, args.skip.split(",")))
    print(f"bench_graph: {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f}, "
          f"real time {args.seconds:g} s, lock-step {args.lockstep_seconds:g} simulated s"
          + (f", realtime_priority {args.realtime_priority}" if args.realtime_priority else "")
          + (f", {args.hogs} busy processes" if args.hogs else ""))
    for kind in filter(None, args.executors.split(",")):
        print(f"{EXECUTOR_NAMES.get(kind, kind)}:")
        if "idle" not in skip:
            idle_graph(kind, 5.0)
        runs: dict[str, list[dict[str, float]]] = {"bare": [], "one": [], "bare_three": [], "three": []}
        with busy_processes(args.hogs):
            if "floor" not in skip:
                timing_floor(kind, 5.0, args.realtime_priority)
            for _ in range(max(args.repeat, 1)):
                if "bare" not in skip and "one" not in skip:
                    runs["bare"].append(realtime_bare_graph(kind, args.seconds, args.realtime_priority))
                if "one" not in skip:
                    runs["one"].append(realtime_one_process(kind, args.seconds, args.realtime_priority))
                if "three" not in skip:
                    if "bare" not in skip:
                        runs["bare_three"].append(realtime_bare_three_processes(kind, args.seconds,
                                                                                args.realtime_priority))
                    runs["three"].append(realtime_three_processes(kind, args.seconds, args.realtime_priority))
            if args.repeat > 1:
                for section, title in (("bare", "bare graph, no work, one process"), ("one", "real time, one process"),
                                       ("bare_three", "bare graph, no work, three processes"),
                                       ("three", "real time, three processes")):
                    if runs[section]:
                        _print_spread(title, runs[section])
        if "lockstep" not in skip:
            lockstep(kind, args.lockstep_seconds, args.repeat)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
