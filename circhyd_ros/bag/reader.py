"""Reading rosbag2 MCAP files (rosbag2's own and this package's), damaged ones included.

:class:`BagReader` scans the file record by record (it does not trust the summary to exist):
schemas, channels, ``rosbag2`` metadata records and messages are collected as they come,
chunks are decompressed and their CRC checked.  Where a record is cut off (a file truncated by a
crash or a SIGKILL) or malformed, reading stops there; a chunk whose length is intact but whose
content is damaged (bad CRC, undecompressable) is skipped and reading goes on after it.
:attr:`BagReader.report` says whether the file was complete and, if not, at which byte offset
and why reading stopped.  A missing file is :class:`BagNotFoundError`, a file that is not MCAP
:class:`BagFormatError` (both :class:`BagReadError`).
"""
from __future__ import annotations

import io
import os
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator

from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, ChunkIndex, Footer, Header, Metadata, Schema, Statistics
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


@dataclass
class ReadReport:
    """How far reading got."""

    path: str
    file_size: int
    complete: bool = False          # footer and closing magic read
    stopped_at: int | None = None   # byte offset of the record where reading stopped
    reason: str | None = None
    skipped_chunks: list[tuple[int, str]] = field(default_factory=list)   # (offset, why)
    messages: int = 0

    @property
    def ok(self) -> bool:
        return self.complete and not self.skipped_chunks

    def describe(self) -> str:
        if self.ok:
            return f"{self.path}: complete, {self.messages} messages"
        parts = []
        if self.stopped_at is not None:
            parts.append(f"reading stopped at byte {self.stopped_at} of {self.file_size}: {self.reason}")
        elif not self.complete:
            parts.append(f"no footer ({self.reason or 'file not closed'})")
        for offset, why in self.skipped_chunks:
            parts.append(f"skipped the damaged chunk at byte {offset} ({why})")
        return f"{self.path}: {'; '.join(parts)}; {self.messages} messages were readable"


class _Truncated(Exception):
    pass


class BagReader:
    """A rosbag2-profile MCAP file: header, channels, rosbag2 metadata, messages, read report.

    Opening scans the file once (so that every channel is known before the first message is
    wanted); :meth:`messages` scans again and yields messages in file order (each chunk's
    messages sorted by log time, which is file order for rosbag2 and for this package's writer).
    """

    def __init__(self, path: str | os.PathLike, *, validate_crc: bool = True):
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
        if head != MAGIC:
            raise BagFormatError(f"{self.path} is not an MCAP file (bad magic)")
        self.header: Header | None = None
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, ChannelInfo] = {}
        self.metadata_records: list[Metadata] = []
        self.statistics: Statistics | None = None
        self.chunk_indexes: list[ChunkIndex] = []
        self.report = ReadReport(str(self.path), self.path.stat().st_size)
        for _ in self._scan(want_messages=False):
            pass
        self._channels_raw: dict[int, Channel] = {}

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

    def messages(self, topics=None) -> Iterator[BagMessage]:
        """Messages (optionally of ``topics`` only); afterwards :attr:`report` tells how it ended."""
        wanted = None if topics is None else set([topics] if isinstance(topics, str) else topics)
        self.report = ReadReport(str(self.path), self.path.stat().st_size)
        for msg in self._scan(want_messages=True):
            if wanted is None or msg.channel.topic in wanted:
                self.report.messages += 1
                yield msg

    def message_counts(self) -> dict[str, int]:
        counts = {c.topic: 0 for c in self.channels.values()}
        for msg in self.messages():
            counts[msg.channel.topic] += 1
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

    def _decompress(self, chunk: Chunk) -> bytes:
        if chunk.compression == "":
            data = bytes(chunk.data)
        elif chunk.compression == "zstd":
            if _zstd is None:
                raise ValueError("zstd chunk but zstandard is not installed")
            data = _zstd.ZstdDecompressor().decompress(chunk.data, max_output_size=chunk.uncompressed_size)
        elif chunk.compression == "lz4":
            if _lz4 is None:
                raise ValueError("lz4 chunk but lz4 is not installed")
            data = _lz4.decompress(chunk.data)
        else:
            raise ValueError(f"unsupported chunk compression {chunk.compression!r}")
        if len(data) != chunk.uncompressed_size:
            raise ValueError(f"chunk decompressed to {len(data)} bytes, expected {chunk.uncompressed_size}")
        if self.validate_crc and chunk.uncompressed_crc != 0 and zlib.crc32(data) != chunk.uncompressed_crc:
            raise ValueError("chunk CRC mismatch")
        return data

    def _chunk_records(self, data: bytes, want_messages: bool) -> list:
        out = []
        view = memoryview(data)
        pos, end = 0, len(data)
        while pos < end:
            if end - pos < 9:
                raise ValueError("chunk ends inside a record header")
            opcode = view[pos]
            (length,) = struct.unpack_from("<Q", view, pos + 1)
            body_start = pos + 9
            if body_start + length > end:
                raise ValueError("chunk record runs past the chunk")
            body = view[body_start:body_start + length]
            if opcode == Opcode.MESSAGE:
                if want_messages:
                    channel_id, sequence, log_time, publish_time = struct.unpack_from("<HIQQ", body, 0)
                    out.append(("m", channel_id, log_time, publish_time, sequence, bytes(body[22:])))
                else:
                    self.report.messages += 1
            elif opcode == Opcode.SCHEMA:
                out.append(("s", Schema.read(ReadDataStream(io.BytesIO(bytes(body))))))
            elif opcode == Opcode.CHANNEL:
                out.append(("c", Channel.read(ReadDataStream(io.BytesIO(bytes(body))))))
            pos = body_start + length
        return out

    def _scan(self, want_messages: bool) -> Iterator[BagMessage]:
        report = self.report
        size = report.file_size
        with open(self.path, "rb") as f:
            f.seek(len(MAGIC))
            offset = len(MAGIC)
            while True:
                head = f.read(9)
                if len(head) == 0:
                    report.stopped_at, report.reason = offset, "end of file before the footer (file not closed)"
                    return
                if len(head) < 9:
                    report.stopped_at, report.reason = offset, "file ends inside a record header (truncated)"
                    return
                opcode = head[0]
                (length,) = struct.unpack_from("<Q", head, 1)
                if offset + 9 + length > size:
                    report.stopped_at = offset
                    report.reason = (f"record (opcode 0x{opcode:02x}) of {length} bytes runs past the end of "
                                     "the file (truncated)")
                    return
                body = f.read(length)
                stream = ReadDataStream(io.BytesIO(body))
                try:
                    if opcode == Opcode.CHUNK:
                        chunk = Chunk.read(stream)
                        try:
                            records = self._chunk_records(self._decompress(chunk), want_messages)
                        except Exception as exc:  # damaged content, intact framing: skip the chunk
                            report.skipped_chunks.append((offset, str(exc) or type(exc).__name__))
                            records = []
                        msgs = []
                        for rec in records:
                            if rec[0] == "s":
                                self._add_schema(rec[1])
                            elif rec[0] == "c":
                                self._add_channel(rec[1])
                            else:
                                msgs.append(rec)
                        msgs.sort(key=lambda r: r[2])
                        for _, cid, log_time, publish_time, seq, data in msgs:
                            ch = self.channels.get(cid)
                            if ch is not None:
                                yield BagMessage(ch, log_time, publish_time, seq, data)
                    elif opcode == Opcode.MESSAGE:
                        if not want_messages:
                            report.messages += 1
                        else:
                            cid, seq, log_time, publish_time = struct.unpack_from("<HIQQ", body, 0)
                            ch = self.channels.get(cid)
                            if ch is not None:
                                yield BagMessage(ch, log_time, publish_time, seq, bytes(body[22:]))
                    elif opcode == Opcode.SCHEMA:
                        self._add_schema(Schema.read(stream))
                    elif opcode == Opcode.CHANNEL:
                        self._add_channel(Channel.read(stream))
                    elif opcode == Opcode.HEADER:
                        self.header = Header.read(stream)
                    elif opcode == Opcode.METADATA and not want_messages:
                        self.metadata_records.append(Metadata.read(stream))
                    elif opcode == Opcode.STATISTICS and not want_messages:
                        self.statistics = Statistics.read(stream)
                    elif opcode == Opcode.CHUNK_INDEX and not want_messages:
                        self.chunk_indexes.append(ChunkIndex.read(stream))
                    elif opcode == Opcode.FOOTER:
                        Footer.read(stream)
                        tail = f.read(len(MAGIC))
                        if tail != MAGIC:
                            report.stopped_at, report.reason = offset + 9 + length, "footer not followed by the magic"
                            return
                        report.complete = True
                        return
                except (McapError, struct.error, UnicodeDecodeError, ValueError, EOFError) as exc:
                    report.stopped_at = offset
                    report.reason = f"malformed record (opcode 0x{opcode:02x}): {exc or type(exc).__name__}"
                    return
                offset += 9 + length
