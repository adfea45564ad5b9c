"""The column names of a sweep's runs.csv, shared by the sweep that writes it and the report that reads it.

Kept apart from :mod:`mmocap.sweep` so that reading a runs.csv (:mod:`mmocap.report`) does not
import the sweep runner and what it needs (the tracker, Dask).
"""

from __future__ import annotations

RUNS_COLUMNS = (
    "sequence", "vertices", "evaluations", "strategy", "seed", "frames", "mean_error_mm",
    "eval_ms_per_frame", "frame_ms_per_frame", "fps", "status", "run_folder", "message",
)
"""runs.csv columns: the standard ones (docs/architecture.md, "Run outputs"), then the run folder
(relative to the sweep folder) and, for a failed run, its error's one line. A sweep writes the
columns of its extra grid keys between ``status`` and ``run_folder``."""
