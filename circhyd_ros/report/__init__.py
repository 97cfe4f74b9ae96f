"""Reports of runs: series from recordings, the paper's figures, the controller comparison.

* :mod:`.series` -- :func:`series_from_recording` (MCAP -> closed_loop.SERIES names, rclpy-free)
  and :func:`recording_metrics`.
* :mod:`.plots` -- :func:`tracking_figure` (Fig. 7), :func:`adaptation_figure` (Fig. 8),
  :func:`comparison_figure` (Figs. 9, 10), :func:`save_png`; matplotlib without pyplot (Agg).
* :mod:`.recordings` -- :func:`run_figures` (tracking.png, adaptation.png of a run) and the
  ``report`` command's metrics and comparison of several recordings.
* :mod:`.comparison` -- the 16-run comparison of the ``compare`` command.

Names are imported lazily, so ``import circhyd_ros.report`` does not load matplotlib.
"""
from __future__ import annotations

import importlib

_EXPORTS = {
    "series_from_recording": "series", "recording_metrics": "series", "Recording": "series",
    "RecordingError": "series", "PartialRecordingError": "series",
    "tracking_figure": "plots", "adaptation_figure": "plots", "comparison_figure": "plots", "save_png": "plots",
    "run_figures": "recordings", "report_recording": "recordings", "report_recordings": "recordings",
    "comparison_runs": "comparison", "run_comparison": "comparison", "write_comparison": "comparison",
}
__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(f".{module}", __name__), name)
