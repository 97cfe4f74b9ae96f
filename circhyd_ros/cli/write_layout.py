"""Write the Foxglove layout of one hip (config/foxglove_layout.json): reference vs angle, error, valve, phi_hat.

    circhyd write-layout config/foxglove_layout.json
    circhyd write-layout --namespace /left_hip left_hip_layout.json

The layout is in the Foxglove app's "Import from file" format; its message paths are valid on
``live_view``'s live channels and in a recording (``run.mcap``) alike, as both carry the ROS
messages unchanged. A test checks that the committed file equals what this writes.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

from .main import command_parser

from ..topics import (CONTROLLER_DIAGNOSTICS, DIAGNOSTIC_FIELDS, JOINT_STATES, MEASURED_JOINT_STATES, REFERENCE,
                      VALVE_COMMAND)


def _series(value: str, label: str) -> dict:
    return {"value": value, "enabled": True, "timestampMethod": "receiveTime", "label": label}


def _plot(title: str, y_label: str, series: list[dict]) -> dict:
    return {"title": title, "paths": series, "showXAxisLabels": True, "showYAxisLabels": True,
            "showLegend": True, "legendDisplay": "floating", "showPlotValuesInLegend": True, "isSynced": True,
            "xAxisVal": "timestamp", "yAxisLabel": y_label}


def foxglove_layout(namespace: str = "") -> dict:
    """A Foxglove layout (the app's "Import from file" format): four plots of the hip in
    ``namespace``, reference vs angle, error, valve command, phi_hat (25): paths valid live
    (``live_view``) and in a recording (``run.mcap``) alike."""
    ns = "/" + namespace.strip("/") if namespace.strip("/") else ""

    def diagnostic(field: str) -> str:
        return f"{ns}/{CONTROLLER_DIAGNOSTICS}.data[{DIAGNOSTIC_FIELDS.index(field)}]"

    plots = {
        "Plot!angle": _plot("Angle: reference vs joint", "rad", [
            _series(f"{ns}/{REFERENCE}.position[0]", "theta_d (reference)"),
            _series(f"{ns}/{JOINT_STATES}.position[0]", "x1 (filtered angle)"),
            _series(f"{ns}/{MEASURED_JOINT_STATES}.position[0]", "A/D angle")]),
        "Plot!error": _plot("Tracking error", "rad", [_series(diagnostic("error"), "error e")]),
        "Plot!valve": _plot("Valve command", "V", [
            _series(f"{ns}/{VALVE_COMMAND}.data", "u (valve_command)"),
            _series(diagnostic("unsaturated"), "u before the clamp")]),
        "Plot!phi_hat": _plot("Adaptive estimates phi_hat (25)", "", [
            _series(diagnostic(f"phi_hat_{i}"), f"phi_hat_{i}") for i in (1, 2, 3)]),
    }
    return {"configById": plots, "globalVariables": {}, "userNodes": {}, "linkedGlobalVariables": [],
            "playbackConfig": {"speed": 1, "messageOrder": "receiveTime"},
            "layout": {"direction": "row",
                       "first": {"direction": "column", "first": "Plot!angle", "second": "Plot!error"},
                       "second": {"direction": "column", "first": "Plot!valve", "second": "Plot!phi_hat"}}}


def main(argv: list[str] | None = None) -> int:
    parser = command_parser(__name__, __doc__)
    parser.add_argument("output", type=Path, help="the JSON file to write (config/foxglove_layout.json)")
    parser.add_argument("--namespace", default="", help="namespace of the hip's topics (e.g. /left_hip)")
    args = parser.parse_args(argv)
    try:
        args.output.write_text(json.dumps(foxglove_layout(args.namespace), indent=2) + "\n")
    except OSError as exc:
        print(f"circhyd write-layout: cannot write {args.output}: {exc.strerror or exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
