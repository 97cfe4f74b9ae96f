"""rosbag2-compatible MCAP writing: :class:`McapBagWriter` (synchronous) and :class:`ThreadedBagWriter`.

What goes into the file is what rosbag2's MCAP storage plugin (Jazzy) writes:

* header profile ``ros2``; the library string names this package and mcap-python;
* one schema per message type, named ``pkg/msg/Type``, encoding ``ros2msg`` (text from
  :func:`~circhyd_ros.bag.schema.message_definition`); a type whose definition is not installed
  gets rosbag2's empty ``unknown`` definition;
* one channel per topic, message encoding ``cdr``, metadata ``offered_qos_profiles`` (the Jazzy
  string form, :mod:`circhyd_ros.bag.qos`) and ``topic_type_hash`` (``RIHS01_...``);
* messages with log_time = receive time and publish_time = source time (the receive time when
  the source time is unknown);
* a ``rosbag2`` metadata record with ``serialized_metadata`` when the file is opened (no messages
  yet) and again, with the final counts, when it is closed (what rosbag2's SequentialWriter does);
* chunks (768 KiB, libmcap's default that rosbag2 keeps) with message indexes, then the summary:
  schemas, channels, statistics, chunk and metadata indexes, summary offsets.  Chunks carry a
  CRC (rosbag2 leaves it 0): a reader can tell a damaged chunk from a good one.

Durability (:class:`ThreadedBagWriter`): the file descriptor is unbuffered, so each chunk goes to
the operating system the moment it is complete; the writer thread also closes the open chunk
every ``flush_interval`` seconds (default 0.5 s).  After a SIGKILL every complete chunk is
readable and the loss is bounded by the messages received in the last ``flush_interval``
seconds plus those still queued (the queue is drained continuously; it is milliseconds deep
unless the disk stalls).  ``fsync=True`` also forces each flushed chunk to the disk (for power
loss, not needed against SIGKILL).
"""
from __future__ import annotations

import collections
import errno
import os
import threading
import time
from dataclasses import dataclass, field
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any, Iterable, Mapping

from mcap.writer import CompressionType, IndexType, Writer

from . import metadata as bag_info
from . import qos as qos_yaml
from .schema import DefinitionNotFoundError, message_definition, type_hash

PROFILE = "ros2"
MESSAGE_ENCODING = "cdr"
#: libmcap's default chunk size, which rosbag2's MCAP plugin keeps.
DEFAULT_CHUNK_SIZE = 768 * 1024
#: Seconds after which the writer thread closes the open chunk (the SIGKILL loss bound).
DEFAULT_FLUSH_INTERVAL = 0.5
#: Messages the writer thread's queue holds (about 30 s of the 1 kHz graph's ~7 topics).
DEFAULT_QUEUE_SIZE = 200_000
COMPRESSIONS = {"none": CompressionType.NONE, "zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4}


def _version(dist: str) -> str:
    try:
        return version(dist)
    except PackageNotFoundError:
        return "unknown"


LIBRARY = f"circhyd_ros (mcap-python {_version('mcap')}; rosbag2_storage_mcap layout)"


class BagError(Exception):
    """Base of the recording errors; the message is meant for the user as is."""


class BagWriteError(BagError):
    """The recording cannot be written (unwritable path, full disk, closed writer...)."""


def describe_os_error(path: Path | str, exc: OSError, doing: str = "write") -> str:
    """A one-line reason for an OSError on ``path``."""
    reason = exc.strerror or str(exc)
    if exc.errno == errno.ENOSPC:
        reason = "no space left on the device (disk full)"
    elif exc.errno == errno.EDQUOT:
        reason = "disk quota exceeded"
    elif exc.errno in (errno.EACCES, errno.EPERM, errno.EROFS):
        reason = f"{reason} (not writable)"
    return f"cannot {doing} recording {path}: {reason}"


class _DirectFile:
    """Unbuffered binary file: every write goes to the OS at once (``os.write`` loop)."""

    def __init__(self, path: Path, overwrite: bool):
        flags = os.O_WRONLY | os.O_CREAT | (os.O_TRUNC if overwrite else os.O_EXCL)
        self.fd = os.open(path, flags | getattr(os, "O_CLOEXEC", 0), 0o644)
        self.pos = 0

    def write(self, data) -> int:
        view = memoryview(data)
        while view:
            n = os.write(self.fd, view)
            if n <= 0:  # pragma: no cover - os.write raises instead
                raise OSError(errno.EIO, "short write")
            view = view[n:]
            self.pos += n
        return len(data)

    def tell(self) -> int:
        return self.pos

    def flush(self) -> None:
        pass

    def fsync(self) -> None:
        os.fsync(self.fd)

    def close(self) -> None:
        if self.fd >= 0:
            fd, self.fd = self.fd, -1
            os.close(fd)


@dataclass
class TopicRecord:
    """A topic of the recording and what is known about it."""

    name: str
    type: str
    channel_id: int
    offered_qos_profiles: list = field(default_factory=list)
    type_description_hash: str = ""
    serialization_format: str = MESSAGE_ENCODING
    schema_encoding: str = ""
    message_count: int = 0


@dataclass
class RecordingSummary:
    """What a closed recording holds."""

    path: str
    message_count: int
    counts: dict[str, int]
    dropped: int = 0
    bytes: int = 0
    starting_time_ns: int | None = None
    duration_ns: int = 0
    complete: bool = True
    error: str | None = None


class McapBagWriter:
    """Synchronous rosbag2-layout MCAP writer (not thread-safe; see :class:`ThreadedBagWriter`).

    Parameters
    ----------
    path:
        The ``.mcap`` file; its directory is created.
    compression:
        ``none`` (rosbag2's default), ``zstd`` or ``lz4``: chunk compression.
    chunk_size:
        Uncompressed bytes after which a chunk is closed.
    overwrite:
        Replace an existing file (else :class:`BagWriteError`).
    custom_data:
        rosbag2's ``custom_data`` of the bag information.
    metadata_yaml:
        Also write ``metadata.yaml`` beside the file on close, making its directory a rosbag2
        bag directory (``ros2 bag info DIR``); not over another bag's (:attr:`metadata_yaml_path`
        is then None).
    """

    def __init__(self, path: str | os.PathLike, *, compression: str = "none", chunk_size: int = DEFAULT_CHUNK_SIZE,
                 overwrite: bool = True, custom_data: Mapping[str, str] | None = None, metadata_yaml: bool = False,
                 fsync: bool = False):
        if compression not in COMPRESSIONS:
            raise ValueError(f"compression must be one of {', '.join(COMPRESSIONS)} (got {compression!r})")
        if not int(chunk_size) > 0:
            raise ValueError(f"chunk_size must be a positive number of bytes (got {chunk_size!r})")
        self.path = Path(path)
        self.compression = compression
        self.chunk_size = int(chunk_size)
        self.overwrite = overwrite
        self.custom_data = dict(custom_data or {})
        self.metadata_yaml = metadata_yaml
        self.metadata_yaml_path: Path | None = None
        self.fsync_on_flush = fsync
        self.topics: dict[str, TopicRecord] = {}
        self._by_channel: dict[int, TopicRecord] = {}
        self._schemas: dict[str, int] = {}
        self._file: _DirectFile | None = None
        self._mcap: Writer | None = None
        self.message_count = 0
        self.start_ns: int | None = None
        self.end_ns: int | None = None
        self.closed = False

    # -- lifecycle -------------------------------------------------------------------------
    def open(self) -> "McapBagWriter":
        """Create the file and write the header and the initial ``rosbag2`` record."""
        try:
            if not self.path.parent.is_dir():
                if self.path.parent.exists():
                    raise NotADirectoryError(errno.ENOTDIR, f"{self.path.parent} is not a directory")
                self.path.parent.mkdir(parents=True, exist_ok=True)
            if self.path.is_dir():
                raise IsADirectoryError(errno.EISDIR, "it is a directory")
            try:
                self._file = _DirectFile(self.path, self.overwrite)
            except FileExistsError:
                raise BagWriteError(f"cannot write recording {self.path}: the file exists "
                                    "(choose another path or allow overwriting)") from None
        except OSError as exc:
            raise BagWriteError(describe_os_error(self.path, exc, "create")) from None
        self._mcap = Writer(self._file, chunk_size=self.chunk_size, compression=COMPRESSIONS[self.compression],
                            index_types=IndexType.ALL, repeat_channels=True, repeat_schemas=True,
                            use_chunking=True, use_statistics=True, use_summary_offsets=True, enable_crcs=True)
        self._guard(lambda: (self._mcap.start(profile=PROFILE, library=LIBRARY), self._write_bag_info()))
        return self

    def __enter__(self):
        return self.open() if self._mcap is None else self

    def __exit__(self, *exc):
        self.close()

    def _guard(self, action):
        try:
            return action()
        except OSError as exc:
            self._abort()
            raise BagWriteError(describe_os_error(self.path, exc)) from None

    def _abort(self) -> None:
        self.closed = True
        if self._file is not None:
            try:
                self._file.close()
            except OSError:
                pass

    # -- content ---------------------------------------------------------------------------
    def add_topic(self, name: str, type_name: str, offered_qos_profiles: Iterable[Mapping[str, Any]] = (), *,
                  serialization_format: str = MESSAGE_ENCODING, type_description_hash: str | None = None,
                  definition: tuple[str, str] | None = None) -> int:
        """Register ``name`` (one schema per type, one channel per topic); its channel id.

        ``definition`` = (encoding, text) overrides the installed one (e.g. copied from another
        recording); ``type_description_hash`` likewise.
        """
        self._check_open()
        if name in self.topics:
            return self.topics[name].channel_id
        profiles = [qos_yaml.normalize(p) for p in offered_qos_profiles]
        if definition is None:
            try:
                definition = message_definition(type_name)
            except (DefinitionNotFoundError, ValueError, RecursionError):
                definition = ("unknown", "")          # rosbag2's empty_message_definition_for
        if type_description_hash is None:
            type_description_hash = type_hash(type_name)
        schema_id = self._schemas.get(type_name)
        if schema_id is None:
            encoding, text = definition
            schema_id = self._guard(lambda: self._mcap.register_schema(type_name, encoding, text.encode()))
            self._schemas[type_name] = schema_id
        meta = {"offered_qos_profiles": qos_yaml.dump_profiles(profiles), "topic_type_hash": type_description_hash}
        channel_id = self._guard(lambda: self._mcap.register_channel(name, serialization_format, schema_id, meta))
        record = TopicRecord(name, type_name, channel_id, profiles, type_description_hash, serialization_format,
                             definition[0])
        self.topics[name] = record
        self._by_channel[channel_id] = record
        return channel_id

    def write(self, channel_id: int, data: bytes, log_time: int, publish_time: int | None = None,
              sequence: int = 0) -> None:
        """One serialized message on a registered channel."""
        record = self._by_channel.get(channel_id)
        if record is None:
            raise KeyError(f"unknown channel id {channel_id}")
        log_time = int(log_time)
        self._guard(lambda: self._mcap.add_message(channel_id, log_time, data,
                                                   log_time if publish_time is None else int(publish_time),
                                                   sequence & 0xFFFFFFFF))
        record.message_count += 1
        self.message_count += 1
        if self.start_ns is None or log_time < self.start_ns:
            self.start_ns = log_time
        if self.end_ns is None or log_time > self.end_ns:
            self.end_ns = log_time

    def flush(self, fsync: bool | None = None) -> None:
        """Close the open chunk and hand everything to the OS (and to the disk with ``fsync``)."""
        self._check_open()

        def act():
            self._mcap.flush()
            if self.fsync_on_flush if fsync is None else fsync:
                self._file.fsync()
        self._guard(act)

    @property
    def bytes_written(self) -> int:
        return self._file.tell() if self._file is not None else 0

    @property
    def duration_ns(self) -> int:
        return 0 if self.start_ns is None else self.end_ns - self.start_ns

    def info(self) -> dict[str, Any]:
        """The bag information (rosbag2 metadata) as it stands."""
        topics = [bag_info.TopicInfo(t.name, t.type, t.serialization_format, t.offered_qos_profiles,
                                     t.type_description_hash, t.message_count)
                  for t in sorted(self.topics.values(), key=lambda t: t.name)]
        return bag_info.bag_metadata(topics, file_name=self.path.name, starting_time_ns=self.start_ns,
                                     duration_ns=self.duration_ns, message_count=self.message_count,
                                     custom_data=self.custom_data)

    def _write_bag_info(self) -> None:
        self._mcap.add_metadata("rosbag2", {"serialized_metadata": bag_info.serialize(self.info())})

    def close(self) -> RecordingSummary:
        """Write the last chunk, the final ``rosbag2`` record and the summary; close the file."""
        if self.closed:
            return self.summary()
        if self._mcap is None:
            raise BagWriteError(f"recording {self.path} was never opened")

        def act():
            self._mcap.flush()
            self._write_bag_info()
            self._mcap.finish()
            if self.fsync_on_flush:
                self._file.fsync()
        self._guard(act)
        self.closed = True
        self._file.close()
        if self.metadata_yaml:
            try:
                self.metadata_yaml_path = bag_info.write_metadata_yaml(self.path, self.info())
            except OSError as exc:
                raise BagWriteError(describe_os_error(self.path.parent / "metadata.yaml", exc)) from None
        return self.summary()

    def summary(self, dropped: int = 0, error: str | None = None) -> RecordingSummary:
        return RecordingSummary(str(self.path), self.message_count,
                                {t.name: t.message_count for t in self.topics.values()}, dropped,
                                self.bytes_written, self.start_ns, self.duration_ns,
                                complete=self.closed and error is None, error=error)

    def _check_open(self) -> None:
        if self._mcap is None:
            raise BagWriteError(f"recording {self.path} is not open")
        if self.closed:
            raise BagWriteError(f"recording {self.path} is closed")


class ThreadedBagWriter:
    """:class:`McapBagWriter` behind a queue and a writer thread: nothing blocks the caller.

    :meth:`write` costs one ``deque.append`` (no lock, no system call, no compression);
    schemas, chunk building, compression and file I/O run on the writer thread, which yields
    the GIL every ``batch`` messages so that a control loop in the same process is not held up
    by more than a few tens of microseconds.  When the queue holds ``queue_size`` messages
    (the disk is stalled) new messages are dropped and counted in :attr:`dropped`, never
    waited for.  A write error (full disk) stops the thread; it is in :attr:`error` and
    :meth:`close` raises it as :class:`BagWriteError`.
    """

    POLL = 0.002

    def __init__(self, path: str | os.PathLike, *, queue_size: int = DEFAULT_QUEUE_SIZE,
                 flush_interval: float = DEFAULT_FLUSH_INTERVAL, batch: int = 16, **writer_options):
        if not flush_interval > 0.0:
            raise ValueError(f"flush_interval must be a positive number of seconds (got {flush_interval!r})")
        if not int(queue_size) > 0:
            raise ValueError(f"queue_size must be positive (got {queue_size!r})")
        self.writer = McapBagWriter(path, **writer_options)
        self.path = self.writer.path
        self.queue_size = int(queue_size)
        self.flush_interval = float(flush_interval)
        self.batch = max(1, int(batch))
        self._queue: collections.deque = collections.deque()
        self._next_channel = 1
        self._channels: dict[str, int] = {}
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.dropped = 0
        self.accepted = 0
        self.error: BagWriteError | None = None
        self.flushes = 0

    def open(self) -> "ThreadedBagWriter":
        """Create the file (errors raise here, in the caller) and start the writer thread."""
        self.writer.open()
        self._thread = threading.Thread(target=self._run, name=f"bag-writer:{self.path.name}", daemon=True)
        self._thread.start()
        return self

    def __enter__(self):
        return self.open() if self._thread is None else self

    def __exit__(self, *exc):
        self.close()

    def add_topic(self, name: str, type_name: str, offered_qos_profiles: Iterable[Mapping[str, Any]] = (),
                  **kwargs) -> int:
        """Register a topic (done on the writer thread, in order); its channel id, at once."""
        with self._lock:
            if name in self._channels:
                return self._channels[name]
            channel_id = self._next_channel
            self._next_channel += 1
            self._channels[name] = channel_id
            self._queue.append(("topic", channel_id, name, type_name, list(offered_qos_profiles), kwargs))
        return channel_id

    def write(self, channel_id: int, data: bytes, log_time: int, publish_time: int | None = None,
              sequence: int = 0) -> bool:
        """Queue one message; False (and counted in :attr:`dropped`) if it cannot be kept."""
        if len(self._queue) >= self.queue_size or self.error is not None or self._stop.is_set():
            self.dropped += 1
            return False
        self._queue.append((channel_id, data, log_time, publish_time, sequence))
        self.accepted += 1
        return True

    @property
    def pending(self) -> int:
        return len(self._queue)

    def _handle(self, item) -> None:
        w = self.writer
        if item[0] == "topic":
            _, expected, name, type_name, profiles, kwargs = item
            got = w.add_topic(name, type_name, profiles, **kwargs)
            if got != expected:  # pragma: no cover - ids follow registration order
                raise BagWriteError(f"channel id mismatch for {name}: {got} != {expected}")
        else:
            w.write(*item)

    def _run(self) -> None:
        q, w, sleep, clock = self._queue, self.writer, time.sleep, time.monotonic
        chunk_since = None
        last_pos = w.bytes_written
        try:
            while True:
                n = 0
                while q and n < self.batch:
                    self._handle(q.popleft())
                    n += 1
                now = clock()
                if n:
                    pos = w.bytes_written
                    if pos != last_pos:              # a full chunk was just written out
                        last_pos, chunk_since = pos, now
                    elif chunk_since is None:
                        chunk_since = now
                    sleep(0)                         # let a waiting (control) thread take the GIL
                elif self._stop.is_set():
                    break
                else:
                    sleep(self.POLL)
                if chunk_since is not None and now - chunk_since >= self.flush_interval:
                    w.flush()
                    self.flushes += 1
                    last_pos, chunk_since = w.bytes_written, None
        except BagWriteError as exc:
            self.error = exc
        except Exception as exc:  # pragma: no cover - reported, never silent
            self.error = BagWriteError(f"recording {self.path} failed: {type(exc).__name__}: {exc}")
        if self.error is not None:
            q.clear()

    def close(self, timeout: float | None = 30.0) -> RecordingSummary:
        """Drain the queue, close the file; the summary.  Raises BagWriteError on a write error."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout)
            if self._thread.is_alive():
                raise BagWriteError(f"recording {self.path}: the writer thread did not finish within {timeout} s")
        if self.error is None and not self.writer.closed:
            try:
                self.writer.close()
            except BagWriteError as exc:
                self.error = exc
        if self.error is not None:
            raise self.error
        return self.writer.summary(dropped=self.dropped)

    def summary(self) -> RecordingSummary:
        return self.writer.summary(dropped=self.dropped, error=str(self.error) if self.error else None)
