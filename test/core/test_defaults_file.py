"""config/defaults.yaml is generated from the parameter specs and must not drift from them."""
from __future__ import annotations

from pathlib import Path

import pytest

from circhyd_ros.cli.write_defaults import HEADER, main
from circhyd_ros.cli.write_defaults import defaults_document
from circhyd_ros.ros.node_params import NODE_PARAMETER_GROUPS, load_node_groups

DEFAULTS = Path(__file__).resolve().parents[2] / "config" / "defaults.yaml"


def test_defaults_file_is_up_to_date():
    assert DEFAULTS.read_text() == defaults_document(HEADER), (
        "config/defaults.yaml is stale: run python -m circhyd_ros.cli.write_defaults config/defaults.yaml")


def test_defaults_file_loads_back_to_the_code_defaults():
    for node, groups in NODE_PARAMETER_GROUPS.items():
        loaded = load_node_groups([DEFAULTS], node)
        for prefix, cls in groups.items():
            assert loaded[prefix] == cls(), f"{node}/{prefix}"


def test_write_defaults_takes_no_option_for_a_path(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as exit_help:
        main(["--help"])
    assert exit_help.value.code == 0 and "output" in capsys.readouterr().out
    with pytest.raises(SystemExit) as exit_none:
        main([])
    assert exit_none.value.code == 2
    assert list(tmp_path.iterdir()) == []                # neither wrote a file
    assert main([str(tmp_path / "d.yaml")]) == 0 and (tmp_path / "d.yaml").read_text().startswith("# Tuned")
