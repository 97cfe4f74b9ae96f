"""Reading rosbag2 MCAP files (rosbag2's own and this package's), damaged ones included.

:class:`BagReader` scans the file record by record (it does not trust the summary to exist):
schemas, channels, ``rosbag2`` metadata records and messages are collected as they come,
chunks are decompressed and their CRC checked.  Where a record is cut off (a file truncated by a
crash or a SIGKILL) or malformed, reading stops there; a chunk whose length is intact but whose
content is damaged (bad CRC, undecompressable) is skipped, as a :class:`SkippedChunk` (its
number, bytes and why), and reading goes on after it.  :attr:`BagReader.report` says whether
the file was complete and, if not, at which byte offset and why reading stopped.  A missing
file is :class:`BagNotFoundError`, a file that is not MCAP :class:`BagFormatError` (both
:class:`BagReadError`).  :func:`bag_files` lists the files of a rosbag2 bag directory.
"""
from __future__ import annotations

import io
import os
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator

import numpy as np
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.records import Channel, ChunkIndex, Footer, Header, Metadata, Schema, Statistics
from mcap.data_stream import ReadDataStream

from . import metadata as bag_info
from . import qos as qos_yaml
from .writer import BagError

MAGIC = bytes([137, 77, 67, 65, 80, 48, 13, 10])

try:
    import zstandard as _zstd
except ImportError:  # pragma: no cover
    _zstd = None
try:
    import lz4.frame as _lz4
except ImportError:  # pragma: no cover
    _lz4 = None


class BagReadError(BagError):
    """The recording cannot be read at all."""


class BagNotFoundError(BagReadError, FileNotFoundError):
    """No file at the path."""


class BagFormatError(BagReadError):
    """The file is not an MCAP file."""


class BagDamagedError(BagReadError):
    """A truncated recording, or one with damaged chunks, where the whole file was asked for."""

    def __init__(self, report: "ReadReport", hint: str = ""):
        super().__init__(f"{report.path}: {report.damage()}" + (f" ({hint})" if hint else ""))
        self.report = report


@dataclass
class ChannelInfo:
    """A channel with its schema and the rosbag2 metadata decoded."""

    id: int
    topic: str
    message_encoding: str
    schema_id: int
    type: str | None              # schema name (pkg/msg/Type), None without a schema
    schema_encoding: str | None
    schema_text: str | None
    metadata: dict[str, str]
    offered_qos_profiles: list[dict[str, Any]]
    qos_error: str | None = None

    @property
    def type_hash(self) -> str:
        return self.metadata.get("topic_type_hash", "")


@dataclass
class BagMessage:
    channel: ChannelInfo
    log_time: int
    publish_time: int
    sequence: int
    data: bytes

    @property
    def topic(self) -> str:
        return self.channel.topic


@dataclass(frozen=True)
class SkippedChunk:
    """A chunk whose framing is intact but whose content is not (bad CRC, undecompressable)."""

    index: int                  # 0-based number of the chunk in the file
    offset: int                 # byte offset of the chunk record
    length: int                 # bytes of the record, its 9-byte opcode and length included
    compression: str
    reason: str
    start_time: int | None = None   # the chunk's message log-time range (ns), from its header
    end_time: int | None = None

    def describe(self) -> str:
        where = f"chunk {self.index} at bytes {self.offset}..{self.offset + self.length - 1}"
        what = self.compression or "uncompressed"
        if self.start_time is not None and self.end_time is not None:
            what += f", messages logged {self.start_time / 1e9:.3f}..{self.end_time / 1e9:.3f} s"
        return f"{where} ({what}): {self.reason}"


@dataclass
class ReadReport:
    """How far reading got."""

    path: str
    file_size: int
    complete: bool = False          # footer and closing magic read
    stopped_at: int | None = None   # byte offset of the record where reading stopped
    reason: str | None = None
    skipped_chunks: list[SkippedChunk] = field(default_factory=list)
    messages: int = 0

    @property
    def ok(self) -> bool:
        """The whole file was read: footer reached, no chunk skipped."""
        return self.complete and not self.skipped_chunks

    def damage(self) -> str:
        """What was not read, in one line ('' for a complete file)."""
        parts = []
        if self.stopped_at is not None:
            parts.append(f"truncated: reading stopped at byte {self.stopped_at} of {self.file_size} "
                         f"({self.reason})")
        elif not self.complete:
            parts.append(f"no footer ({self.reason or 'file not closed'})")
        if self.skipped_chunks:
            parts.append(f"skipped {len(self.skipped_chunks)} damaged chunk(s): "
                         + "; ".join(c.describe() for c in self.skipped_chunks))
        return "; ".join(parts)

    def describe(self) -> str:
        if self.ok:
            return f"{self.path}: complete, {self.messages} messages"
        return f"{self.path}: {self.damage()}; {self.messages} messages were readable"


def _gather(buf: np.ndarray, at: np.ndarray, dtype: str) -> np.ndarray:
    """The numbers of ``dtype`` at byte offsets ``at`` of ``buf``."""
    width = np.dtype(dtype).itemsize
    return buf[at[:, None] + np.arange(width)].view(dtype)[:, 0]


def _rows(buf: np.ndarray, at: np.ndarray, size: int) -> np.ndarray:
    """The ``size`` bytes at each offset of ``at``, one row each: a view when the offsets are
    evenly spaced (a recording's fixed-size messages in a fixed order), else a copy."""
    if at.size > 1:
        step = at[1] - at[0]
        if step >= size and np.all(np.diff(at) == step):
            return np.lib.stride_tricks.as_strided(buf[at[0]:], shape=(at.size, size), strides=(int(step), 1),
                                                   writeable=False)
    elif at.size == 1:
        return buf[at[0]:at[0] + size][None, :]
    return buf[at[:, None] + np.arange(size)]


def _record_name(opcode: int) -> str:
    try:
        return f"{Opcode(opcode).name.lower().replace('_', ' ')} record"
    except ValueError:
        return f"record of unknown opcode 0x{opcode:02x}"


#: A raw message as :meth:`BagReader.raw_messages` yields it: channel, log_time, publish_time,
#: sequence, CDR bytes.
RawMessage = tuple


def bag_files(path: str | os.PathLike) -> list[Path]:
    """The MCAP files of a recording: ``[path]`` for a file; for a rosbag2 bag directory (what
    ``ros2 bag record`` writes) the files its ``metadata.yaml`` lists in ``relative_file_paths``
    that exist, else its ``*.mcap`` sorted by name.  BagNotFoundError / BagReadError if none."""
    path = Path(path)
    if not path.exists():
        raise BagNotFoundError(f"recording {path} does not exist")
    if not path.is_dir():
        return [path]
    files: list[Path] = []
    meta = path / "metadata.yaml"
    if meta.is_file():
        try:
            info = bag_info.parse(meta.read_text())
            files = [path / p for p in info.get("relative_file_paths", [])]
        except (OSError, ValueError, AttributeError, TypeError):   # unreadable metadata.yaml: fall back
            files = []
    files = [f for f in files if f.is_file()] or sorted(path.glob("*.mcap"))
    if not files:
        raise BagReadError(f"recording {path}: the directory holds no .mcap file")
    return files


class BagReader:
    """A rosbag2-profile MCAP file: header, channels, rosbag2 metadata, messages, read report.

    With ``scan=True`` (default) opening reads the file once, so that every channel, metadata
    record and any damage is known before the first message is wanted (what ``replay`` needs);
    with ``scan=False`` opening reads only the magic, and channels and metadata are filled in as
    :meth:`messages` reads (one pass: what ``report`` needs).  Every pass reads one record at a
    time (memory bounded by the largest chunk) and yields messages in file order (each chunk's
    sorted by log time, which is file order for rosbag2 and for this package's writer).
    """

    def __init__(self, path: str | os.PathLike, *, validate_crc: bool = True, scan: bool = True):
        self.path = Path(path)
        self.validate_crc = validate_crc
        if not self.path.exists():
            raise BagNotFoundError(f"recording {self.path} does not exist")
        if self.path.is_dir():
            raise BagReadError(f"recording {self.path} is a directory, not an .mcap file")
        try:
            with open(self.path, "rb") as f:
                head = f.read(len(MAGIC))
        except OSError as exc:
            raise BagReadError(f"cannot read recording {self.path}: {exc.strerror or exc}") from None
        if len(head) == 0:
            raise BagFormatError(f"{self.path}: empty file, not an MCAP file")
        if head != MAGIC[:len(head)]:
            raise BagFormatError(f"{self.path}: not an MCAP file (bad magic)")
        self.header: Header | None = None
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, ChannelInfo] = {}
        self.metadata_records: list[Metadata] = []
        self.statistics: Statistics | None = None
        self.chunk_indexes: list[ChunkIndex] = []
        self.report = ReadReport(str(self.path), self.path.stat().st_size)
        self._summary_read = False
        if scan:
            for _ in self._scan(None):
                pass

    # -- public views ------------------------------------------------------------------------
    @property
    def profile(self) -> str:
        return self.header.profile if self.header else ""

    @property
    def library(self) -> str:
        return self.header.library if self.header else ""

    def topics(self) -> dict[str, ChannelInfo]:
        return {c.topic: c for c in self.channels.values()}

    @property
    def rosbag2_metadata(self) -> dict[str, Any] | None:
        """The last ``rosbag2`` record's bag information (parsed), or None."""
        for record in reversed(self.metadata_records):
            if record.name == "rosbag2" and "serialized_metadata" in record.metadata:
                return bag_info.parse(record.metadata["serialized_metadata"])
        return None

    def metadata(self) -> dict[str, dict[str, str]]:
        """The metadata records by name (the last of each name)."""
        return {record.name: dict(record.metadata) for record in self.metadata_records}

    def messages(self, topics=None) -> Iterator[BagMessage]:
        """Messages (optionally of ``topics`` only); afterwards :attr:`report` tells how it ended."""
        for ch, log_time, publish_time, seq, data in self.raw_messages(topics):
            yield BagMessage(ch, log_time, publish_time, seq, bytes(data))

    def raw_messages(self, topics=None) -> Iterator[RawMessage]:
        """As :meth:`messages`, as ``(channel, log_time, publish_time, sequence, data)`` tuples
        (``data`` a memoryview into its chunk, no copy): the fast path."""
        wanted = None if topics is None else set([topics] if isinstance(topics, str) else topics)
        self.report = ReadReport(str(self.path), self.path.stat().st_size)
        return self._scan(wanted)

    def batches(self, topics=None) -> Iterator[tuple[ChannelInfo, np.ndarray, np.ndarray]]:
        """As :meth:`raw_messages`, by blocks: ``(channel, log_times, rows)`` for the messages of
        one channel and one size in one chunk, in file order within the block: ``log_times`` an
        int64 array (ns), ``rows`` a uint8 matrix holding one message's CDR bytes per row.  For
        readers that decode many messages at once (:class:`~circhyd_ros.bag.decode.FixedLayout`)."""
        wanted = None if topics is None else set([topics] if isinstance(topics, str) else topics)
        self.report = ReadReport(str(self.path), self.path.stat().st_size)
        return self._scan(wanted, batches=True)

    def message_counts(self) -> dict[str, int]:
        counts = {c.topic: 0 for c in self.channels.values()}
        for ch, *_ in self.raw_messages():
            counts[ch.topic] = counts.get(ch.topic, 0) + 1
        return counts

    # -- scanning ----------------------------------------------------------------------------
    def _add_schema(self, s: Schema) -> None:
        self.schemas.setdefault(s.id, s)
        for ch in self.channels.values():
            if ch.schema_id == s.id and ch.type is None:
                self._fill_schema(ch, s)

    def _fill_schema(self, ch: ChannelInfo, s: Schema) -> None:
        ch.type, ch.schema_encoding = s.name, s.encoding
        ch.schema_text = bytes(s.data).decode("utf-8", errors="replace")

    def _add_channel(self, c: Channel) -> None:
        if c.id in self.channels:
            return
        try:
            profiles, err = qos_yaml.load_profiles(c.metadata.get("offered_qos_profiles", "")), None
        except qos_yaml.QosFormatError as exc:
            profiles, err = [], str(exc)
        info = ChannelInfo(c.id, c.topic, c.message_encoding, c.schema_id, None, None, None, dict(c.metadata),
                           profiles, err)
        schema = self.schemas.get(c.schema_id)
        if schema is not None:
            self._fill_schema(info, schema)
        self.channels[c.id] = info

    def _decompress(self, compression: str, data, uncompressed_size: int, uncompressed_crc: int) -> bytes:
        if compression == "":
            out = bytes(data)
        elif compression == "zstd":
            if _zstd is None:
                raise ValueError("zstd chunk but zstandard is not installed")
            try:
                out = _zstd.ZstdDecompressor().decompress(data, max_output_size=uncompressed_size)
            except _zstd.ZstdError as exc:
                raise ValueError(f"zstd decompression failed ({exc})") from None
        elif compression == "lz4":
            if _lz4 is None:
                raise ValueError("lz4 chunk but lz4 is not installed")
            try:
                out = _lz4.decompress(data)
            except RuntimeError as exc:
                raise ValueError(f"lz4 decompression failed ({exc})") from None
        else:
            raise ValueError(f"unsupported chunk compression {compression!r}")
        if len(out) != uncompressed_size:
            raise ValueError(f"chunk decompressed to {len(out)} bytes, expected {uncompressed_size}")
        if self.validate_crc and uncompressed_crc != 0 and zlib.crc32(out) != uncompressed_crc:
            raise ValueError("chunk CRC mismatch (its content is corrupt)")
        return out

    def _chunk(self, body: bytes, wanted: set[str] | None, index: int, offset: int, batches: bool = False,
               message_index: list[np.ndarray] | None = None) -> list:
        """The messages of one chunk record (schemas and channels in it are added); a damaged
        chunk is recorded in the report and gives none."""
        start_time = end_time = None
        compression = ""
        try:
            start_time, end_time, _size, crc = struct.unpack_from("<QQQI", body, 0)
            (clen,) = struct.unpack_from("<I", body, 28)
            compression = bytes(body[32:32 + clen]).decode("utf-8")
            pos = 32 + clen
            (rlen,) = struct.unpack_from("<Q", body, pos)
            pos += 8
            if pos + rlen > len(body):
                raise ValueError(f"records length {rlen} runs past the chunk")
            data = self._decompress(compression, memoryview(body)[pos:pos + rlen], _size, crc)
            return self._chunk_batches(data, wanted, message_index) if batches else self._chunk_records(data, wanted)
        except (ValueError, struct.error, UnicodeDecodeError, OverflowError, MemoryError, McapError) as exc:
            self.report.skipped_chunks.append(SkippedChunk(index, offset, 9 + len(body), compression,
                                                           str(exc) or type(exc).__name__, start_time, end_time))
            return []

    def _definition(self, opcode: int, body) -> None:
        """A schema or channel record found in a chunk (other records there are ignored)."""
        if opcode == Opcode.SCHEMA:
            self._add_schema(Schema.read(ReadDataStream(io.BytesIO(bytes(body)))))
        elif opcode == Opcode.CHANNEL:
            self._add_channel(Channel.read(ReadDataStream(io.BytesIO(bytes(body)))))

    def _chunk_records(self, data: bytes, wanted: set[str] | None) -> list:
        out = []
        view = memoryview(data)
        pos, end = 0, len(data)
        unpack = struct.unpack_from
        channels = self.channels
        report = self.report
        skip: set[int] = set()
        message = Opcode.MESSAGE
        while pos < end:
            if end - pos < 9:
                raise ValueError("chunk ends inside a record header")
            opcode, length = unpack("<BQ", view, pos)
            body_start = pos + 9
            pos = body_start + length
            if pos > end:
                raise ValueError("chunk record runs past the chunk")
            if opcode == message:
                channel_id, sequence, log_time, publish_time = unpack("<HIQQ", view, body_start)
                if channel_id in skip:
                    continue
                ch = channels.get(channel_id)
                if ch is None:
                    continue
                if wanted is not None and ch.topic not in wanted:
                    skip.add(channel_id)
                    continue
                out.append((ch, log_time, publish_time, sequence, view[body_start + 22:pos]))
            else:
                self._definition(opcode, view[body_start:pos])
        report.messages += len(out)
        if any(out[i][1] > out[i + 1][1] for i in range(len(out) - 1)):
            out.sort(key=lambda r: r[1])
        return out

    def _walk(self, view: memoryview, pos: int, stop: int, found: dict[int, list[int]]) -> None:
        """Records of a chunk from ``pos`` to exactly ``stop``: message positions into ``found``
        (by channel id), schemas and channels added; ValueError if the framing is broken."""
        unpack = struct.unpack_from
        message = Opcode.MESSAGE
        while pos < stop:
            if stop - pos < 9:
                raise ValueError("chunk ends inside a record header")
            opcode, length = unpack("<BQ", view, pos)
            body_start = pos + 9
            if body_start + length > stop:
                raise ValueError("chunk record runs past the chunk")
            if opcode == message:
                if length < 22:
                    raise ValueError("message record shorter than its header")
                (channel_id,) = unpack("<H", view, body_start)
                at = found.get(channel_id)
                if at is None:
                    at = found[channel_id] = []
                at.append(pos)
            else:
                self._definition(opcode, view[body_start:body_start + length])
            pos = body_start + length

    def _indexed(self, buf: np.ndarray, view: memoryview,
                 index: list[tuple[int, np.ndarray]]) -> dict[int, np.ndarray] | None:
        """Message positions by channel id from the chunk's message indexes, checked against the
        chunk (each entry a message record of its channel, none overlapping; the records between
        them walked); None if the indexes do not describe the chunk."""
        end = buf.size
        at = np.sort(np.concatenate([offsets for _, offsets in index]).astype(np.int64))
        if at.size == 0 or at[0] < 0 or at[-1] + 31 > end or np.any(at[1:] == at[:-1]):
            return None
        if np.any(buf[at] != Opcode.MESSAGE):
            return None
        lengths = _gather(buf, at + 1, "<u8")
        if np.any(lengths < 22) or np.any(lengths > end):
            return None
        ends = at + 9 + lengths.astype(np.int64)
        gap_start, gap_stop = np.r_[0, ends], np.r_[at, end]
        if np.any(gap_start > gap_stop):
            return None                                 # overlapping records
        found: dict[int, list[int]] = {}
        gaps = gap_start < gap_stop
        for a, b in zip(gap_start[gaps].tolist(), gap_stop[gaps].tolist()):
            self._walk(view, a, b, found)              # schemas, channels (and any message not indexed)
        out: dict[int, np.ndarray] = {}
        for channel_id, offsets in index:
            offsets = offsets.astype(np.int64)
            if np.any(_gather(buf, offsets + 9, "<u2") != channel_id) or channel_id in out:
                return None
            out[channel_id] = offsets
        for c, extra in found.items():
            out[c] = np.sort(np.r_[out.get(c, np.empty(0, np.int64)), np.asarray(extra, np.int64)])
        return out

    def _chunk_batches(self, data: bytes, wanted: set[str] | None,
                       index: list[tuple[int, np.ndarray]] | None = None) -> list:
        view = memoryview(data)
        buf = np.frombuffer(data, dtype=np.uint8)
        positions = self._indexed(buf, view, index) if index else None
        if positions is None:
            found: dict[int, list[int]] = {}
            self._walk(view, 0, len(data), found)
            positions = {c: np.asarray(p, dtype=np.int64) for c, p in found.items()}
        out = []
        for channel_id, at in positions.items():
            ch = self.channels.get(channel_id)
            if ch is None or (wanted is not None and ch.topic not in wanted) or at.size == 0:
                continue
            log_times = _gather(buf, at + 15, "<u8").astype(np.int64)     # after opcode, length, channel, sequence
            if np.any(log_times[1:] < log_times[:-1]):
                order = np.argsort(log_times, kind="stable")
                at, log_times = at[order], log_times[order]
            lengths = _gather(buf, at + 1, "<u8").astype(np.int64)
            groups = [lengths[0]] if np.all(lengths == lengths[0]) else np.unique(lengths).tolist()
            for length in groups:
                same = slice(None) if len(groups) == 1 else lengths == length
                out.append((ch, log_times[same], _rows(buf, at[same] + 31, int(length) - 22)))
            self.report.messages += at.size
        return out

    def _message_indexes(self, f, pos: int, size: int) -> tuple[list[np.ndarray], int]:
        """The message index records following a chunk (their offsets into its records) and the
        file position after them; reading stops at any other or damaged record (read again by
        the scan)."""
        out = []
        while True:
            head = f.read(9)
            if len(head) < 9 or head[0] != Opcode.MESSAGE_INDEX:
                break
            (length,) = struct.unpack_from("<Q", head, 1)
            if pos + 9 + length > size or length < 6:
                break
            body = f.read(length)
            channel_id, n = struct.unpack_from("<HI", body, 0)
            if n % 16 == 0 and 6 + n <= length:
                out.append((channel_id, np.frombuffer(body, dtype="<u8", count=n // 8, offset=6).reshape(-1, 2)[:, 1]))
            pos += 9 + length
        f.seek(pos)
        return out, pos

    def _scan(self, wanted: set[str] | None, batches: bool = False) -> Iterator[RawMessage]:
        """One pass over the file; the first pass also collects the metadata records."""
        report = self.report
        size = report.file_size
        first_pass = not self._summary_read
        self._summary_read = True
        chunks = 0
        with open(self.path, "rb") as f:
            f.seek(len(MAGIC))
            offset = len(MAGIC)
            if size < len(MAGIC):
                report.stopped_at, report.reason = 0, "file ends inside the magic (truncated)"
                return
            while True:
                head = f.read(9)
                if len(head) == 0:
                    report.stopped_at, report.reason = offset, "end of file before the footer (file not closed)"
                    return
                if len(head) < 9:
                    report.stopped_at, report.reason = offset, "file ends inside a record header"
                    return
                opcode, length = struct.unpack_from("<BQ", head, 0)
                if offset + 9 + length > size:
                    report.stopped_at = offset
                    report.reason = f"a {_record_name(opcode)} of {length} bytes runs past the end of the file"
                    return
                body = f.read(length)
                next_offset = offset + 9 + length
                try:
                    if opcode == Opcode.CHUNK:
                        chunks += 1
                        message_index = None
                        if batches:
                            message_index, next_offset = self._message_indexes(f, next_offset, size)
                        yield from self._chunk(body, wanted, chunks - 1, offset, batches, message_index)
                    elif opcode == Opcode.MESSAGE:
                        cid, seq, log_time, publish_time = struct.unpack_from("<HIQQ", body, 0)
                        ch = self.channels.get(cid)
                        if ch is not None and (wanted is None or ch.topic in wanted):
                            report.messages += 1
                            if batches:
                                yield ch, np.array([log_time], dtype=np.int64), np.frombuffer(body, np.uint8)[None, 22:]
                            else:
                                yield ch, log_time, publish_time, seq, memoryview(body)[22:]
                    else:
                        stream = ReadDataStream(io.BytesIO(body))
                        if opcode == Opcode.SCHEMA:
                            self._add_schema(Schema.read(stream))
                        elif opcode == Opcode.CHANNEL:
                            self._add_channel(Channel.read(stream))
                        elif opcode == Opcode.HEADER:
                            self.header = Header.read(stream)
                        elif opcode == Opcode.METADATA and first_pass:
                            self.metadata_records.append(Metadata.read(stream))
                        elif opcode == Opcode.STATISTICS and first_pass:
                            self.statistics = Statistics.read(stream)
                        elif opcode == Opcode.CHUNK_INDEX and first_pass:
                            self.chunk_indexes.append(ChunkIndex.read(stream))
                        elif opcode == Opcode.FOOTER:
                            Footer.read(stream)
                            tail = f.read(len(MAGIC))
                            if tail != MAGIC:
                                report.stopped_at = offset + 9 + length
                                report.reason = "footer not followed by the closing magic"
                                return
                            report.complete = True
                            return
                except (McapError, struct.error, UnicodeDecodeError, ValueError, EOFError, OverflowError,
                        MemoryError) as exc:
                    report.stopped_at = offset
                    report.reason = f"malformed {_record_name(opcode)}: {exc or type(exc).__name__}"
                    return
                offset = next_offset
