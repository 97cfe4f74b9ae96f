"""Re-run the filter and a controller with new parameters on a recording's measured angle.

    reevaluate runs/case2/run.mcap --params-file retuned.yaml --output runs/case2_retuned

Open loop and deterministic (pure core, no ROS graph): every ``measured_joint_states`` sample
of the recording, in stamp order, once (a lock-step start may have re-sent sample 0: the copies
and the answers to them are left out, as the nodes answer a re-send without stepping), goes
through the angle filter and the control step (:func:`~circhyd_ros.core.control.step.control_step`)
with the controller built from the parameter files (``--controller`` picks the law), exactly as
the filter and controller nodes process it (a non-finite command of the law: 0 V, the law reset);
the reference is sampled at k * sample_period from the first stamp as the
controller node does.  With the recording's own parameters the recorded commands come out again.

Writes ``DIR/run.mcap``: every message of the recording plus the re-evaluated
``<ns>/reevaluated/valve_command`` and ``<ns>/reevaluated/controller/diagnostics`` beside the
recorded ``<ns>/valve_command`` and ``<ns>/controller/diagnostics`` (log_time of the sample
they answer), and ``DIR/metrics.json``: the metrics of the re-evaluated commands and, for
comparison, of the recorded ones.  The error is taken against ``plant/ground_truth`` when the
recording has it (a simulation), else against the measured angle; the plant does not respond
to the new commands (open loop), so the error figures describe the recording.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from mcap_ros2._dynamic import serialize_dynamic

from circhyd_ros.cli.main import command_parser
from circhyd_ros.bag import qos as qos_yaml
from circhyd_ros.bag.decode import UndecodableChannel, message_decoder
from circhyd_ros.bag.reader import BagDamagedError, BagReader, BagReadError
from circhyd_ros.bag.schema import DefinitionNotFoundError, message_definition
from circhyd_ros.bag.writer import BagWriteError, McapBagWriter
from circhyd_ros.core.control.registry import LAWS, make_controller
from circhyd_ros.core.control.step import DIAGNOSTIC_FIELDS, control_step
from circhyd_ros.core.differentiators import make_differentiator
from circhyd_ros.core.metrics import tracking_metrics
from circhyd_ros.core.params import ParameterError
from circhyd_ros.core.reference import JoinedReference
from circhyd_ros.report.series import REEVALUATED
from circhyd_ros.ros.node_params import experiment_from_files
from circhyd_ros.topics import CONTROLLER_DIAGNOSTICS, GROUND_TRUTH, MEASURED_JOINT_STATES, VALVE_COMMAND

RUN_FILE = "run.mcap"
METRICS_FILE = "metrics.json"


class ReevaluationError(Exception):
    """The recording cannot be re-evaluated (the message says why)."""


@dataclass
class Reevaluation:
    time: np.ndarray
    stamps_ns: list[int]
    log_times: list[int]
    measured: np.ndarray
    reference: np.ndarray
    command: np.ndarray
    diagnostics: list[tuple]
    recorded_command: np.ndarray | None
    angle: np.ndarray
    angle_source: str
    metrics: dict


def _decoder(channel):
    try:
        return message_decoder(channel)
    except UndecodableChannel as exc:
        raise ReevaluationError(str(exc)) from None


def _find(reader: BagReader, suffix: str, topic: str | None = None):
    if topic is not None:
        for ch in reader.channels.values():
            if ch.topic == topic:
                return ch
        raise ReevaluationError(f"the recording has no topic {topic}")
    matches = [ch for ch in reader.channels.values() if ch.topic == "/" + suffix or ch.topic.endswith("/" + suffix)]
    if len(matches) > 1:
        raise ReevaluationError(f"several {suffix} topics ({', '.join(c.topic for c in matches)}): choose one")
    return matches[0] if matches else None


def _stamp_ns(stamp) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def reevaluate(recording: str | Path, params_files: list[str | Path], *, law: str | None = None,
               measured_topic: str | None = None, joint: str | None = None,
               allow_partial: bool = False) -> tuple[Reevaluation, BagReader]:
    """Filter + controller with the parameter files' values over the recording's measured angle.

    A truncated or damaged recording raises BagDamagedError (what was not read) unless
    ``allow_partial``."""
    reader = BagReader(recording)
    if not reader.report.ok and not allow_partial:
        raise BagDamagedError(reader.report, hint="--allow-partial re-evaluates what was readable")
    measured_ch = _find(reader, MEASURED_JOINT_STATES, measured_topic)
    if measured_ch is None:
        raise ReevaluationError(f"{recording} has no {MEASURED_JOINT_STATES} topic")
    decode = _decoder(measured_ch)
    samples = []
    for msg in reader.messages(measured_ch.topic):
        m = decode(msg.data)
        names = list(m.name)
        i = names.index(joint) if joint is not None and joint in names else (0 if joint is None else None)
        if i is None or len(m.position) <= i or not math.isfinite(m.position[i]):
            continue
        samples.append((_stamp_ns(m.header.stamp), msg.log_time, float(m.position[i])))
    if not samples:
        raise ReevaluationError(f"{measured_ch.topic} holds no usable sample"
                                + (f" of joint {joint!r}" if joint else ""))
    samples.sort(key=lambda s: s[0])                       # stable: equal stamps keep arrival order
    samples = [s for i, s in enumerate(samples) if i == 0 or s[0] != samples[i - 1][0]]   # re-sends out
    probe = experiment_from_files(list(params_files), law=law)
    T = probe.timing.sample_period
    config = experiment_from_files(list(params_files), law=law, duration=len(samples) * T)
    period_ns = int(round(T * 1e9))
    estimator = make_differentiator(T, config.filter)
    controller = make_controller(config.law, config.controller_params, T, config.plant.valve_limit)
    reference = JoinedReference.from_params(config.reference)
    origin = samples[0][0]
    n = len(samples)
    t = np.empty(n)
    y = np.empty(n)
    ref = np.empty(n)
    u = np.empty(n)
    diags = []
    limit = config.plant.valve_limit
    for k, (stamp, _, value) in enumerate(samples):
        tk = round((stamp - origin) / period_ns) * T
        estimate = estimator.update(value)
        if k == 0:                     # the controller node joins the joint at its first estimate
            reference.join(tk, estimate.angle)
        sample = control_step(controller, estimate, reference.sample(tk))
        t[k], y[k], ref[k], u[k] = tk, value, sample.reference.angle, sample.command
        diags.append(sample.diagnostics_row(*divmod(stamp, 1_000_000_000)))
    # The recorded answer to sample k is the k-th command (the plant matches them by order).
    recorded = None
    namespace = measured_ch.topic[: -len(MEASURED_JOINT_STATES)].rstrip("/")
    command_ch = _find(reader, VALVE_COMMAND, namespace + "/" + VALVE_COMMAND) if any(
        c.topic == namespace + "/" + VALVE_COMMAND for c in reader.channels.values()) else None
    if command_ch is not None:
        dec = _decoder(command_ch)
        # Commands logged before sample 1 answer sample 0 (or its re-sent copies): the first only.
        sample_1_log = samples[1][1] if n > 1 else math.inf
        values = []
        for i, m in enumerate(reader.messages(command_ch.topic)):
            if i == 0 or m.log_time >= sample_1_log:
                values.append(float(dec(m.data).data))
        if len(values) >= n:
            recorded = np.asarray(values[:n])
    angle, source = y.copy(), measured_ch.topic
    truth_ch = next((c for c in reader.channels.values() if c.topic == namespace + "/" + GROUND_TRUTH), None)
    if truth_ch is not None:
        dec = _decoder(truth_ch)
        by_stamp = {}
        for m in reader.messages(truth_ch.topic):
            msg = dec(m.data)
            labels = msg.layout.dim[0].label.split(",") if msg.layout.dim else []
            d = dict(zip(labels, msg.data))
            if "angle" in d and "stamp_sec" in d:
                by_stamp[int(d["stamp_sec"]) * 1_000_000_000 + int(d["stamp_nanosec"])] = float(d["angle"])
        truth = [by_stamp.get(s[0]) for s in samples]
        if all(v is not None for v in truth):
            angle, source = np.asarray(truth), truth_ch.topic
    metrics = {
        "recording": str(recording),
        "params_files": [str(p) for p in params_files],
        "controller": config.law,
        "samples": n,
        "sample_period_s": T,
        "angle_source": source,
        "open_loop": True,
        "reevaluated": tracking_metrics(t, ref, angle, u, limit),
    }
    if recorded is not None:
        metrics["recorded"] = tracking_metrics(t, ref, angle, recorded, limit)
        metrics["command_difference_rms_v"] = float(np.sqrt(np.mean((u - recorded) ** 2)))
        metrics["command_difference_max_v"] = float(np.max(np.abs(u - recorded)))
    result = Reevaluation(t, [s[0] for s in samples], [s[1] for s in samples], y, ref, u, diags, recorded, angle,
                          source, metrics)
    return result, reader


def _encoder(type_name: str, fallback_channel=None):
    try:
        _, text = message_definition(type_name)
    except DefinitionNotFoundError:
        if fallback_channel is None or not fallback_channel.schema_text:
            raise ReevaluationError(f"no definition of {type_name} installed or recorded") from None
        text = fallback_channel.schema_text
    return serialize_dynamic(type_name, text)[type_name], text


def write_recording(result: Reevaluation, reader: BagReader, path: Path, *, compression: str = "none") -> dict:
    """The recording's messages plus the re-evaluated topics, in one rosbag2-layout MCAP file."""
    measured = next(c for c in reader.channels.values() if c.topic.endswith(MEASURED_JOINT_STATES))
    namespace = measured.topic[: -len(MEASURED_JOINT_STATES)].rstrip("/")
    command_topic = f"{namespace}/{REEVALUATED}/{VALVE_COMMAND}"
    diag_topic = f"{namespace}/{REEVALUATED}/{CONTROLLER_DIAGNOSTICS}"
    existing = {c.topic: c for c in reader.channels.values()}
    enc_cmd, cmd_text = _encoder("std_msgs/msg/Float64", existing.get(f"{namespace}/{VALVE_COMMAND}"))
    enc_diag, diag_text = _encoder("std_msgs/msg/Float64MultiArray",
                                   existing.get(f"{namespace}/{CONTROLLER_DIAGNOSTICS}"))
    recorded = (reader.rosbag2_metadata or {}).get("custom_data") or {}     # the run's (plant.valve_limit...)
    writer = McapBagWriter(path, compression=compression,
                           custom_data={**{str(k): str(v) for k, v in recorded.items()},
                                        "reevaluated_from": str(reader.path),
                                        "reevaluated_controller": str(result.metrics["controller"])})
    writer.open()
    channels = {}
    for ch in sorted(reader.channels.values(), key=lambda c: c.id):
        if ch.topic in (command_topic, diag_topic):
            continue
        definition = (ch.schema_encoding or "unknown", ch.schema_text or "")
        channels[ch.id] = writer.add_topic(ch.topic, ch.type or "", ch.offered_qos_profiles,
                                           serialization_format=ch.message_encoding,
                                           type_description_hash=ch.type_hash, definition=definition)

    def offer(topic: str) -> list[dict]:     # the QoS of the recorded topic a re-evaluated one shadows
        ch = existing.get(topic)
        if ch is not None and ch.offered_qos_profiles:
            return ch.offered_qos_profiles
        return [qos_yaml.default_profile()]

    cmd_id = writer.add_topic(command_topic, "std_msgs/msg/Float64", offer(f"{namespace}/{VALVE_COMMAND}"),
                              definition=("ros2msg", cmd_text))
    diag_id = writer.add_topic(diag_topic, "std_msgs/msg/Float64MultiArray",
                               offer(f"{namespace}/{CONTROLLER_DIAGNOSTICS}"), definition=("ros2msg", diag_text))
    new = []
    label = ",".join(DIAGNOSTIC_FIELDS)
    for k, lt in enumerate(result.log_times):
        new.append((lt, cmd_id, enc_cmd({"data": float(result.command[k])})))
        new.append((lt, diag_id, enc_diag({
            "layout": {"dim": [{"label": label, "size": len(DIAGNOSTIC_FIELDS), "stride": len(DIAGNOSTIC_FIELDS)}],
                       "data_offset": 0},
            "data": [float(v) for v in result.diagnostics[k]]})))
    new.sort(key=lambda item: item[0])
    j = 0
    for msg in reader.messages():
        while j < len(new) and new[j][0] <= msg.log_time:
            lt, cid, data = new[j]
            writer.write(cid, data, lt, lt)
            j += 1
        if msg.channel.id in channels:
            writer.write(channels[msg.channel.id], msg.data, msg.log_time, msg.publish_time, msg.sequence)
    for lt, cid, data in new[j:]:
        writer.write(cid, data, lt, lt)
    summary = writer.close()
    return {"path": summary.path, "topics": [command_topic, diag_topic], "messages": summary.message_count}


def parse_args(argv=None) -> argparse.Namespace:
    parser = command_parser(__name__, __doc__, formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("recording", type=Path, metavar="RUN.mcap", help="a recording (run_experiment --output)")
    parser.add_argument("--params-file", action="append", default=[], metavar="YAML",
                        help="ROS parameter file with the new values (repeatable, later files win)")
    parser.add_argument("--controller", choices=sorted(LAWS), default=None,
                        help="control law (default: the params file's, else afsmc)")
    parser.add_argument("--output", type=Path, required=True, metavar="DIR",
                        help=f"write {RUN_FILE} and {METRICS_FILE} here")
    parser.add_argument("--measured-topic", default=None,
                        help=f"topic of the A/D angle (default: *{MEASURED_JOINT_STATES})")
    parser.add_argument("--joint", default=None, help="joint name in the JointState (default: the first)")
    parser.add_argument("--compression", choices=("none", "zstd", "lz4"), default="none")
    parser.add_argument("--allow-partial", action="store_true",
                        help="re-evaluate a truncated or damaged recording from what is readable (exit 0)")
    return parser.parse_args(argv)


def main(argv=None) -> int:
    args = parse_args(argv)
    try:
        from circhyd_ros.cli.run_experiment import resolve_params_file
        files = [resolve_params_file(f) for f in args.params_file]
    except ImportError:  # pragma: no cover
        files = [Path(f) for f in args.params_file]
    try:
        result, reader = reevaluate(args.recording, files, law=args.controller, measured_topic=args.measured_topic,
                                    joint=args.joint, allow_partial=args.allow_partial)
        if not reader.report.ok:
            print(f"reevaluate: warning: {reader.report.describe()}; re-evaluated what was readable",
                  file=sys.stderr)
        args.output.mkdir(parents=True, exist_ok=True)
        out = args.output / RUN_FILE
        if out.resolve() == args.recording.resolve():
            raise ReevaluationError(f"--output would overwrite the recording {args.recording}")
        written = write_recording(result, reader, out, compression=args.compression)
        result.metrics["output_recording"] = written["path"]
        result.metrics["output_topics"] = written["topics"]
        (args.output / METRICS_FILE).write_text(json.dumps(result.metrics, indent=2, sort_keys=True) + "\n")
    except (BagReadError, BagWriteError, ReevaluationError, ParameterError, ValueError) as exc:
        print(f"reevaluate: {exc}", file=sys.stderr)
        return 2 if isinstance(exc, (ParameterError, ReevaluationError)) else 1
    except OSError as exc:
        print(f"reevaluate: cannot write to {args.output}: {exc.strerror or exc}", file=sys.stderr)
        return 1
    m = result.metrics
    line = (f"{m['controller']}: {m['samples']} samples, RMS u {m['reevaluated']['rms_u_v']:.4g} V, "
            f"chattering {m['reevaluated']['chattering_v_per_step']:.4g} V/step")
    if "recorded" in m:
        line += (f" (recorded: RMS u {m['recorded']['rms_u_v']:.4g} V); command difference RMS "
                 f"{m['command_difference_rms_v']:.4g} V")
    print(line)
    print(f"wrote {args.output / RUN_FILE}\nwrote {args.output / METRICS_FILE}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
