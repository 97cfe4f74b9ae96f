"""Write config/defaults.yaml from the parameter specs (the one place defaults live).

    python -m circhyd_ros.cli.write_defaults config/defaults.yaml

A test checks that the committed file equals what this writes.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import yaml

from circhyd_ros.ros.node_params import NODE_PARAMETER_GROUPS

HEADER = """Tuned defaults of every node, generated from the parameter specs by
python -m circhyd_ros.cli.write_defaults config/defaults.yaml (do not edit by hand).
Load with: ros2 run circhyd_ros <node> --ros-args --params-file config/defaults.yaml
or: run_experiment --params-file config/defaults.yaml"""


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


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m circhyd_ros.cli.write_defaults",
                                     description=__doc__.split("\n", 1)[0])
    parser.add_argument("output", type=Path, help="the YAML file to write (config/defaults.yaml)")
    args = parser.parse_args(argv)          # --help prints this; an option is never taken for a path
    args.output.write_text(defaults_document(HEADER))
    return 0


if __name__ == "__main__":
    sys.exit(main())
