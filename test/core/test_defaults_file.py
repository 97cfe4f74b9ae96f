"""config/defaults.yaml and docs/parameters.md are generated from the parameter specs and must not drift."""
from __future__ import annotations

from pathlib import Path

import pytest

from circhyd_ros.cli.write_defaults import HEADER, main
from circhyd_ros.cli.write_defaults import defaults_document, parameters_document
from circhyd_ros.ros.node_params import NODE_PARAMETER_GROUPS, load_node_groups

REPO = Path(__file__).resolve().parents[2]
DEFAULTS = REPO / "config" / "defaults.yaml"
PARAMETERS_DOC = REPO / "docs" / "parameters.md"
COMMAND = "python -m circhyd_ros.cli.write_defaults config/defaults.yaml docs/parameters.md"


def test_defaults_file_is_up_to_date():
    assert DEFAULTS.read_text() == defaults_document(HEADER), (
        f"config/defaults.yaml is stale: run {COMMAND}")


def test_parameters_doc_is_up_to_date():
    assert PARAMETERS_DOC.read_text() == parameters_document(), f"docs/parameters.md is stale: run {COMMAND}"


def test_parameters_doc_lists_every_parameter_of_every_node_once():
    text = PARAMETERS_DOC.read_text()
    rows = [line.split("|")[1].strip().strip("`") for line in text.splitlines() if line.startswith("| `")]
    groups = {(prefix, cls) for by_prefix in NODE_PARAMETER_GROUPS.values() for prefix, cls in by_prefix.items()}
    assert sorted(rows) == sorted(f"{prefix}.{s.name}" if prefix else s.name for prefix, cls in groups
                                  for s in cls.specs())       # timing.* once, though three nodes declare it
    assert all(f"\n## {node}\n" in text for node in NODE_PARAMETER_GROUPS)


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
    assert main([str(tmp_path / "d.yaml"), str(tmp_path / "p.md")]) == 0
    assert (tmp_path / "p.md").read_text() == parameters_document()
