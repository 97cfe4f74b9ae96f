"""Node executables refuse bad ROS arguments and parameter files at start-up with one line and
exit 2, never an rcl or rclpy traceback (issue 15, item 8); see runtime.init_refused and run_node."""
from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from circhyd_ros.core.config_files import MAX_PARAMETER_FILE_BYTES
from circhyd_ros.ros.runtime import _stderr_held, ros_params_files

REPO_ROOT = Path(__file__).resolve().parents[2]


def _start(module: str, *ros_args: str) -> tuple[subprocess.CompletedProcess, float]:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [str(REPO_ROOT), os.environ.get("PYTHONPATH")])))
    started = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", f"circhyd_ros.ros.{module}", "--ros-args", *ros_args], cwd=REPO_ROOT,
                          env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, timeout=60)
    return done, time.perf_counter() - started


@pytest.fixture
def files(tmp_path):
    not_yaml = tmp_path / "notyaml.yaml"
    not_yaml.write_text("foo: [\n")
    alias = tmp_path / "alias.yaml"
    alias.write_text("/**/plant_sim:\n  ros__parameters:\n    plant: &a {valve_limit: 3.0}\n    x: *a\n")
    big = tmp_path / "big.yaml"
    big.write_text("/**/controller:\n  ros__parameters:\n    reference:\n      sines_amplitudes_deg: ["
                   + ", ".join(["1.0"] * 200_000) + "]\n")                  # 1 MB, as in issue 15
    return {"not_yaml": str(not_yaml), "alias": str(alias), "big": str(big)}


@pytest.mark.parametrize("module, args, reason", [
    ("recorder_node", ["-p", "path:="], "Couldn't parse parameter override rule: '-p path:='"),
    ("plant_node", ["--params-file", "notyaml"], "Couldn't parse params file: '--params-file notyaml'. "
                                                  "Error: Error opening YAML file"),
    ("plant_node", ["--params-file", "{not_yaml}"], "Couldn't parse params file"),
    ("plant_node", ["--params-file", "{alias}"], "Will not support aliasing at line 4"),
    ("filter_node", ["-r", "bad"], "Couldn't parse remap rule: '-r bad'"),
    ("controller_node", ["--log-level", "foo"], "Couldn't parse log level"),
    # refused by rclpy when the node declares the parameter (recorder and replay declare their own)
    ("replay_node", ["-p", "rate:=-1", "-p", "path:=run.mcap"],
     "Trying to set parameter 'rate' to '-1' of type 'INTEGER', expecting type 'DOUBLE'"),
    ("recorder_node", ["-p", "compression:=5"], "parameter 'compression' to '5' of type 'INTEGER'"),
])
def test_arguments_rcl_or_rclpy_refuse_are_one_line_and_exit_2(files, module, args, reason):
    done, _ = _start(module, *(a.format(**files) for a in args))
    assert done.returncode == 2, done.stdout
    lines = done.stdout.splitlines()
    assert len(lines) == 1, done.stdout
    assert "[FATAL]" in lines[0] and "invalid ROS arguments: " in lines[0] and reason in lines[0], lines[0]
    assert "/project/src" not in lines[0]           # rcl's source locations are dropped


def test_an_oversized_parameter_file_is_refused_before_rcl_reads_it(files):
    done, seconds = _start("controller_node", "--params-file", files["big"])
    assert done.returncode == 2, done.stdout
    assert done.stdout.count("\n") == 1
    size = Path(files["big"]).stat().st_size
    assert f"big.yaml holds {size} bytes, more than the {MAX_PARAMETER_FILE_BYTES}" in done.stdout
    assert seconds < 20.0                           # start-up only: the node is never built


def test_params_files_are_found_in_every_ros_args_section():
    argv = ["prog", "--params-file", "not_ros.yaml", "--ros-args", "-p", "a:=1", "--params-file", "one.yaml",
            "--", "--params-file", "app.yaml", "--ros-args", "--params-file", "two.yaml"]
    assert ros_params_files(argv) == ["one.yaml", "two.yaml"]
    assert ros_params_files(["prog", "--ros-args", "--params-file"]) == []


@pytest.mark.parametrize("replay", [True, False])
def test_held_stderr_is_written_out_or_dropped(capfd, replay):
    with _stderr_held() as held:
        os.write(2, b"from C code\n")
        held[0] = replay
    assert capfd.readouterr().err == ("from C code\n" if replay else "")
