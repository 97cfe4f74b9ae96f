"""Damaged recordings: a corrupt zstd/lz4 chunk, a file cut at 50 % or at 1 KB, for report,
reevaluate and replay: one line saying what was not read, non-zero exit unless the tool is told
to accept a partial file, never a traceback."""
from __future__ import annotations

import subprocess

import pytest
from mcap.reader import make_reader

from circhyd_ros.bag.reader import BagReader
from circhyd_ros.cli import reevaluate, report, run_experiment

from .conftest import PYTHON, python_env

DAMAGE = ("corrupt_chunk", "cut_half", "cut_1k")


@pytest.fixture(scope="module", params=["zstd", "lz4"])
def recording(request, tmp_path_factory):
    """A 3 s pure-core run, recorded as run_experiment writes it (several chunks)."""
    out = tmp_path_factory.mktemp(f"run_{request.param}")
    assert run_experiment.main(["--duration", "3", "--output", str(out), "--compression", request.param,
                                "--quiet"]) == 0
    path = out / "run.mcap"
    with open(path, "rb") as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    assert len(chunks) >= 3 and all(c.compression == request.param for c in chunks)
    return path, chunks


def damaged(recording, kind: str, tmp_path):
    """The recording with ``kind`` of damage, and the text that must name it."""
    path, chunks = recording
    data = bytearray(path.read_bytes())
    if kind == "corrupt_chunk":
        c = chunks[1]
        middle = c.chunk_start_offset + c.chunk_length // 2
        data[middle:middle + 64] = bytes(64)                      # the compressed bytes of chunk 1 zeroed
        expected = f"chunk 1 at bytes {c.chunk_start_offset}..{c.chunk_start_offset + c.chunk_length - 1}"
    elif kind == "cut_half":
        data = data[: len(data) // 2]
        expected = "truncated: reading stopped at byte"
    else:
        data = data[:1024]
        expected = "truncated: reading stopped at byte"
    out = tmp_path / f"{kind}.mcap"
    out.write_bytes(bytes(data))
    return out, expected


def one_error_line(err: str, prefix: str) -> str:
    lines = [line for line in err.splitlines() if line.startswith(prefix)]
    assert "Traceback" not in err and "OverflowError" not in err, err
    assert lines, err
    return lines[0]


@pytest.mark.parametrize("kind", DAMAGE)
def test_reader_reports_where_and_what(recording, kind, tmp_path):
    path, expected = damaged(recording, kind, tmp_path)
    reader = BagReader(path)
    assert not reader.report.ok and expected in reader.report.damage()
    if kind == "corrupt_chunk":
        assert reader.report.complete and len(reader.report.skipped_chunks) == 1
        assert reader.report.skipped_chunks[0].compression == recording[1][1].compression


@pytest.mark.parametrize("kind", DAMAGE)
def test_report_refuses_a_damaged_file_unless_partial_allowed(recording, kind, tmp_path, capsys):
    path, expected = damaged(recording, kind, tmp_path)
    assert report.main([str(path), "--output", str(tmp_path / "out")]) == 1
    line = one_error_line(capsys.readouterr().err, "report: error:")
    assert str(path) in line and expected in line and "--allow-partial" in line
    assert not (tmp_path / "out" / "metrics.json").exists()
    code = report.main([str(path), "--output", str(tmp_path / "partial"), "--allow-partial"])
    err = capsys.readouterr().err
    if kind == "cut_1k":                          # nothing of the loop before the cut: still an error
        assert code == 1
        assert "no circhyd_ros topics" in one_error_line(err, "report: error:")
    else:
        assert code == 0
        assert expected in one_error_line(err, "report: warning:")
        assert (tmp_path / "partial" / "metrics.json").is_file()


@pytest.mark.parametrize("kind", DAMAGE)
def test_reevaluate_refuses_a_damaged_file_unless_partial_allowed(recording, kind, tmp_path, capsys):
    path, expected = damaged(recording, kind, tmp_path)
    assert reevaluate.main([str(path), "--output", str(tmp_path / "out")]) == 1
    line = one_error_line(capsys.readouterr().err, "reevaluate:")
    assert expected in line and "--allow-partial" in line and "has no" not in line
    assert not (tmp_path / "out" / "metrics.json").exists()
    code = reevaluate.main([str(path), "--output", str(tmp_path / "partial"), "--allow-partial"])
    err = capsys.readouterr().err
    if kind == "cut_1k":
        assert code == 2 and "has no measured_joint_states topic" in one_error_line(err, "reevaluate:")
    else:
        assert code == 0
        assert expected in one_error_line(err, "reevaluate: warning:")


@pytest.mark.ros
@pytest.mark.parametrize("kind", ["corrupt_chunk", "cut_half"])
def test_replay_refuses_a_damaged_file_unless_partial_allowed(recording, kind, tmp_path):
    path, expected = damaged(recording, kind, tmp_path)

    def replay(*params: str) -> subprocess.CompletedProcess:
        args = [PYTHON, "-m", "circhyd_ros.ros.replay_node", "--ros-args", "-p", f"path:={path}",
                "-p", "rate:=50.0"]
        for p in params:
            args += ["-p", p]
        return subprocess.run(args, capture_output=True, text=True, env=python_env(), timeout=120)

    refused = replay()
    out = refused.stdout + refused.stderr
    assert refused.returncode == 1, out
    assert "Traceback" not in out and expected in out and "allow_partial" in out
    played = replay("allow_partial:=true")
    out = played.stdout + played.stderr
    assert played.returncode == 0, out
    assert "Traceback" not in out and "replayed what was readable; skipped:" in out and expected in out


def test_batches_do_not_trust_the_message_indexes(recording, tmp_path):
    """The message indexes (outside the chunks' CRC) only locate messages: wrong ones are noticed
    and the chunk is walked record by record, with the same messages as a result."""
    path, chunks = recording
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    data = bytearray(path.read_bytes())
    c = chunks[0]
    for start in list(c.message_index_offsets.values())[:2]:      # two channels' index entries shifted
        data[start + 9 + 6 + 8] ^= 0x10
    broken = tmp_path / "index.mcap"
    broken.write_bytes(bytes(data))

    def read(p):
        out = {}
        for ch, log_times, rows in BagReader(p, scan=False).batches():
            out.setdefault(ch.topic, []).extend(zip(log_times.tolist(), map(bytes, rows)))
        return out

    assert read(broken) == read(path)
    assert sum(len(v) for v in read(path).values()) == sum(summary.statistics.channel_message_counts.values())
    assert read(path) == {t: [(m.log_time, m.data) for m in BagReader(path).messages(t)] for t in read(path)}
