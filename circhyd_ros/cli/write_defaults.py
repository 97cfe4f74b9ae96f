"""Write config/defaults.yaml and docs/parameters.md from the parameter specs (the one place defaults live).

    python -m circhyd_ros.cli.write_defaults config/defaults.yaml docs/parameters.md

Tests check that the committed files equal what this writes.
"""
from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import yaml

from circhyd_ros.cli.main import command_parser
from circhyd_ros.core.control.registry import LAWS
from circhyd_ros.core.params import ParameterGroup, ParameterSpec, range_text
from circhyd_ros.ros.node_params import NODE_PARAMETER_GROUPS

HEADER = """Tuned defaults of every node, generated from the parameter specs by
python -m circhyd_ros.cli.write_defaults config/defaults.yaml (do not edit by hand).
Load with: ros2 run circhyd_ros <node> --ros-args --params-file config/defaults.yaml
or: circhyd run --params-file config/defaults.yaml"""


def _yaml_scalar(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        mantissa, e, exponent = repr(value).partition("e")
        if "." not in mantissa and "inf" not in mantissa and "nan" not in mantissa:
            mantissa += ".0"
        return mantissa + e + exponent
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_yaml_scalar(v) for v in value) + "]"
    if isinstance(value, str):
        return yaml.safe_dump(value, default_style=None).strip().removesuffix("...").strip()
    return str(value)


def defaults_document(header: str = "") -> str:
    """A parameter file holding every node's defaults, each line commented with its description."""
    lines = [f"# {line}".rstrip() for line in header.splitlines()]
    for node, groups in NODE_PARAMETER_GROUPS.items():
        lines += [f"/**/{node}:", "  ros__parameters:"]     # the node in any namespace
        for prefix, cls in groups.items():
            indent = "    "
            if prefix:
                lines.append(f"    {prefix}:")
                indent = "      "
            for spec in cls.specs():
                unit = f" [{spec.unit}]" if spec.unit else ""
                lines.append(f"{indent}{spec.name}: {_yaml_scalar(spec.default)}  # {spec.description}{unit}")
    return "\n".join(lines) + "\n"


PARAMETERS_INTRO = """\
# Parameters

Generated from the parameter specs by
`python -m circhyd_ros.cli.write_defaults config/defaults.yaml docs/parameters.md` (do not edit by
hand; a test keeps it in sync). Every value below is also in `config/defaults.yaml`, a parameter
file that loads into the nodes (`ros2 run circhyd_ros <node> --ros-args --params-file ...`) and into
`run_experiment`, `compare` and `reevaluate`.

Values are SI with angles in radians unless the name says otherwise (`amplitude_deg`). Ranges are
inclusive. A group's ROS name is `prefix.field` (`field` for a node's own parameters).

## How a value is taken

* At start-up each node reads its overrides (`--params-file`, `-p`, `parameter_overrides=`); a name
  that is no parameter of the node is refused with a close match (`did you mean ...?`), an invalid
  value with its reason, and the node does not start.
* An integer given for a double (a YAML `1`, `ros2 param set ... 1`) is taken as `1.0`, at start-up
  and live, and integer lists for double lists likewise; any other type mismatch is refused.
* A live change (`ros2 param set`, the `set_parameters` service) is validated with its whole group,
  cross-field rules included (`phi_1_min <= phi_1_initial <= phi_1_max`); a refusal returns the
  reason and changes nothing. An accepted change applies between two samples. One
  `set_parameters` call applies one parameter (rclpy), so changes that are only valid together
  (both projection bounds moved past each other) need `set_parameters_atomically`.
* Read-only parameters are set at start-up only.
* `timing.*` and `plant.valve_limit` are declared by several nodes and must be equal in all of
  them: set them under `/**` in a parameter file (`run_experiment` refuses files where they differ).
  A live change reaches the node it is sent to only: change `plant.valve_limit` on `plant_sim` and
  on `controller`.
"""


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def _value_text(value) -> str:
    return "`" + (_yaml_scalar(value) if not isinstance(value, str) else value) + "`"


def _allowed(spec: ParameterSpec) -> str:
    if spec.choices:
        return "one of " + ", ".join(f"`{c}`" for c in spec.choices)
    if spec.kind in (int, float) or spec.kind is list:
        return range_text(spec.low, spec.high) + (" (each)" if spec.kind is list else "")
    return ""


def _group_title(prefix: str, cls: type[ParameterGroup], nodes: list[str]) -> str:
    names = f"`{prefix}.*`" if prefix else f"{nodes[0]}'s own parameters"
    law = LAWS.get(prefix)
    what = (cls.__doc__ or "").strip().split("\n")[0]
    heading = f"### {names} ({', '.join(nodes)})" if prefix else f"### {names}"
    return heading + "\n\n" + (f"Control law {law.summary}: " if law else "") + what


def parameters_document() -> str:
    """docs/parameters.md: every parameter of every node, by group, with default, range and meaning."""
    groups: dict[tuple[str, type[ParameterGroup]], list[str]] = {}
    for node, by_prefix in NODE_PARAMETER_GROUPS.items():
        for prefix, cls in by_prefix.items():
            groups.setdefault((prefix, cls), []).append(node)
    lines = [PARAMETERS_INTRO]
    for node in NODE_PARAMETER_GROUPS:
        lines.append(f"## {node}\n")
        for (prefix, cls), nodes in groups.items():
            if nodes[0] != node:
                continue                    # documented under the first node declaring it
            lines += [_group_title(prefix, cls, nodes), "",
                      "| parameter | default | unit | allowed | read-only | meaning |", "|---|---|---|---|---|---|"]
            for spec in cls.specs():
                name = f"{prefix}.{spec.name}" if prefix else spec.name
                lines.append(f"| `{name}` | {_value_text(spec.default)} | {spec.unit} | {_cell(_allowed(spec))} | "
                             f"{'yes' if spec.read_only else ''} | {_cell(spec.description)} |")
            lines.append("")
    return "\n".join(lines).rstrip() + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = command_parser(__name__, __doc__)
    parser.add_argument("output", type=Path, help="the YAML file to write (config/defaults.yaml)")
    parser.add_argument("docs", type=Path, nargs="?", help="also write the parameter reference (docs/parameters.md)")
    args = parser.parse_args(argv)          # --help prints this; an option is never taken for a path
    args.output.write_text(defaults_document(HEADER))
    if args.docs is not None:
        args.docs.write_text(parameters_document())
    return 0


if __name__ == "__main__":
    sys.exit(main())
