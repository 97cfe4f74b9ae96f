"""Time series of a run from its recording (an MCAP file as rosbag2 writes it), without rclpy.

:func:`series_from_recording` reads the circhyd_ros topics of one recording (lock-step, real time,
replayed or re-evaluated: anything this package records) and returns the series names of
:data:`circhyd_ros.core.closed_loop.SERIES` where the recording holds them, every series aligned
on the **sample stamp** (header stamp of the JointState topics, the ``stamp_sec``/``stamp_nanosec``
elements of the labelled Float64MultiArray topics), so that a recording and a pure-core
:class:`~circhyd_ros.core.closed_loop.SimulationResult` plot and evaluate alike.

=========================  ============================================================
topic (after a namespace)  series
=========================  ============================================================
measured_joint_states      measured_angle (position)
joint_states               x1, x2, x3 (position, velocity, effort = acceleration)
reference                  reference, reference_velocity, reference_acceleration
controller/diagnostics     command, unsaturated, error, sliding_surface,
                           sliding_surface_rate, phi_hat_1..3, proportional_gain,
                           equivalent, approaching (and the reference if the topic
                           ``reference`` is absent)
plant/ground_truth         angle, velocity, acceleration, pressure_1, pressure_2,
                           load_torque, spool_position, applied_command (and
                           measured_angle if measured_joint_states is absent)
valve_command              command, only without diagnostics: std_msgs/Float64 has no
                           stamp, so each command goes to the latest sample whose
                           measurement was logged at or before it
reevaluated/controller/    with ``reevaluated=True``: in place of the recorded
diagnostics, .../valve_com controller/diagnostics and valve_command (what ``reevaluate``
mand                       adds to a recording)
=========================  ============================================================

A sample a topic lacks (a real-time run that lost a message, a recorder that joined late) is
NaN in that topic's series; ``Recording.present[topic]`` says which samples each topic had.
Messages are decoded with ``mcap_ros2.decoder.DecoderFactory`` from the schemas in the file.

Unusable files raise :class:`RecordingError` (a ValueError) naming the file.  A truncated file
(a recorder killed mid-write) is read up to its last complete chunk; ``Recording.truncated``
is then True and ``Recording.notes`` says so.
"""
from __future__ import annotations

import math
import struct
from bisect import bisect_right
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ..topics import (CONTROLLER_DIAGNOSTICS, DIAGNOSTIC_FIELDS, GROUND_TRUTH, GROUND_TRUTH_FIELDS,
                      JOINT_STATES, MEASURED_JOINT_STATES, REFERENCE, VALVE_COMMAND)
from ..topics import LOOP_TOPICS as TOPICS

#: Sub-namespace of the commands and diagnostics that ``reevaluate`` adds to a recording.
REEVALUATED = "reevaluated"
_TRUTH_SERIES = ("angle", "velocity", "acceleration", "pressure_1", "pressure_2", "load_torque",
                 "spool_position", "applied_command")
_DIAGNOSTIC_SERIES = ("command", "unsaturated", "error", "sliding_surface", "sliding_surface_rate",
                      "phi_hat_1", "phi_hat_2", "phi_hat_3", "proportional_gain", "equivalent", "approaching")
#: Stamps below this many nanoseconds (about 11.6 days) are simulated time counted from 0 (lock-step)
#: and kept as they are; larger ones are wall-clock time, counted from the first sample.
SIM_TIME_LIMIT_NS = 10 ** 15
#: Run-metadata keys looked up for the valve limit (V), in this order.
VALVE_LIMIT_KEYS = ("valve_limit", "plant.valve_limit", "plant_sim.plant.valve_limit")
DEFAULT_VALVE_LIMIT = 10.0


class RecordingError(ValueError):
    """A file that is not a readable recording of circhyd_ros topics; the message names the file."""


class Recording(dict):
    """Series name -> numpy array (``time`` first), plus what is known about the recording.

    Attributes
    ----------
    path : Path
    namespace : str
        The namespace prefix of the topics read ('' for none, else like '/left_hip').
    metadata : dict[str, dict[str, str]]
        The file's MCAP metadata records by name (the last one of each name).
    run : dict[str, Any]
        Run metadata: rosbag2's ``custom_data`` and every metadata record other than ``rosbag2``
        merged (YAML scalars parsed).
    message_counts : dict[str, int]
        Messages read per topic (full names).
    present : dict[str, np.ndarray]
        Per circhyd_ros topic (relative name), which samples it had.
    sources : dict[str, str]
        Series name -> the topic (relative name) it was read from.
    truncated : bool
    notes : list[str]
        Human-readable remarks: truncation, duplicate stamps, fallbacks used.
    """

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.path: Path = Path()
        self.namespace: str = ""
        self.metadata: dict[str, dict[str, str]] = {}
        self.run: dict[str, Any] = {}
        self.message_counts: dict[str, int] = {}
        self.present: dict[str, np.ndarray] = {}
        self.sources: dict[str, str] = {}
        self.truncated: bool = False
        self.notes: list[str] = []

    @property
    def valve_limit(self) -> float:
        """The valve limit from the run metadata, else the package default (10 V)."""
        return valve_limit(self)


def valve_limit(series: Mapping[str, Any], default: float = DEFAULT_VALVE_LIMIT) -> float:
    """Valve limit (V) from a :class:`Recording`'s run metadata, else ``default``."""
    run = getattr(series, "run", None) or {}
    for key in VALVE_LIMIT_KEYS:
        try:
            value = float(run[key])
        except (KeyError, TypeError, ValueError):
            continue
        if math.isfinite(value) and value > 0.0:
            return value
    return default


# ---------------------------------------------------------------------------------------------
# Reading records


@dataclass
class _Raw:
    """Decoded messages of one topic: (sample stamp ns or None, log time ns, values)."""

    stamps: list
    log_times: list
    values: list


def _stamp_ns(header_stamp) -> int:
    return int(header_stamp.sec) * 1_000_000_000 + int(header_stamp.nanosec)


def _labels(msg) -> list[str] | None:
    dims = list(getattr(msg.layout, "dim", []) or [])
    n = len(msg.data)
    if len(dims) == 1 and dims[0].label:
        names = [s.strip() for s in dims[0].label.split(",")]
        if len(names) == n:
            return names
    if dims and len(dims) == n and all(d.label for d in dims):
        return [d.label.strip() for d in dims]
    return None


def _first(seq, default=math.nan) -> float:
    try:
        return float(seq[0])
    except (IndexError, TypeError):
        return default


def _split_topic(topic: str) -> tuple[str, str] | None:
    """'/ns/plant/ground_truth' -> ('/ns', 'plant/ground_truth'); None for other topics.

    ``reevaluate``'s '/ns/reevaluated/controller/diagnostics' -> ('/ns', 'reevaluated/controller/diagnostics').
    """
    for name in TOPICS:
        if topic == name or topic == "/" + name:
            return "", name
        if topic.endswith("/" + name):
            ns = topic[: -len(name) - 1]
            if name in (VALVE_COMMAND, CONTROLLER_DIAGNOSTICS) and (ns == "/" + REEVALUATED
                                                                     or ns.endswith("/" + REEVALUATED)):
                return ns[: -len(REEVALUATED) - 1], f"{REEVALUATED}/{name}"
            return ns, name
    return None


def _base(key: str) -> str:
    return key.split("/", 1)[1] if key.startswith(REEVALUATED + "/") else key


def _parse_scalar(text: str) -> Any:
    try:
        import yaml
        value = yaml.safe_load(text)
    except Exception:  # noqa: BLE001 - metadata values are free text
        return text
    return value if isinstance(value, (int, float, str, bool, list, dict)) or value is None else text


def _run_metadata(metadata: Mapping[str, Mapping[str, str]]) -> dict[str, Any]:
    run: dict[str, Any] = {}
    bag = metadata.get("rosbag2", {})
    if "serialized_metadata" in bag:
        try:
            import yaml
            doc = yaml.safe_load(bag["serialized_metadata"]) or {}
            if isinstance(doc, Mapping) and "rosbag2_bagfile_information" in doc:
                doc = doc["rosbag2_bagfile_information"]
            custom = doc.get("custom_data") if isinstance(doc, Mapping) else None
            if isinstance(custom, Mapping):
                run.update({str(k): _parse_scalar(str(v)) for k, v in custom.items()})
        except Exception:  # noqa: BLE001 - unreadable bag information: no run metadata from it
            pass
    for name, record in metadata.items():
        if name != "rosbag2":
            run.update({str(k): _parse_scalar(str(v)) for k, v in record.items()})
    return run


def _mcap_files(path: Path) -> list[Path]:
    if path.is_dir():   # a rosbag2 bag directory: its files in metadata.yaml's order, else sorted
        files = []
        meta = path / "metadata.yaml"
        if meta.is_file():
            try:
                import yaml
                info = (yaml.safe_load(meta.read_text()) or {}).get("rosbag2_bagfile_information", {})
                files = [path / p for p in info.get("relative_file_paths", [])]
            except Exception:  # noqa: BLE001
                files = []
        files = [f for f in files if f.is_file()] or sorted(path.glob("*.mcap"))
        if not files:
            raise RecordingError(f"{path}: directory holds no .mcap file")
        return files
    return [path]


def _read_file(path: Path, raw: dict[tuple[str, str], _Raw], metadata: dict, counts: dict,
               notes: list[str]) -> bool:
    """Decode the circhyd_ros topics of one MCAP file into ``raw``; True if it was truncated."""
    from mcap.exceptions import InvalidMagic
    from mcap.records import Channel, Footer, Message, Metadata, Schema
    from mcap.stream_reader import StreamReader
    from mcap_ros2.decoder import DecoderFactory

    try:
        size = path.stat().st_size
    except FileNotFoundError:
        raise RecordingError(f"{path}: no such file") from None
    except OSError as exc:
        raise RecordingError(f"{path}: cannot be read ({exc.strerror or exc})") from None
    if size == 0:
        raise RecordingError(f"{path}: empty file, not an MCAP recording")
    factory = DecoderFactory()
    schemas: dict[int, Any] = {}
    channels: dict[int, Any] = {}
    decoders: dict[int, Any] = {}
    fast_paths: dict[int, _FastPath] = {}
    undecodable: set[str] = set()
    footer = False
    messages = 0
    try:
        stream = open(path, "rb")
    except OSError as exc:
        raise RecordingError(f"{path}: cannot be read ({exc.strerror or exc})") from None
    with stream:
        try:
            # a record length beyond the file is corruption, not a reason to allocate gigabytes
            for record in StreamReader(stream, record_size_limit=size + 16).records:
                if isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel):
                    channels[record.id] = record
                elif isinstance(record, Metadata):
                    metadata[record.name] = dict(record.metadata)
                elif isinstance(record, Footer):
                    footer = True
                elif isinstance(record, Message):
                    messages += 1
                    channel = channels.get(record.channel_id)
                    if channel is None:
                        continue
                    counts[channel.topic] = counts.get(channel.topic, 0) + 1
                    where = _split_topic(channel.topic)
                    if where is None:
                        continue
                    decoder = decoders.get(channel.id)
                    if decoder is None:
                        if channel.topic in undecodable:
                            continue
                        try:
                            decoder = factory.decoder_for(channel.message_encoding, schemas.get(channel.schema_id))
                        except Exception:  # noqa: BLE001 - a schema the decoder cannot parse
                            decoder = None
                        if decoder is None:
                            undecodable.add(channel.topic)
                            notes.append(f"{channel.topic}: no ros2msg/cdr schema to decode it, skipped")
                            continue
                        decoders[channel.id] = decoder
                    data = record.data
                    fast = fast_paths.get(channel.id)
                    if fast is not None and len(data) == fast.size and data[:fast.cut] == fast.prefix:
                        _append(raw, where, _array_sample(fast.names, struct.unpack_from(fast.fmt, data, fast.cut)),
                                record.log_time)
                        continue
                    try:
                        msg = decoder(data)
                    except Exception as exc:  # noqa: BLE001 - one bad message must not end the report
                        notes.append(f"{channel.topic}: a message could not be decoded ({exc})")
                        continue
                    base = _base(where[1])
                    sample = _sample(base, msg)
                    _append(raw, where, sample, record.log_time)
                    if sample is not None and base in (CONTROLLER_DIAGNOSTICS, GROUND_TRUTH):
                        learned = _FastPath.learn(data, msg, base)
                        if learned is not None:
                            fast_paths[channel.id] = learned
        except InvalidMagic:
            if messages == 0 and not channels:
                raise RecordingError(f"{path}: not an MCAP file (bad magic bytes)") from None
            notes.append(f"{path}: bad magic at the end: the file is truncated or corrupt")
            return True
        except Exception as exc:  # noqa: BLE001 - McapError, struct.error, zstd/lz4 errors, ...
            if not schemas and not channels and messages == 0:
                why = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
                raise RecordingError(f"{path}: not a readable MCAP file, or truncated before its first "
                                     f"record ({why})") from None
            notes.append(f"{path}: truncated or corrupt after {messages} messages "
                         f"({type(exc).__name__}); using what was readable")
            return True
    if not footer:
        notes.append(f"{path}: no footer: truncated; using what was readable")
        return True
    return False


def _sample(name: str, msg) -> tuple[int | None, dict[str, float]] | None:
    """(sample stamp in ns, values) of one decoded message of topic ``name``; None if unusable."""
    if name in (MEASURED_JOINT_STATES, JOINT_STATES, REFERENCE):
        stamp = _stamp_ns(msg.header.stamp)
        if name == MEASURED_JOINT_STATES:
            return stamp, {"measured_angle": _first(msg.position)}
        if name == JOINT_STATES:
            return stamp, {"x1": _first(msg.position), "x2": _first(msg.velocity), "x3": _first(msg.effort)}
        return stamp, {"reference": _first(msg.position), "reference_velocity": _first(msg.velocity),
                       "reference_acceleration": _first(msg.effort)}
    if name in (CONTROLLER_DIAGNOSTICS, GROUND_TRUTH):
        names = _labels(msg) or list(DIAGNOSTIC_FIELDS if name == CONTROLLER_DIAGNOSTICS else GROUND_TRUTH_FIELDS)
        if len(names) != len(msg.data):
            return None
        return _array_sample(names, msg.data)
    if name == VALVE_COMMAND:
        return None, {"command": float(msg.data)}
    return None  # pragma: no cover - _split_topic returns only the names above


def _array_sample(names, data) -> tuple[int, dict[str, float]] | None:
    values = dict(zip(names, (float(v) for v in data)))
    try:
        sec, nanosec = values.pop("stamp_sec"), values.pop("stamp_nanosec")
        return int(round(sec)) * 1_000_000_000 + int(round(nanosec)), values
    except (KeyError, ValueError, OverflowError):   # no stamp, or a NaN one
        return None


def _append(raw: dict, where: tuple[str, str], sample, log_time: int) -> None:
    if sample is None:
        return
    entry = raw.setdefault(where, _Raw([], [], []))
    entry.stamps.append(sample[0])
    entry.log_times.append(int(log_time))
    entry.values.append(sample[1])


@dataclass(frozen=True)
class _FastPath:
    """Float64MultiArray messages whose CDR bytes up to the data equal a decoded one's.

    The data sequence is the message's last field, so a message of the same size whose bytes
    before the last 8 n match (same layout, labels and element count) holds its n doubles
    there; they are unpacked without the generic decoder.
    """

    size: int
    cut: int
    prefix: bytes
    fmt: str
    names: tuple[str, ...]

    @staticmethod
    def learn(data: bytes, msg, name: str) -> "_FastPath | None":
        n = len(msg.data)
        names = _labels(msg) or list(DIAGNOSTIC_FIELDS if name == CONTROLLER_DIAGNOSTICS else GROUND_TRUTH_FIELDS)
        cut = len(data) - 8 * n
        if n == 0 or len(names) != n or cut < 4 or data[:2] != b"\x00\x01":   # little-endian CDR only
            return None
        fmt = f"<{n}d"
        if data[cut:] != struct.pack(fmt, *msg.data):
            return None
        return _FastPath(len(data), cut, bytes(data[:cut]), fmt, tuple(names))


# ---------------------------------------------------------------------------------------------
# Alignment


def _choose_namespace(path: Path, raw: dict, namespace: str | None) -> str:
    found = sorted({ns for ns, _ in raw})
    if namespace is not None:
        want = "/" + namespace.strip("/") if namespace.strip("/") else ""
        if want not in found:
            shown = ", ".join(repr(n or "/") for n in found) or "none"
            raise RecordingError(f"{path}: no circhyd_ros topics under namespace {want or '/'!r} "
                                 f"(namespaces with circhyd_ros topics: {shown})")
        return want
    stamped = sorted({ns for ns, name in raw if _base(name) != VALVE_COMMAND})
    if len(stamped) > 1:
        raise RecordingError(f"{path}: circhyd_ros topics under several namespaces "
                             f"({', '.join(n or '/' for n in stamped)}); choose one with namespace=")
    if stamped:
        return stamped[0]
    return found[0]


def _align(raw: dict, ns: str, rec: Recording, reevaluated: bool) -> None:
    entries = {name: raw[(n, name)] for (n, name) in raw if n == ns}
    diagnostics, command = CONTROLLER_DIAGNOSTICS, VALVE_COMMAND
    if reevaluated:
        diagnostics, command = f"{REEVALUATED}/{CONTROLLER_DIAGNOSTICS}", f"{REEVALUATED}/{VALVE_COMMAND}"
        if diagnostics not in entries and command not in entries:
            raise RecordingError(f"{rec.path}: no re-evaluated commands ({ns}/{REEVALUATED}/{VALVE_COMMAND} or "
                                 f"{ns}/{diagnostics}); run reevaluate on it first")
    elif any(name.startswith(REEVALUATED + "/") for name in entries):
        rec.notes.append("the recording also holds re-evaluated commands (reevaluated/...): shown are the "
                         "recorded ones; ask for reevaluated=True (report --reevaluated) for the others")
    stamped = [name for name in entries if _base(name) != VALVE_COMMAND]
    if not stamped:
        raise RecordingError(f"{rec.path}: no stamped circhyd_ros topic (measured_joint_states, joint_states, "
                             f"reference, controller/diagnostics, plant/ground_truth) to align samples on")
    grid = np.unique(np.fromiter((s for name in stamped for s in entries[name].stamps), dtype=np.int64))
    index = {int(s): i for i, s in enumerate(grid)}
    n = grid.size
    out: dict[str, np.ndarray] = {}
    for name in stamped:
        e = entries[name]
        present = np.zeros(n, dtype=bool)
        columns: dict[str, np.ndarray] = {}
        duplicates = copies = 0
        for stamp, values in zip(e.stamps, e.values):
            i = index[stamp]
            if present[i]:
                if all(key in columns and _same(columns[key][i], v) for key, v in values.items()):
                    copies += 1        # a re-send (a lock-step start re-sends sample 0): nothing new
                    continue
                duplicates += 1
            present[i] = True
            for key, v in values.items():
                col = columns.get(key)
                if col is None:
                    col = columns[key] = np.full(n, np.nan)
                col[i] = v
        if copies:
            rec.notes.append(f"{name}: {copies} identical copies of a sample (a lock-step start re-sends "
                             "sample 0 until the loop answers it), counted once")
        if duplicates:
            rec.notes.append(f"{name}: {duplicates} messages repeat a sample stamp; the last one is used")
        rec.present[name] = present
        for key, col in columns.items():
            out.setdefault((name, key), col)  # type: ignore[arg-type]
    first = grid[0]
    origin = _origin(rec.run, int(first))
    rec["time"] = (grid - origin).astype(float) * 1e-9
    rec["stamp_ns"] = grid

    def take(name: str, key: str, as_name: str | None = None) -> bool:
        col = out.get((name, key))
        if col is None:
            return False
        rec[as_name or key] = col
        rec.sources[as_name or key] = name
        return True

    # reference: its own topic, else the diagnostics' copy
    for key in ("reference", "reference_velocity", "reference_acceleration"):
        if not take(REFERENCE, key):
            take(diagnostics, key)
    take(diagnostics, "reference_jerk")
    for key in _TRUTH_SERIES:
        take(GROUND_TRUTH, key)
    if not take(MEASURED_JOINT_STATES, "measured_angle") and take(GROUND_TRUTH, "measured_angle"):
        rec.notes.append("measured_angle from plant/ground_truth (no measured_joint_states)")
    for key in ("x1", "x2", "x3"):
        take(JOINT_STATES, key)
    for key in _DIAGNOSTIC_SERIES:
        take(diagnostics, key)
    if "command" not in rec and command in entries:
        rec["command"] = _commands_by_log_time(entries, command, grid, index)
        rec.present[command] = ~np.isnan(rec["command"])
        rec.sources["command"] = command
        rec.notes.append(f"command from {command}, matched to samples by log time (no {diagnostics})")


def _origin(run: Mapping[str, Any], first_ns: int) -> int:
    for key in ("origin_ns", "start_stamp_ns", "stamp_origin_ns"):
        try:
            return int(run[key])
        except (KeyError, TypeError, ValueError):
            continue
    return 0 if 0 <= first_ns < SIM_TIME_LIMIT_NS else first_ns


def _same(a: float, b: float) -> bool:
    """Equal, NaN included (a copy of a NaN is a copy)."""
    return a == b or (math.isnan(a) and math.isnan(b))


def _commands_by_log_time(entries: dict, topic: str, grid: np.ndarray, index: dict) -> np.ndarray:
    """Each valve_command to the latest sample whose measurement was logged at or before it."""
    anchor = None
    for name in (MEASURED_JOINT_STATES, GROUND_TRUTH, JOINT_STATES, REFERENCE, CONTROLLER_DIAGNOSTICS):
        if name in entries and entries[name].log_times:
            anchor = entries[name]
            break
    command = np.full(grid.size, np.nan)
    if anchor is None:
        return command
    pairs = sorted(zip(anchor.log_times, anchor.stamps))
    logs = [p[0] for p in pairs]
    for log_time, values in sorted(zip(entries[topic].log_times, entries[topic].values),
                                   key=lambda p: p[0]):
        j = bisect_right(logs, log_time) - 1
        if j >= 0:
            command[index[pairs[j][1]]] = values["command"]
    return command


# ---------------------------------------------------------------------------------------------


def series_from_recording(path: str | Path, namespace: str | None = None, reevaluated: bool = False) -> Recording:
    """The series of a recording, named as :data:`~circhyd_ros.core.closed_loop.SERIES`.

    Parameters
    ----------
    path : str or Path
        An MCAP file (or a rosbag2 bag directory holding MCAP files).
    namespace : str, optional
        Namespace of the circhyd_ros topics (e.g. ``"/left_hip"``); by default the only one
        present.
    reevaluated : bool
        Take the command and the controller series from ``reevaluate``'s
        ``<ns>/reevaluated/controller/diagnostics`` (and ``.../valve_command``) instead of the
        recorded ones.  The plant did not respond to them (open loop): the angle stays the
        recorded one.

    Returns
    -------
    Recording
        A dict of numpy arrays of equal length: ``time`` (s; simulated time as stamped, or
        wall-clock time since the first sample), ``stamp_ns`` and every series the recording
        holds, NaN at samples a topic lacks.

    Raises
    ------
    RecordingError
        For a missing, empty, non-MCAP or unreadable file, one without circhyd_ros topics, or
        with them under several namespaces and no ``namespace`` given.
    """
    path = Path(path)
    if not path.exists():
        raise RecordingError(f"{path}: no such file")
    rec = Recording()
    rec.path = path
    raw: dict[tuple[str, str], _Raw] = {}
    for file in _mcap_files(path):
        rec.truncated |= _read_file(file, raw, rec.metadata, rec.message_counts, rec.notes)
    rec.run = _run_metadata(rec.metadata)
    if not raw:
        topics = ", ".join(sorted(rec.message_counts)) or "no messages at all"
        state = " (truncated)" if rec.truncated else ""
        raise RecordingError(f"{path}: no circhyd_ros topics in the recording{state}; it holds {topics}")
    rec.namespace = _choose_namespace(path, raw, namespace)
    _align(raw, rec.namespace, rec, reevaluated)
    return rec


def angle_for_metrics(series: Mapping[str, np.ndarray]) -> tuple[str, np.ndarray]:
    """The true angle if recorded, else the measured one, else x1: (series name, values)."""
    for name in ("angle", "measured_angle", "x1"):
        if name in series:
            return name, np.asarray(series[name], dtype=float)
    raise RecordingError("the recording holds no joint angle (plant/ground_truth, measured_joint_states "
                         "or joint_states)")


def recording_metrics(series: Mapping[str, np.ndarray], valve_limit_v: float | None = None,
                      window_start: float | None = None) -> dict[str, Any]:
    """:func:`~circhyd_ros.core.metrics.tracking_metrics` of a recording's series.

    The error uses the true angle (plant/ground_truth) when recorded, else the measured angle
    (``angle_source`` says which).  Samples that lack the reference, the angle or the command
    are left out (``samples_missing`` counts them).  ``valve_limit_v`` defaults to the run
    metadata's, else 10 V.  Adds ``phi_hat_final`` and ``k_fs_final`` when the diagnostics were
    recorded, and ``duration_s``.
    """
    from ..core.metrics import tracking_metrics

    if "reference" not in series:
        raise RecordingError("the recording holds no reference (topics reference or controller/diagnostics)")
    if "command" not in series:
        raise RecordingError("the recording holds no valve command (controller/diagnostics or valve_command)")
    source, angle = angle_for_metrics(series)
    t = np.asarray(series["time"], dtype=float)
    ref = np.asarray(series["reference"], dtype=float)
    u = np.asarray(series["command"], dtype=float)
    present = getattr(series, "present", None) or {}
    sources = getattr(series, "sources", None) or {}
    if present and sources:   # a missing message is left out; a recorded NaN (a diverged run) is not
        keep = np.ones(t.size, dtype=bool)
        for name in ("reference", source, "command"):
            keep &= present.get(sources.get(name, ""), keep)
    else:
        keep = ~(np.isnan(ref) | np.isnan(angle) | np.isnan(u))
    if not keep.any():
        raise RecordingError("no sample holds the reference, the angle and the command together")
    limit = valve_limit(series) if valve_limit_v is None else float(valve_limit_v)
    metrics: dict[str, Any] = tracking_metrics(t[keep], ref[keep], angle[keep], u[keep], limit, window_start)
    metrics["angle_source"] = source
    metrics["samples_missing"] = int((~keep).sum())
    metrics["duration_s"] = float(t[-1] - t[0]) + (float(np.median(np.diff(t))) if t.size > 1 else 0.0)
    metrics["valve_limit_v"] = limit
    if all(f"phi_hat_{i}" in series for i in (1, 2, 3)):
        metrics["phi_hat_final"] = [_last_finite(series[f"phi_hat_{i}"]) for i in (1, 2, 3)]
    if "proportional_gain" in series:
        metrics["k_fs_final"] = _last_finite(series["proportional_gain"])
    run = getattr(series, "run", None) or {}
    for key, name in (("law", "controller"), ("controller", "controller"), ("payload_kg", "payload_kg")):
        if key in run and name not in metrics:
            metrics[name] = run[key]
    return metrics


def _last_finite(values) -> float:
    v = np.asarray(values, dtype=float)
    ok = np.flatnonzero(~np.isnan(v))
    return float(v[ok[-1]]) if ok.size else math.nan
