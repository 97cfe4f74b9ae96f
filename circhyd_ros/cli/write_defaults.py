"""Write config/defaults.yaml from the parameter specs (the one place defaults live).

    python -m circhyd_ros.cli.write_defaults config/defaults.yaml

A test checks that the committed file equals what this writes.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from circhyd_ros.core.config_files import defaults_document

HEADER = """Tuned defaults of every node, generated from circhyd_ros/core/params.py by
python -m circhyd_ros.cli.write_defaults config/defaults.yaml (do not edit by hand).
Load with: ros2 run circhyd_ros <node> --ros-args --params-file config/defaults.yaml
or: run_experiment --params-file config/defaults.yaml"""


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m circhyd_ros.cli.write_defaults",
                                     description=__doc__.split("\n", 1)[0])
    parser.add_argument("output", type=Path, help="the YAML file to write (config/defaults.yaml)")
    args = parser.parse_args(argv)          # --help prints this; an option is never taken for a path
    args.output.write_text(defaults_document(HEADER))
    return 0


if __name__ == "__main__":
    sys.exit(main())
