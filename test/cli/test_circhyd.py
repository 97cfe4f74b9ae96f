"""``circhyd``: the subcommands, the same runs as the former tool names, which print a deprecation line.

Each console script runs as its setup.py entry point does (``sys.exit(func())`` with its name as
``argv[0]``), so the test also checks what setup.py maps each name to.
"""
from __future__ import annotations

import importlib
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from circhyd_ros.cli import main as circhyd
from test.test_package_build import console_scripts

REPO_ROOT = Path(__file__).resolve().parents[2]
NODE_EXECUTABLES = {"plant_sim", "angle_filter", "controller", "recorder", "replay", "live_view"}
RUN_ARGS = ["--engine", "core", "--duration", "0.2", "--seed", "3", "--compression", "none", "--quiet"]


def script(name: str, *args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    """Run the console script ``name`` of setup.py as its installed wrapper would."""
    module, func = console_scripts()[name].split(":")
    code = f"import sys; sys.argv[0] = {name!r}; from {module} import {func}; sys.exit({func}())"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(REPO_ROOT), os.environ.get("PYTHONPATH", "")]))
    return subprocess.run([sys.executable, "-c", code, *args], cwd=cwd or REPO_ROOT, env=env,
                          capture_output=True, text=True, timeout=300)


def test_help_lists_every_subcommand():
    result = script("circhyd", "--help")
    assert result.returncode == 0, result.stderr
    listed = [line.split()[0] for line in result.stdout.split("commands:", 1)[1].splitlines() if line.strip()]
    assert listed == list(circhyd.COMMANDS)
    for name in circhyd.COMMANDS:
        assert circhyd.summary(name) and circhyd.summary(name) in result.stdout


def test_every_tool_is_a_subcommand_and_only_nodes_keep_a_name():
    """A tool added to setup.py must be reached through circhyd (and nodes keep their names)."""
    scripts = console_scripts()
    for name, target in scripts.items():
        module = target.split(":")[0]
        if name == "circhyd" or name in NODE_EXECUTABLES:
            continue
        assert name in circhyd.DEPRECATED, f"console script {name} ({target}) is neither a node nor deprecated"
        assert target == f"circhyd_ros.cli.main:{name}_deprecated", (name, target)
    assert NODE_EXECUTABLES <= set(scripts)
    cli_modules = {p.stem for p in (REPO_ROOT / "circhyd_ros" / "cli").glob("*.py")} - {"__init__", "main"}
    assert {m.rsplit(".", 1)[1] for m in circhyd.COMMANDS.values()} == cli_modules
    for module in circhyd.COMMANDS.values():
        assert callable(importlib.import_module(module).main)


def test_unknown_command_is_one_line_and_status_2():
    result = script("circhyd", "tune-everything")
    assert result.returncode == 2
    assert result.stderr.strip().count("\n") == 0 and "unknown command 'tune-everything'" in result.stderr
    assert script("circhyd").returncode == 2


@pytest.mark.parametrize("old", sorted(circhyd.DEPRECATED))
def test_former_names_print_one_deprecation_line_and_run_the_subcommand(old):
    new = circhyd.DEPRECATED[old]
    result, current = script(old, "--help"), script("circhyd", new, "--help")
    assert result.returncode == current.returncode == 0, result.stderr
    assert result.stdout == current.stdout
    assert result.stderr.splitlines() == [f"{old}: deprecated, use 'circhyd {new}' "
                                          f"(the name {old} goes in the next release)"]
    assert current.stderr == ""


@pytest.mark.parametrize("command", list(circhyd.COMMANDS))
def test_each_command_is_named_circhyd_command_in_help_and_errors(command, capsys):
    """``circhyd run --help`` says ``usage: circhyd run``, and a bad option is one line naming it."""
    with pytest.raises(SystemExit) as help_exit:
        circhyd.main([command, "--help"])
    assert help_exit.value.code == 0
    assert capsys.readouterr().out.startswith(f"usage: circhyd {command} ")
    with pytest.raises(SystemExit) as error_exit:
        circhyd.main([command, "--no-such-option"])
    err = capsys.readouterr().err
    assert error_exit.value.code == 2
    assert err.count("\n") == 1 and err.startswith(f"circhyd {command}: "), err


def _without_wall_time(metrics: dict) -> dict:
    return {k: v for k, v in metrics.items() if k not in ("wall_time_s", "recording")}


def test_circhyd_run_equals_run_experiment(tmp_path):
    new = script("circhyd", "run", *RUN_ARGS, "--output", str(tmp_path / "new"))
    old = script("run_experiment", *RUN_ARGS, "--output", str(tmp_path / "old"))
    assert new.returncode == old.returncode == 0, (new.stderr, old.stderr)
    table = lambda out: [line for line in out.splitlines() if "wall time" not in line and "wrote" not in line]  # noqa: E731
    assert table(new.stdout) == table(old.stdout) and "max |e|" in new.stdout
    metrics = [json.loads((tmp_path / d / "metrics.json").read_text()) for d in ("new", "old")]
    assert _without_wall_time(metrics[0]) == _without_wall_time(metrics[1])
    assert (tmp_path / "new" / "run.mcap").read_bytes() == (tmp_path / "old" / "run.mcap").read_bytes()
    assert "deprecated" in old.stderr and "deprecated" not in new.stderr


def test_write_layout_writes_the_committed_layout(tmp_path):
    assert circhyd.main(["write-layout", str(tmp_path / "layout.json")]) == 0
    assert (tmp_path / "layout.json").read_text() == (REPO_ROOT / "config" / "foxglove_layout.json").read_text()
    assert circhyd.main(["write-layout", "--namespace", "/left_hip", str(tmp_path / "left.json")]) == 0
    assert '"/left_hip/valve_command.data"' in (tmp_path / "left.json").read_text()
    result = script("circhyd", "write-layout", str(tmp_path / "missing" / "layout.json"))
    assert result.returncode == 1 and result.stderr.count("\n") == 1 and "cannot write" in result.stderr
