"""Every list of control laws derives from the one registry, circhyd_ros.core.control.registry.LAWS."""
from __future__ import annotations

import ast
import importlib.util
from pathlib import Path

import pytest
import yaml

from circhyd_ros.core.control.base import Controller
from circhyd_ros.core.control.registry import LAWS, law_class, make_controller, parameter_groups
from circhyd_ros.ros.node_params import NODE_PARAMETER_GROUPS, ControllerNodeParameters

REPO = Path(__file__).resolve().parents[1]
REGISTRY = REPO / "circhyd_ros" / "core" / "control" / "registry.py"
SOURCES = sorted(p for folder in ("circhyd_ros", "benchmarks", "test") for p in (REPO / folder).rglob("*.py"))


def _law_lists(path: Path) -> list[str]:
    """Tuple, list and set literals of strings naming every law, or all but one: a list of laws
    written out again.  Two laws picked as examples (``["pid", "afsmc"]``) are a sample, not a list."""
    out = []
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, (ast.Tuple, ast.List, ast.Set)) and node.elts and all(
                isinstance(e, ast.Constant) and isinstance(e.value, str) for e in node.elts):
            named = [e.value for e in node.elts if e.value in LAWS]
            if len(named) >= max(2, len(LAWS) - 1):
                where = path.relative_to(REPO) if path.is_relative_to(REPO) else path
                out.append(f"{where}:{node.lineno}: {named}")
    return out


def test_no_source_file_writes_its_own_list_of_laws():
    assert SOURCES and REGISTRY in SOURCES
    offences = [hit for path in SOURCES if path != REGISTRY for hit in _law_lists(path)]
    assert not offences, "lists of laws not derived from core.control.registry.LAWS:\n" + "\n".join(offences)


def test_the_scan_finds_a_hand_written_list(tmp_path):
    copy = tmp_path / "laws.py"
    copy.write_text('CHOICES = ("afsmc", "asmc", "smc")\nSAMPLE = ["pid", "afsmc"]\nROW = ("pid", "tuned")\n')
    assert [hit.split(":")[1] for hit in _law_lists(copy)] == ["1"]


def test_each_law_is_a_controller_with_its_own_parameter_group():
    groups = parameter_groups()
    assert len(set(groups.values())) == len(LAWS)
    for law, cls in LAWS.items():
        assert issubclass(cls, Controller) and cls.law == law and law_class(law) is cls
        assert cls.summary.startswith(law) and groups[law] is cls.parameter_class
        assert isinstance(make_controller(law), cls)
    with pytest.raises(ValueError, match="choose one of " + ", ".join(LAWS)):
        law_class("lqr")


def test_the_law_parameter_and_the_node_groups_come_from_the_registry():
    spec = next(s for s in ControllerNodeParameters.specs() if s.name == "law")
    assert spec.choices == tuple(LAWS)
    assert all(cls.summary in spec.description for cls in LAWS.values())
    controller = NODE_PARAMETER_GROUPS["controller"]
    assert {p: c for p, c in controller.items() if p in LAWS} == parameter_groups()
    assert not set(controller) - set(LAWS) - {"", "timing", "plant", "reference"}


def test_the_defaults_file_holds_one_group_per_law():
    data = yaml.safe_load((REPO / "config" / "defaults.yaml").read_text())
    body = data["/**/controller"]["ros__parameters"]
    groups = [k for k, v in body.items() if isinstance(v, dict) and k not in ("timing", "plant", "reference")]
    assert groups == list(LAWS)
    assert body["law"] in LAWS


def test_the_command_lines_offer_the_registry_laws(capsys):
    from circhyd_ros.cli import compare, reevaluate, run_experiment
    from circhyd_ros.report import comparison

    assert comparison.LAWS is LAWS
    assert compare.parse_args([]).laws == list(LAWS)
    for parse in (run_experiment.parse_args, lambda argv: reevaluate.parse_args(["x.mcap", "--output", "o"] + argv)):
        for law in LAWS:
            assert parse(["--controller", law]).controller == law
        with pytest.raises(SystemExit):
            parse(["--controller", "lqr"])
    assert "invalid choice: 'lqr' (choose from " + ", ".join(f"'{law}'" for law in sorted(LAWS)) + ")" in \
        capsys.readouterr().err


def test_the_soak_benchmark_offers_the_registry_laws(capsys):
    spec = importlib.util.spec_from_file_location("soak", REPO / "benchmarks" / "soak.py")
    soak = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(soak)
    with pytest.raises(SystemExit) as exit_help:
        soak.main(["--help"])
    assert exit_help.value.code == 0
    assert "{" + ",".join(LAWS) + "}" in capsys.readouterr().out
