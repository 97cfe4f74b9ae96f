"""Make a recording whose writer was killed whole again, as ``ros2 bag reindex`` does.

:func:`reindex` reads the file as :class:`~circhyd_ros.bag.reader.BagReader` streams it (every
complete chunk; a damaged one skipped, a cut-off tail left) and writes it anew with
:class:`~circhyd_ros.bag.writer.McapBagWriter`: the same schemas, channels (QoS, type hash),
messages (log and publish time, sequence), custom data and chunk compression, now with the
summary, chunk and message indexes, the final ``rosbag2`` record and ``metadata.yaml`` that
seeking readers need.  The new file replaces the old one atomically (the old one is kept as
``NAME.mcap.damaged`` unless told otherwise) or goes to another path.  :class:`ReindexResult`
says what was recovered and what was dropped.
"""
from __future__ import annotations

import os
import struct
from dataclasses import dataclass, field
from pathlib import Path

from mcap.opcode import Opcode

from . import metadata as bag_info
from .reader import MAGIC, BagReader
from .writer import BagError, McapBagWriter

BACKUP_SUFFIX = ".damaged"


class ReindexError(BagError):
    """The recording cannot be repaired (the message says why)."""


@dataclass
class ReindexResult:
    """What :func:`reindex` did."""

    source: Path
    output: Path
    complete_already: bool
    counts: dict[str, int] = field(default_factory=dict)   # messages recovered, per topic
    dropped: list[str] = field(default_factory=list)       # what was not recovered, one line each
    backup: Path | None = None
    metadata_yaml: Path | None = None

    @property
    def recovered(self) -> int:
        return sum(self.counts.values())

    def describe(self) -> str:
        if self.complete_already:
            return (f"{self.source}: complete already ({self.recovered} messages), left as it is"
                    + (f"; wrote {self.metadata_yaml}" if self.metadata_yaml else ""))
        lines = [f"reindexed {self.source} -> {self.output}: recovered {self.recovered} messages on "
                 f"{sum(1 for n in self.counts.values() if n)} topics"]
        lines += [f"  {topic}: {n}" for topic, n in sorted(self.counts.items())]
        lines += [f"dropped: {what}" for what in self.dropped] or ["dropped: nothing"]
        if self.backup is not None:
            lines.append(f"the damaged original is kept as {self.backup}")
        if self.metadata_yaml is not None:
            lines.append(f"wrote {self.metadata_yaml}")
        return "\n".join(lines)


def recording_file(path: str | os.PathLike) -> Path:
    """``path`` itself, or the one ``.mcap`` file of a bag directory."""
    path = Path(path)
    if not path.is_dir():
        return path
    files = sorted(path.glob("*.mcap"))
    if len(files) != 1:
        raise ReindexError(f"{path}: a bag directory to reindex must hold one .mcap file (it holds {len(files)})")
    return files[0]


def chunk_compression(path: Path) -> str:
    """The compression of the file's first chunk (``none`` if it has none, or it is unreadable)."""
    with open(path, "rb") as f:
        f.seek(len(MAGIC))
        while True:
            head = f.read(9)
            if len(head) < 9:
                return "none"
            opcode, length = struct.unpack("<BQ", head)
            if opcode == Opcode.CHUNK:
                body = f.read(min(length, 36 + 64))        # start, end, size, crc, compression string
                if len(body) < 32:
                    return "none"
                (clen,) = struct.unpack_from("<I", body, 28)
                name = body[32:32 + clen].decode("utf-8", errors="replace")
                return name or "none"
            f.seek(length, os.SEEK_CUR)


def reindex(path: str | os.PathLike, output: str | os.PathLike | None = None, *, backup: bool = True,
            metadata_yaml: bool = True) -> ReindexResult:
    """Rewrite the recording at ``path`` (a file, or a bag directory holding one) with its index.

    ``output``: where to write (default: replace ``path``, keeping the original as
    ``NAME.mcap.damaged`` when ``backup``).  A complete file is left as it is (only its
    ``metadata.yaml`` is written when missing).  Raises ReindexError (or BagReadError) for a
    file it cannot repair: not MCAP, or without one complete message.
    """
    source = recording_file(path)
    reader = BagReader(source)                         # one pass: every channel, metadata record, damage
    report = reader.report
    info = reader.rosbag2_metadata or {}
    if report.ok and output is None:
        written = None
        if metadata_yaml and info and not (source.parent / "metadata.yaml").exists():
            written = bag_info.write_metadata_yaml(source, info)
        return ReindexResult(source, source, True, reader.message_counts(), metadata_yaml=written)
    if reader.header is None:
        raise ReindexError(f"cannot repair {source}: its MCAP header is damaged or missing ({report.damage()})")
    dropped = []
    if report.stopped_at is not None:
        dropped.append(f"the last {report.file_size - report.stopped_at} bytes, from byte {report.stopped_at} "
                       f"({report.reason})")
    dropped += [c.describe() for c in report.skipped_chunks]
    target = Path(output) if output is not None else source
    staging = target.parent / f".reindex-{os.getpid()}-{target.name}"   # same file system, same file name
    staging.mkdir(parents=True, exist_ok=True)
    try:
        writer = _rewrite(reader, staging / target.name, dropped, info.get("custom_data") or None)
        if writer.message_count == 0:
            raise ReindexError(f"cannot repair {source}: not one complete message to recover ({report.damage()})")
        kept = None
        if output is None and backup:
            kept = source.with_name(source.name + BACKUP_SUFFIX)
            os.replace(source, kept)
        os.replace(writer.path, target)
    finally:
        for leftover in staging.iterdir():
            leftover.unlink()
        staging.rmdir()
    written = bag_info.write_metadata_yaml(target, writer.info()) if metadata_yaml else None
    return ReindexResult(source, target, False, {t.name: t.message_count for t in writer.topics.values()},
                         dropped, kept, written)


def _rewrite(reader: BagReader, path: Path, dropped: list[str], custom_data: dict | None) -> McapBagWriter:
    """Every readable channel and message of ``reader`` into a new, closed file at ``path``;
    what cannot be carried over is added to ``dropped``."""
    writer = McapBagWriter(path, compression=chunk_compression(reader.path), overwrite=True,
                           custom_data=custom_data).open()
    channels = {}
    for ch in sorted(reader.channels.values(), key=lambda c: c.id):
        if ch.type is None:
            dropped.append(f"channel {ch.topic}: its schema is missing (its messages)")
            continue
        if ch.qos_error:
            dropped.append(f"channel {ch.topic}: its offered QoS profiles ({ch.qos_error})")
        channels[ch.id] = writer.add_topic(
            ch.topic, ch.type, [] if ch.qos_error else ch.offered_qos_profiles,
            serialization_format=ch.message_encoding, type_description_hash=ch.type_hash,
            definition=(ch.schema_encoding or "", ch.schema_text or ""))
    for ch, log_time, publish_time, sequence, data in reader.raw_messages():
        new_id = channels.get(ch.id)
        if new_id is not None:
            writer.write(new_id, bytes(data), log_time, publish_time, sequence)
    writer.close()
    return writer
