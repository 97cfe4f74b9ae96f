"""Time series of a run from its recording (rosbag2-layout MCAP), without rclpy.

:func:`series_from_recording` reads a recording in one pass through :class:`~circhyd_ros.bag.BagReader`
and returns the series of :data:`circhyd_ros.core.closed_loop.SERIES` it holds, aligned on the
sample stamp (header stamp of the JointState topics, ``stamp_sec``/``stamp_nanosec`` of the
labelled Float64MultiArray topics) and kept as float64 arrays: measured_joint_states ->
measured_angle; joint_states -> x1..x3; reference; controller/diagnostics -> command and the
control terms; plant/ground_truth -> the true state; valve_command (no stamp) -> command by log
time when there are no diagnostics; ``reevaluated/...`` with ``reevaluated=True``.  A sample a
topic lacks is NaN (``Recording.present``).  A damaged file raises :class:`PartialRecordingError`
unless ``allow_partial``; other unusable files :class:`RecordingError`, naming the file.
"""
from __future__ import annotations

import math
from array import array
from pathlib import Path
from typing import Any, Collection, Mapping, Sequence

import numpy as np

from ..bag.decode import (FixedLayout, UndecodableChannel, array_labels, float64_layout, joint_state_layout,
                          labelled_array_layout, message_decoder)
from ..bag.reader import BagNotFoundError, BagReader, BagReadError, ChannelInfo, ReadReport, bag_files
from ..core.params import PlantParameters
from ..core.reference import Trajectory
from ..topics import (CONTROLLER_DIAGNOSTICS, DIAGNOSTIC_FIELDS, GROUND_TRUTH, GROUND_TRUTH_FIELDS,
                      JOINT_STATES, MEASURED_JOINT_STATES, REFERENCE, VALVE_COMMAND, normalize_namespace)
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
#: The run-metadata key of the valve limit (V), as :func:`circhyd_ros.ros.series_recording.run_custom_data`
#: records it.
VALVE_LIMIT_KEY = "plant.valve_limit"
JOINT_STATE_TYPE = "sensor_msgs/msg/JointState"
FLOAT64_TYPE = "std_msgs/msg/Float64"


class RecordingError(ValueError):
    """A file that is not a readable recording of circhyd_ros topics; the message names the file."""


class PartialRecordingError(RecordingError):
    """A truncated recording, or one with damaged chunks (the message says where and what)."""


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
        The file ended before its footer.
    damage : list[str]
        Per damaged file, what was not read (truncation, skipped chunks); empty for a whole file.
    notes : list[str]
        Human-readable remarks: damage, duplicate stamps, fallbacks used.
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
        self.damage: list[str] = []
        self.notes: list[str] = []

    @property
    def valve_limit(self) -> float:
        """The valve limit recorded in the run metadata, else plant.valve_limit's default."""
        return valve_limit(self)


def valve_limit(series: Mapping[str, Any]) -> float:
    """The ``plant.valve_limit`` (V) a :class:`Recording`'s run metadata holds, else the
    parameter's default (a recording made elsewhere, e.g. by rosbag2)."""
    run = getattr(series, "run", None) or {}
    try:
        value = float(run[VALVE_LIMIT_KEY])
    except (KeyError, TypeError, ValueError):
        return PlantParameters().valve_limit
    return value if math.isfinite(value) and value > 0.0 else PlantParameters().valve_limit


# ---------------------------------------------------------------------------------------------
# Reading records


#: Initial capacity (values) of a topic's series; it doubles as rows arrive.
FIRST_CAPACITY = 4096


class _Column:
    """One series of a topic, appended block by block into one array grown in place
    (``ndarray.resize``: a large buffer is remapped, not copied, and pages not yet written
    cost no memory), so that a long recording's series take their own size once, with no
    blocks to join at the end."""

    __slots__ = ("size", "_buffer")

    def __init__(self, dtype: type) -> None:
        self.size = 0
        self._buffer = np.empty(0, dtype)

    def extend(self, values: np.ndarray) -> None:
        n = values.size
        if self.size + n > self._buffer.size:
            self._buffer.resize(max(2 * self._buffer.size, self.size + n, FIRST_CAPACITY), refcheck=False)
        self._buffer[self.size:self.size + n] = values
        self.size += n

    def extend_nan(self, n: int) -> None:
        self.extend(np.full(n, np.nan))

    def slice(self, start: int, stop: int) -> np.ndarray:
        """A copy of values ``start:stop`` (no view may outlive a resize)."""
        return self._buffer[start:stop].copy()

    def take(self) -> np.ndarray:
        """The values as one array, without a copy; the column is empty afterwards."""
        out, self._buffer = self._buffer, np.empty(0, self._buffer.dtype)
        out.resize(self.size, refcheck=False)
        self.size = 0
        return out


class _Topic:
    """Samples of one topic in arrival order: stamps (ns), log times (ns) and named float64
    values, each a :class:`_Column`; rows are added one at a time or a block at once.  Only what
    the alignment needs is kept: the ``keep`` names less those :meth:`drop` ped, stamps if
    ``stamped`` (not for valve_command), log times while ``timed`` (the valve commands and the
    topic they are matched against), nothing after :meth:`discard`.  A topic given an ``anchor``
    (its namespace's first stamped topic) holds no stamps of its own while they equal the
    anchor's first rows (the usual case: every topic carries the sample stamps), only the few
    blocks not yet compared."""

    def __init__(self, keep: frozenset[str] | None = None, stamped: bool = True,
                 anchor: "_Topic | None" = None) -> None:
        self.keep = keep                 # the value names kept (None: all)
        self.stamped = stamped
        self.rows = 0
        self.discarded = False
        self._anchor = anchor if stamped else None
        self._stamps = _Column(np.int64) if stamped and self._anchor is None else None
        self._pending: list[np.ndarray] = []     # stamps not yet compared with the anchor's
        self._shared = 0                         # rows whose stamps equal the anchor's
        self._log_times: _Column | None = _Column(np.int64)
        self._values: dict[str, _Column] = {}
        self._dropped: set[str] = set()
        self._final: tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]] | None = None
        self._names: tuple[str, ...] | None = None
        self._one_stamps = array("q")
        self._one_log_times = array("q")
        self._one_columns: list[array] = []

    @property
    def timed(self) -> bool:
        return self._log_times is not None

    @timed.setter
    def timed(self, value: bool) -> None:
        if not value:
            self._log_times = None

    def has(self, name: str) -> bool:
        """Whether rows with series ``name`` were kept."""
        return name in self._values

    def drop(self, name: str) -> None:
        """Stop keeping series ``name`` (and forget what was kept)."""
        self._values.pop(name, None)
        self._dropped.add(name)

    def discard(self) -> None:
        """Keep nothing more of this topic (its rows are still counted)."""
        self.discarded = True
        self._values, self._log_times, self._stamps, self._anchor, self._pending = {}, None, None, None, []

    def add(self, stamp: int, log_time: int, names: tuple[str, ...], values: Sequence[float]) -> None:
        if self.keep is not None:
            kept = [(n, v) for n, v in zip(names, values) if n in self.keep]
            names, values = tuple(n for n, _ in kept), [v for _, v in kept]
        if names != self._names:
            self.flush()
            self._names = names
            self._one_columns = [array("d") for _ in names]
        self._one_stamps.append(stamp)
        self._one_log_times.append(log_time)
        for column, value in zip(self._one_columns, values):
            column.append(value)

    def add_block(self, stamps: np.ndarray, log_times: np.ndarray, values: dict[str, np.ndarray]) -> None:
        self.flush()
        n = log_times.size
        if not n:
            return
        if self.discarded:
            self.rows += n
            return
        keep, dropped = self.keep, self._dropped
        values = {k: v for k, v in values.items() if (keep is None or k in keep) and k not in dropped}
        for name, column in self._values.items():
            if name not in values:
                column.extend_nan(n)
        for name, v in values.items():
            column = self._values.get(name)
            if column is None:
                column = self._values[name] = _Column(np.float64)
                column.extend_nan(self.rows)
            column.extend(v)
        if self._log_times is not None:
            self._log_times.extend(log_times)
        if self._stamps is not None:
            self._stamps.extend(stamps)
        elif self._anchor is not None:
            self._pending.append(stamps)
            self._compare(final=False)
        self.rows += n

    def flush(self) -> None:
        if self._names is not None and len(self._one_stamps):
            names, columns = self._names, self._one_columns
            stamps = np.frombuffer(self._one_stamps, dtype=np.int64)
            log_times = np.frombuffer(self._one_log_times, np.int64)
            self._names = None
            self.add_block(stamps, log_times, {n: np.frombuffer(c, dtype=np.float64) for n, c in zip(names, columns)})
        self._names, self._one_stamps, self._one_log_times, self._one_columns = None, array("q"), array("q"), []

    # -- stamps shared with the anchor ----------------------------------------------------------
    def _anchor_stamps(self, start: int, stop: int) -> np.ndarray | None:
        """The anchor's stamps ``start:stop``, None while it has fewer rows."""
        anchor = self._anchor
        if anchor._final is not None:
            return anchor._final[0][start:stop] if stop <= anchor._final[0].size else None
        return anchor._stamps.slice(start, stop) if stop <= anchor._stamps.size else None

    def _compare(self, final: bool) -> None:
        """Compare the pending stamps with the anchor's, as far as it has them; at the first
        difference (or, when ``final``, rows the anchor lacks) the topic keeps its own stamps."""
        while self._pending:
            stamps = self._pending[0]
            theirs = self._anchor_stamps(self._shared, self._shared + stamps.size)
            if theirs is None and not final:
                return
            if theirs is None or not np.array_equal(theirs, stamps):
                own = _Column(np.int64)
                if self._shared:
                    own.extend(self._anchor_stamps(0, self._shared))
                for block in self._pending:
                    own.extend(block)
                self._stamps, self._anchor, self._pending = own, None, []
                return
            self._shared += stamps.size
            self._pending.pop(0)

    def clear(self) -> None:
        self._final, self._values = None, {}

    def arrays(self) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
        """(stamps, log_times, values by name), NaN where a row lacks a name; stamps or log times
        that were not all kept are empty.  Computed once (the columns are then released)."""
        self.flush()
        if self._final is None:
            empty = np.empty(0, np.int64)
            if self._anchor is not None:
                self._anchor.arrays()
                self._compare(final=True)
            if self._anchor is not None:          # every row's stamp is the anchor's
                stamps = self._anchor._final[0][:self.rows]
            else:
                stamps = self._stamps.take() if self._stamps is not None else empty
            log_times = self._log_times.take() if self._log_times is not None else empty
            values = {}
            for name in list(self._values):
                values[name] = self._values.pop(name).take()
            self._final = (stamps, log_times, values)
        return self._final


_JOINT_STATE_SERIES = {MEASURED_JOINT_STATES: ("measured_angle",), JOINT_STATES: ("x1", "x2", "x3"),
                       REFERENCE: ("reference", "reference_velocity", "reference_acceleration")}


class _Channel:
    """Decodes one recorded channel of a circhyd_ros topic into its :class:`_Topic`: blocks of
    messages laid out alike through a :class:`FixedLayout`, any other message one by one."""

    def __init__(self, ch: ChannelInfo, where: tuple[str, str], topic: _Topic, notes: list[str]):
        self.ch, (self.ns, self.name), self.topic, self.notes = ch, where, topic, notes
        self.base = _base(self.name)
        self.count = 0
        self.decode_failures = 0
        self._decoder = None
        self._undecodable = False
        self._layouts: dict[int, FixedLayout | None] = {}
        keep = topic.keep               # the layout fields read: the stamp and the kept series'
        if keep is None:
            self._fields = None
        elif self.base in _JOINT_STATE_SERIES:
            self._fields = {"sec", "nanosec"} | {array for series, array in zip(
                _JOINT_STATE_SERIES[self.base], ("position", "velocity", "effort")) if series in keep}
        else:
            self._fields = {"stamp_sec", "stamp_nanosec", "data"} | set(keep)

    def add_batch(self, log_times: np.ndarray, rows: np.ndarray) -> None:
        self.count += log_times.size
        size = rows.shape[1]
        if size not in self._layouts:
            self._layouts[size] = self._learn(rows[0])
        layout = self._layouts[size]
        if layout is None:
            slow = range(log_times.size)
        else:
            ok = layout.matches(rows)
            every = bool(ok.all())
            self._add_fixed(log_times if every else log_times[ok],
                            layout.values(rows if every else rows[ok], self._fields))
            slow = () if every else np.flatnonzero(~ok)
        for i in slow:
            self._add_one(rows[i].tobytes(), int(log_times[i]))

    # -- learning a layout, and the block path --------------------------------------------------
    def _learn(self, row: np.ndarray) -> FixedLayout | None:
        data = row.tobytes()
        if self.base in _JOINT_STATE_SERIES:
            return joint_state_layout(data) if self.ch.type == JOINT_STATE_TYPE else None
        if self.base == VALVE_COMMAND:
            return float64_layout(data) if self.ch.type == FLOAT64_TYPE else None
        msg = self._decoded(data)
        names = None if msg is None else self._array_names(msg)
        return None if names is None else labelled_array_layout(data, msg, names)

    def _add_fixed(self, log_times: np.ndarray, values: dict[str, np.ndarray]) -> None:
        if self.base in _JOINT_STATE_SERIES:
            stamps = values["sec"].astype(np.int64) * 1_000_000_000 + values["nanosec"].astype(np.int64)
            nan = np.full(log_times.size, np.nan)
            columns = {series: values.get(array, nan) for series, array in
                       zip(_JOINT_STATE_SERIES[self.base], ("position", "velocity", "effort"))}
            self.topic.add_block(stamps, log_times, columns)
        elif self.base == VALVE_COMMAND:
            self.topic.add_block(np.full(log_times.size, -1, dtype=np.int64), log_times,
                                 {"command": values["data"]})
        else:
            self._add_array_rows(values, log_times)

    def _add_array_rows(self, values: dict[str, np.ndarray], log_times: np.ndarray) -> None:
        """Rows of a labelled array: the sample stamp from stamp_sec, stamp_nanosec (rows without
        a finite one are left out)."""
        values = dict(values)
        sec, nanosec = values.pop("stamp_sec", None), values.pop("stamp_nanosec", None)
        if sec is None or nanosec is None:
            return
        ok = np.isfinite(sec) & np.isfinite(nanosec) & (np.abs(sec) < 2.0 ** 33) & (np.abs(nanosec) < 2.0 ** 40)
        stamps = np.round(sec[ok]).astype(np.int64) * 1_000_000_000 + np.round(nanosec[ok]).astype(np.int64)
        self.topic.add_block(stamps, log_times[ok], {n: v[ok] for n, v in values.items()})

    # -- one message at a time: the generic decoder ----------------------------------------------
    def _decoded(self, data: bytes):
        if self._undecodable:
            return None
        if self._decoder is None:
            try:
                self._decoder = message_decoder(self.ch)
            except UndecodableChannel as exc:
                self._undecodable = True
                self.notes.append(f"{exc}; skipped")
                return None
        try:
            return self._decoder(data)
        except Exception:  # noqa: BLE001 - one bad message must not end the report
            self.decode_failures += 1
            return None

    def _array_names(self, msg) -> list[str] | None:
        names = array_labels(msg) or list(DIAGNOSTIC_FIELDS if self.base == CONTROLLER_DIAGNOSTICS
                                          else GROUND_TRUTH_FIELDS)
        return names if len(names) == len(msg.data) else None

    def _add_one(self, data: bytes, log_time: int) -> None:
        msg = self._decoded(data)
        if msg is None:
            return
        if self.base in _JOINT_STATE_SERIES:
            series = _JOINT_STATE_SERIES[self.base]
            self.topic.add(_stamp_ns(msg.header.stamp), log_time, series,
                           [_first(a) for a in (msg.position, msg.velocity, msg.effort)[:len(series)]])
        elif self.base == VALVE_COMMAND:
            self.topic.add(-1, log_time, ("command",), (float(msg.data),))
        else:
            names = self._array_names(msg)
            if names is not None:
                self._add_array_rows({n: np.asarray([float(v)]) for n, v in zip(names, msg.data)},
                                     np.asarray([log_time], dtype=np.int64))


def _stamp_ns(header_stamp) -> int:
    return int(header_stamp.sec) * 1_000_000_000 + int(header_stamp.nanosec)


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
    try:
        return bag_files(path)
    except BagReadError as exc:
        raise RecordingError(str(exc)) from None


def _topic(topics: dict[tuple[str, str], _Topic], where: tuple[str, str], keep: frozenset[str] | None,
           reevaluated: bool) -> _Topic:
    """The :class:`_Topic` of ``where`` (namespace, name); log times are kept for the valve
    commands and measured_joint_states, and for the others only while a namespace has no
    measured_joint_states (which is then what commands are matched against by log time).  The
    commands and diagnostics :func:`_align` will not show (the re-evaluated ones, or the recorded
    ones when ``reevaluated``) keep their stamps only."""
    topic = topics.get(where)
    if topic is None:
        ns, name = where
        stamped = _base(name) != VALVE_COMMAND
        if _base(name) in (VALVE_COMMAND, CONTROLLER_DIAGNOSTICS) and (_base(name) != name) != reevaluated:
            keep = frozenset()
        anchor = next((t for (other_ns, _), t in topics.items() if other_ns == ns and t.stamped), None)
        topic = topics[where] = _Topic(keep, stamped=stamped, anchor=anchor)
        if name == MEASURED_JOINT_STATES:
            for (other_ns, other), t in topics.items():
                if other_ns == ns and other not in (MEASURED_JOINT_STATES,) and _base(other) != VALVE_COMMAND:
                    t.timed = False
        elif stamped and (ns, MEASURED_JOINT_STATES) in topics:
            topic.timed = False
    return topic


#: (topic, series, its copy's topic): :func:`_align` takes the copy only when the topic lacks the series.
_COPIES = tuple((REFERENCE, key, CONTROLLER_DIAGNOSTICS)
                for key in ("reference", "reference_velocity", "reference_acceleration")) + (
    (MEASURED_JOINT_STATES, "measured_angle", GROUND_TRUTH),)


def _supersede(topics: dict[tuple[str, str], _Topic], ns: str, reevaluated: bool) -> None:
    """Stop keeping what :func:`_align` will not use, as soon as what it uses instead is there:
    the copies of :data:`_COPIES`, and the valve commands (and with them every log time) once
    the diagnostics hold the command."""
    prefix = f"{REEVALUATED}/" if reevaluated else ""
    for first, key, copy in _COPIES:
        used = topics.get((ns, first))
        other = topics.get((ns, prefix + copy if copy == CONTROLLER_DIAGNOSTICS else copy))
        if used is not None and other is not None and used.has(key) and other.has(key):
            other.drop(key)
    diagnostics = topics.get((ns, prefix + CONTROLLER_DIAGNOSTICS))
    if diagnostics is not None and diagnostics.has("command"):
        for (other_ns, name), t in topics.items():
            if other_ns == ns:
                t.timed = False
                if name == prefix + VALVE_COMMAND and not t.discarded:
                    t.discard()


def _read_file(path: Path, topics: dict[tuple[str, str], _Topic], rec: "Recording",
               keep: frozenset[str] | None = None, reevaluated: bool = False) -> ReadReport:
    """Decode the circhyd_ros topics of one MCAP file into ``topics``, in one pass; its read report."""
    try:
        reader = BagReader(path, scan=False)
    except BagNotFoundError:
        raise RecordingError(f"{path}: no such file") from None
    except BagReadError as exc:
        text = str(exc)
        raise RecordingError(text if text.startswith(f"{path}: ") else f"{path}: {text}") from None
    channels: dict[int, _Channel | None] = {}
    counts = rec.message_counts
    try:
        for ch, log_times, rows in reader.batches():
            handler = channels.get(ch.id, False)
            if handler is False:
                where = _split_topic(ch.topic)
                handler = channels[ch.id] = None if where is None else _Channel(
                    ch, where, _topic(topics, where, keep, reevaluated), rec.notes)
            if handler is None:
                counts[ch.topic] = counts.get(ch.topic, 0) + log_times.size
            else:
                handler.add_batch(log_times, rows)
                _supersede(topics, handler.ns, reevaluated)
    except OSError as exc:
        raise RecordingError(f"{path}: cannot be read ({exc.strerror or exc})") from None
    for handler in channels.values():
        if handler is not None:
            counts[handler.ch.topic] = counts.get(handler.ch.topic, 0) + handler.count
            if handler.decode_failures:
                rec.notes.append(f"{handler.ch.topic}: {handler.decode_failures} message(s) could not be "
                                 "decoded, left out")
    for name, record in reader.metadata().items():
        rec.metadata[name] = record
    return reader.report


# ---------------------------------------------------------------------------------------------
# Alignment


def _choose_namespace(path: Path, topics: dict, namespace: str | None) -> str:
    found = sorted({ns for ns, _ in topics})
    if namespace is not None:
        try:
            want = normalize_namespace(namespace)
        except ValueError as exc:
            raise RecordingError(f"{path}: {exc}") from None
        if want not in found:
            shown = ", ".join(repr(n or "/") for n in found) or "none"
            raise RecordingError(f"{path}: no circhyd_ros topics under namespace {want or '/'!r} "
                                 f"(namespaces with circhyd_ros topics: {shown})")
        return want
    stamped = sorted({ns for ns, name in topics if _base(name) != VALVE_COMMAND})
    if len(stamped) > 1:
        raise RecordingError(f"{path}: circhyd_ros topics under several namespaces "
                             f"({', '.join(n or '/' for n in stamped)}); choose one with namespace=")
    if stamped:
        return stamped[0]
    return found[0]


def _file_on_grid(name: str, stamps: np.ndarray, values: dict[str, np.ndarray], grid: np.ndarray,
                  rec: Recording) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """A topic's values on the sample grid (NaN where it has no sample) and which samples it had.

    A message repeating a sample stamp with the same values (a lock-step start re-sends sample 0
    until the loop answers it) is counted once; with other values, the last one is used."""
    n = grid.size
    if stamps.size == n and np.array_equal(stamps, grid):      # every sample once, in order: as it is
        return np.ones(n, dtype=bool), values
    index = np.searchsorted(grid, stamps)
    present = np.zeros(n, dtype=bool)
    present[index] = True
    order = np.argsort(index, kind="stable")
    repeats = np.flatnonzero(index[order][1:] == index[order][:-1])
    copies = duplicates = 0
    if repeats.size:
        names = list(values)
        for j in repeats:
            a, b = order[j], order[j + 1]
            if all(_same(values[k][a], values[k][b]) for k in names):
                copies += 1
            else:
                duplicates += 1
    if copies:
        rec.notes.append(f"{name}: {copies} identical copies of a sample (a lock-step start re-sends "
                         "sample 0 until the loop answers it), counted once")
    if duplicates:
        rec.notes.append(f"{name}: {duplicates} messages repeat a sample stamp; the last one is used")
    last = order[np.r_[np.flatnonzero(index[order][1:] != index[order][:-1]), order.size - 1]] if order.size \
        else order
    columns = {}
    for key, v in values.items():
        col = np.full(n, np.nan)
        col[index[last]] = v[last]
        columns[key] = col
    return present, columns


def _sample_grid(stamps: list[np.ndarray]) -> np.ndarray:
    """Every sample stamp of the topics, sorted, once (topics that hold the same stamps, the
    usual case, cost no copy)."""
    grid = None
    for s in stamps:
        if grid is not None and s.size == grid.size and np.array_equal(s, grid):
            continue
        if grid is None and s.size and np.all(s[1:] > s[:-1]):
            grid = s
            continue
        grid = np.unique(s) if grid is None else np.union1d(grid, s)
    return grid


def _align(topics: dict, ns: str, rec: Recording, reevaluated: bool) -> None:
    entries = {name: topics[(n, name)].arrays() for (n, name) in topics if n == ns}
    diagnostics, command = CONTROLLER_DIAGNOSTICS, VALVE_COMMAND
    if reevaluated:
        diagnostics, command = f"{REEVALUATED}/{CONTROLLER_DIAGNOSTICS}", f"{REEVALUATED}/{VALVE_COMMAND}"
        if diagnostics not in entries and command not in entries:
            raise RecordingError(f"{rec.path}: no re-evaluated commands ({ns}/{REEVALUATED}/{VALVE_COMMAND} or "
                                 f"{ns}/{diagnostics}); run reevaluate on it first")
    elif any(name.startswith(REEVALUATED + "/") for name in entries):
        rec.notes.append("the recording also holds re-evaluated commands (reevaluated/...): shown are the "
                         "recorded ones; ask for reevaluated=True (report --reevaluated) for the others")
    stamped = [name for name in entries if _base(name) != VALVE_COMMAND and entries[name][0].size]
    if not stamped:
        raise RecordingError(f"{rec.path}: no stamped circhyd_ros topic (measured_joint_states, joint_states, "
                             f"reference, controller/diagnostics, plant/ground_truth) to align samples on")
    grid = _sample_grid([entries[name][0] for name in stamped])
    out: dict[tuple[str, str], np.ndarray] = {}
    for name in stamped:
        stamps, log_times, values = entries[name]
        rec.present[name], columns = _file_on_grid(name, stamps, values, grid, rec)
        entries[name] = (stamps, log_times, {})        # the raw values are no longer needed
        topics[(ns, name)].clear()
        for key, col in columns.items():
            out.setdefault((name, key), col)
    origin = _origin(rec.run, int(grid[0]))
    time = (grid - origin).astype(float)
    time *= 1e-9                                      # in place: one series' memory, not three
    rec["time"] = time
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
    if "command" not in rec and command in entries and "command" in entries[command][2]:
        rec["command"] = _commands_by_log_time(entries, command, grid)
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


def _commands_by_log_time(entries: dict, topic: str, grid: np.ndarray) -> np.ndarray:
    """Each valve_command to the latest sample whose measurement was logged at or before it."""
    command = np.full(grid.size, np.nan)
    anchor = next((entries[name] for name in (MEASURED_JOINT_STATES, GROUND_TRUTH, JOINT_STATES, REFERENCE,
                                              CONTROLLER_DIAGNOSTICS) if name in entries and entries[name][1].size),
                  None)
    if anchor is None:
        return command
    stamps, logs = anchor[0], anchor[1]
    by_log = np.lexsort((stamps, logs))                  # sorted by log time, then stamp
    logs, stamps = logs[by_log], stamps[by_log]
    _, cmd_logs, cmd_values = entries[topic]
    order = np.argsort(cmd_logs, kind="stable")
    j = np.searchsorted(logs, cmd_logs[order], side="right") - 1
    keep = j >= 0
    targets = np.searchsorted(grid, stamps[j[keep]])
    values = cmd_values["command"][order][keep]
    _, first_from_end = np.unique(targets[::-1], return_index=True)
    last = targets.size - 1 - first_from_end                 # a sample's latest command wins
    command[targets[last]] = values[last]
    return command


# ---------------------------------------------------------------------------------------------


def series_from_recording(path: str | Path, namespace: str | None = None, reevaluated: bool = False, *,
                          allow_partial: bool = False, series: Collection[str] | None = None) -> Recording:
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
    allow_partial : bool
        Use what is readable of a truncated file or one with damaged chunks (``truncated``
        and ``damage`` then say what was left out) instead of raising :class:`PartialRecordingError`.
    series : collection of str, optional
        Keep only these series (and ``time``, ``stamp_ns``): less memory for a long recording.
        The samples are those of every stamped topic all the same.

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
        with them under several namespaces and no ``namespace`` given;
        :class:`PartialRecordingError` for a damaged one without ``allow_partial``.
    """
    path = Path(path)
    if not path.exists():
        raise RecordingError(f"{path}: no such file")
    keep = None if series is None else frozenset(series)
    rec = Recording()
    rec.path = path
    topics: dict[tuple[str, str], _Topic] = {}
    for file in _mcap_files(path):
        report = _read_file(file, topics, rec, keep, reevaluated)
        if not report.ok:
            rec.truncated |= not report.complete
            rec.damage.append(f"{file}: {report.damage()}")
    if rec.damage and not allow_partial:
        raise PartialRecordingError("; ".join(rec.damage))
    rec.notes[:0] = [f"{line}; using what was readable" for line in rec.damage]
    rec.run = _run_metadata(rec.metadata)
    if not any(t.rows for t in topics.values()):
        held = ", ".join(sorted(rec.message_counts)) or "no messages at all"
        state = " (damaged: see above)" if rec.damage else ""
        raise RecordingError(f"{path}: no circhyd_ros topics in the recording{state}; it holds {held}")
    rec.namespace = _choose_namespace(path, topics, namespace)
    _align(topics, rec.namespace, rec, reevaluated)
    return rec


def angle_for_metrics(series: Mapping[str, np.ndarray]) -> tuple[str, np.ndarray]:
    """The true angle if recorded, else the measured one, else x1: (series name, values)."""
    for name in ("angle", "measured_angle", "x1"):
        if name in series:
            return name, np.asarray(series[name], dtype=float)
    raise RecordingError("the recording holds no joint angle (plant/ground_truth, measured_joint_states "
                         "or joint_states)")


#: Why a metric is missing, by what the recording lacks.
_NO_REFERENCE = ("no reference recorded (topics reference, controller/diagnostics): "
                 "give the controller's parameter file (report --reference-params FILE)")
_NO_COMMAND = "no valve command recorded (topics valve_command, controller/diagnostics)"
_NO_ANGLE = "no joint angle recorded (plant/ground_truth, measured_joint_states, joint_states)"
_NO_ESTIMATE = "needs both measured_joint_states and the filter's joint_states"
TRACKING_KEYS = ("max_abs_error_deg", "rms_error_deg", "iae_deg_s")
COMMAND_KEYS = ("rms_u_v", "max_abs_u_v", "saturation_fraction", "chattering_v_per_step")
ESTIMATE_KEYS = ("estimate_residual_rms_deg", "estimate_residual_max_deg")


def with_reference(series: Recording, trajectory: Trajectory) -> Recording:
    """``series`` with ``reference`` theta_d from ``trajectory`` (what the controller was given,
    :func:`~circhyd_ros.core.reference.trajectory_from_params`), on the controller's time
    origin: its first estimate (joint_states), else the first sample.  A recorded reference is
    replaced (``notes`` says so)."""
    t = np.asarray(series["time"], dtype=float)
    x1 = series.get("x1")
    first = np.flatnonzero(~np.isnan(np.asarray(x1, dtype=float))) if x1 is not None else np.arange(t.size)
    t0 = t[first[0]] if first.size else t[0]
    if "reference" in series:
        series.notes.append("the recorded reference replaced by the one given")
    series["reference"] = np.array([trajectory.sample(max(0.0, float(tk - t0))).angle for tk in t])
    series.sources["reference"] = "given reference"
    return series


def _present(series: Mapping[str, np.ndarray], *names: str) -> np.ndarray:
    """Samples where every series ``names`` was received (NaN-free where presence is unknown)."""
    present = getattr(series, "present", None) or {}
    sources = getattr(series, "sources", None) or {}
    keep = np.ones(np.asarray(series["time"]).size, dtype=bool)
    for name in names:
        source = sources.get(name, "")
        keep &= present[source] if present and source in present else ~np.isnan(np.asarray(series[name], float))
    return keep


def _rows(mask: np.ndarray) -> slice | np.ndarray:
    """``mask`` as an index: every row as a slice (a view, not a copy of the series)."""
    return slice(None) if mask.all() else mask


def recording_metrics(series: Mapping[str, np.ndarray], valve_limit_v: float | None = None,
                      window_start: float | None = None) -> dict[str, Any]:
    """:func:`~circhyd_ros.core.metrics.tracking_metrics` of a recording's series, or as much
    of them as it holds.

    The error uses the true angle (plant/ground_truth) when recorded, else the measured angle
    (``angle_source`` says which).  Samples that lack the reference, the angle or the command
    are left out (``samples_missing`` counts them).  A recording without a reference (what a
    rig records: measured_joint_states, joint_states, valve_command) gets the command metrics
    and ``not_computed`` {metric: why}; see :func:`with_reference`.  Also the filter's
    :func:`~circhyd_ros.core.metrics.estimate_metrics` when measured_angle and x1 were recorded.
    ``valve_limit_v`` defaults to the run metadata's, else 10 V.  Adds ``phi_hat_final`` and
    ``k_fs_final`` when the diagnostics were recorded, and ``duration_s``.
    """
    from ..core.metrics import command_metrics, estimate_metrics, tracking_metrics

    try:
        source, angle = angle_for_metrics(series)
    except RecordingError:
        source, angle = None, None
    not_computed: dict[str, str] = {}
    if "reference" not in series or angle is None:
        not_computed.update(dict.fromkeys(TRACKING_KEYS, _NO_REFERENCE if angle is not None else _NO_ANGLE))
    if "command" not in series:
        not_computed.update(dict.fromkeys(COMMAND_KEYS, _NO_COMMAND))
        not_computed.update({k: v for k, v in dict.fromkeys(TRACKING_KEYS, _NO_COMMAND).items()
                             if k not in not_computed})
    if "command" not in series and not ("measured_angle" in series and "x1" in series):
        raise RecordingError("nothing to report: the recording holds no reference, no valve command "
                             "(controller/diagnostics or valve_command) and no estimate (joint_states) to "
                             "compare with the measurement")
    t = np.asarray(series["time"], dtype=float)
    limit = valve_limit(series) if valve_limit_v is None else float(valve_limit_v)
    metrics: dict[str, Any] = {}
    if not any(k in not_computed for k in TRACKING_KEYS):
        keep = _present(series, "reference", source, "command")
        if not keep.any():
            raise RecordingError("no sample holds the reference, the angle and the command together")
        rows = _rows(keep)
        metrics.update(tracking_metrics(t[rows], np.asarray(series["reference"], float)[rows], angle[rows],
                                        np.asarray(series["command"], float)[rows], limit, window_start))
        metrics["samples_missing"] = int((~keep).sum())
    elif "command" in series:
        keep = _present(series, "command")
        if not keep.any():
            raise RecordingError("no sample holds a valve command")
        rows = _rows(keep)
        metrics.update(command_metrics(t[rows], np.asarray(series["command"], float)[rows], limit, window_start))
        metrics["samples_missing"] = int((~keep).sum())
    if "measured_angle" in series and "x1" in series:
        both = _present(series, "measured_angle", "x1")
        if both.any():
            rows = _rows(both)
            metrics.update(estimate_metrics(t[rows], np.asarray(series["measured_angle"], float)[rows],
                                            np.asarray(series["x1"], float)[rows],
                                            metrics.get("window_start_s", window_start)))
            metrics.setdefault("window_start_s", float(t[rows][0]) if window_start is None else window_start)
            metrics.setdefault("samples", int(both.sum()))
    else:
        not_computed.update(dict.fromkeys(ESTIMATE_KEYS, _NO_ESTIMATE))
    metrics["angle_source"] = source
    metrics["not_computed"] = not_computed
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
