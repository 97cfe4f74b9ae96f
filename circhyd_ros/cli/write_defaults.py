"""Write config/defaults.yaml from the parameter specs (the one place defaults live).

    python -m circhyd_ros.cli.write_defaults config/defaults.yaml

A test checks that the committed file equals what this writes.
"""
from __future__ import annotations

import sys
from pathlib import Path

from circhyd_ros.core.config_files import defaults_document

HEADER = """Tuned defaults of every node, generated from circhyd_ros/core/params.py by
python -m circhyd_ros.cli.write_defaults config/defaults.yaml (do not edit by hand).
Load with: ros2 run circhyd_ros <node> --ros-args --params-file config/defaults.yaml
or: run_experiment --params-file config/defaults.yaml"""


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 1:
        print("usage: python -m circhyd_ros.cli.write_defaults OUTPUT.yaml", file=sys.stderr)
        return 2
    Path(argv[0]).write_text(defaults_document(HEADER))
    return 0


if __name__ == "__main__":
    sys.exit(main())
