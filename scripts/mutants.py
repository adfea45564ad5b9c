"""A small mutation check: deliberate bugs, each applied alone to a scratch copy, the tests meant to catch it run.

Usage::

    python scripts/mutants.py                 # every mutant; exit 1 if a must-kill one survives
    python scripts/mutants.py --list          # the mutants, and whether their snippet is still in the code
    python scripts/mutants.py --only NAME ... # some of them (repeat --only)

For each mutant the repository (its tracked and untracked, not ignored, files; no ``__pycache__``)
is copied to a scratch folder under the system temp folder, the one snippet is replaced, and
``python -m pytest -x -q -p no:cacheprovider`` runs the mutant's tests in the copy with
``PYTHONPATH`` set to it, so that the copy's code is the one imported. The result is:

- ``killed``: a test failed (or the run timed out: the bug hangs something);
- ``survived``: every test passed, the bug went unnoticed;
- ``not applicable``: the old snippet is not in the file (the code moved: re-point the mutant),
  it is there more than once, or none of its test files exist.

The unmutated copy runs every selected test once first (the baseline): a selection that fails
without a mutant would "kill" everything, so the check stops there. Numba's cache lives in the
scratch folder (never the project's ``__pycache__``); the baseline warms it, and each mutant
starts from that cache minus the entries of the mutated module and of every module that imports
it (a numba function compiled against another module's constants or functions would otherwise
keep the unmutated version).

Runs take minutes (a mutant of a kernel recompiles it): use ``--only`` while working on a test.
"""

from __future__ import annotations

import argparse
import hashlib
import os
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
TIMEOUT_S = 900


@dataclass(frozen=True)
class Mutant:
    """One deliberate bug: ``old`` replaced by ``new`` in ``path``, to be caught by ``tests``.

    ``path`` may list files the code may have moved between, ``"a.py|b.py"``: the one holding
    ``old`` is mutated.
    ``tests`` are pytest arguments (files, node ids, ``-k`` expressions); ``must_kill`` marks the
    bugs the suite must catch (a survivor makes the exit status 1): the fitness (Eq. 6) and error
    (Eq. 8) arithmetic, the SIMD count box, a torn resume, the constant-velocity start, the HumanEva
    knee, the joint rotation, CMA-ES's step sizes and the recommendation's tie-break.
    """

    name: str
    path: str
    old: str
    new: str
    tests: tuple[str, ...]
    description: str
    must_kill: bool = False


def _m(name, path, old, new, tests, description, must_kill=False) -> Mutant:
    return Mutant(name, path, old, new, tuple(tests), description, must_kill)


#: The marker error's fast tests (the tracker's skin markers at the truth and at a known offset).
T_SKIN = ["tests/test_track.py", "-k", "marker_error_of or marker_error_grows"]
KB = "mmocap/kernels/base.py"
KN = "mmocap/kernels/naive.py"
KS = "mmocap/kernels/simd.py"
KCL = "mmocap/kernels/clusters.py"
KR = "mmocap/kernels/reference.py"
# The base module's tests and the contract's counts by hand (one patch of known side at a known pixel).
T_BASE = ["tests/test_kernels_base.py"] + [f"tests/test_kernels_contract.py::{name}" for name in (
    "test_one_patch_counts_by_hand", "test_a_body_out_of_view_in_one_camera_scores_one_there",
    "test_a_vertex_is_drawn_only_when_its_turned_normal_faces_the_camera",
    "test_a_point_falls_in_the_pixel_whose_centre_is_nearest")]
T_CONTRACT = ["tests/test_kernels_contract.py"]
T_TRACK = ["tests/test_track.py", "tests/test_run_folder.py"]
# The run-folder code (CSV writing, resume) may move from track.py into run_folder.py.
TRACK = "mmocap/track.py|mmocap/run_folder.py"
T_HE = ["tests/test_datasets_humaneva.py"]
T_PAPER = ["tests/test_paper_tables.py", "-k", "published_page_runs_csv"]
PAPER_RUN = "S1_Gestures__ev1500__v13695__s0__threads-simd__arm-default"
FLOOR_RUN = "S1_Gestures__ev1500__v27393__s0__threads-simd__arm-default"

MUTANTS: tuple[Mutant, ...] = (
    # -- the bugs the suite must catch: all must be killed ------------------------------------
    _m("eq6-model-empty-zero", KB, "(model - overlap) / (2 * model), 0.5)", "(model - overlap) / (2 * model), 0.0)",
       T_BASE, "Eq. 6: a model out of view (|M| = 0) costs 0 instead of 0.5", True),
    _m("eq6-mask-empty-zero", KB, "(foreground - overlap) / (2 * foreground), 0.5)",
       "(foreground - overlap) / (2 * foreground), 0.0)", T_BASE,
       "Eq. 6: an empty silhouette (|F| = 0) costs 0 instead of 0.5", True),
    _m("eq6-model-over-F", KB, "(model - overlap) / (2 * model)", "(model - overlap) / (2 * foreground)", T_BASE,
       "Eq. 6: the model term divided by |F| instead of |M|", True),
    _m("simd-box-row-short", KS, "bottom = max(bottom, slots[5 * s + 2] + slots[5 * s] - 1)",
       "bottom = max(bottom, slots[5 * s + 2] + slots[5 * s] - 2)", T_CONTRACT + ["-k", "border or one_pixel"],
       "simd: the count box stops one row short of the last patch row", True),
    _m("eq8-14-joints", TRACK, "return float(np.nanmean(distances)), distances",
       "return float(np.nanmean(distances[:14])), distances", T_TRACK, "Eq. 8: mean over 14 of the 15 joints", True),
    _m("eq8-cm-as-mm", TRACK, "distances = np.linalg.norm(estimated - truth, axis=1) * 1000.0",
       "distances = np.linalg.norm(estimated - truth, axis=1) * 100.0", T_TRACK,
       "Eq. 8: the error x100 (centimetres written as millimetres)", True),
    _m("resume-torn-row", TRACK, "done = min(len(pose_rows), len(error_rows))", "done = len(pose_rows)",
       T_TRACK, "resume: a poses row without its errors row (killed between the two writes) is kept", True),
    _m("prediction-ignored", TRACK, "start[:3] += share * (previous[:3] - before[:3])", "start[:3] += 0.0 * previous[:3]",
       T_TRACK, "the constant-velocity start: every frame starts at the previous pose", True),
    _m("knee-thigh-end-only", "mmocap/datasets/mocap.py",
       'out[side + "knee"] = 0.5 * (point(xf[s + "thigh"], thigh) + point(xf[s + "tibia"], 0.0))',
       'out[side + "knee"] = point(xf[s + "thigh"], thigh)', T_HE,
       "HumanEva knee: the thigh's end only, not its mean with the tibia's start", True),
    _m("frame-F-R-F", "mmocap/skeleton.py", "_matmul3(tmp, frame.T, rot)", "_matmul3(tmp, frame, rot)",
       ["tests/test_skeleton.py"], "joint rotation F R F instead of F R F^T", True),
    _m("one-step-size", "mmocap/search/cmaes.py", "CMA_stds=sigma / sigma.max(),", "CMA_stds=None,",
       ["tests/test_search_stage.py", "-k", "cmaes"], "CMA-ES: one step size for metres and radians", True),
    _m("tie-to-slower", "mmocap/report/statistics.py", "(float(np.hypot(*scaled[i])), points[i, 0])",
       "(float(np.hypot(*scaled[i])), -points[i, 0])", ["tests/test_report_statistics.py"],
       "recommendation: a tie goes to the slower configuration", True),
    # -- a wider set -------------------------------------------------------------------------------
    _m("patch-without-fill", KB, "focal[c] * PATCH_FILL * patch_side[j]", "focal[c] * patch_side[j]", T_BASE,
       "patch side from Eq. 4's l_r, not the triangle side"),
    _m("patch-capped-at-3", KB, "patch[p, c, j] = max(1, min(side, MAX_PATCH))", "patch[p, c, j] = max(1, min(side, 3))",
       T_BASE, "patches never larger than 3 pixels"),
    _m("cam-local-transposed", KB, "cam_local[p, c, j, k] = g[0, k] * d0 + g[1, k] * d1 + g[2, k] * d2",
       "cam_local[p, c, j, k] = g[k, 0] * d0 + g[k, 1] * d1 + g[k, 2] * d2", T_BASE,
       "back-face culling with the camera in the wrong frame (R instead of R^T)"),
    _m("fitness-sum-cameras", KB, "return (model_term + mask_term).mean(axis=1)", "return (model_term + mask_term).sum(axis=1)",
       T_BASE, "Eq. 7: the sum over cameras instead of the mean"),
    _m("reference-patch-offset", KR, "first = (side - 1) // 2", "first = side // 2", T_BASE,
       "reference: a patch starts side // 2 rows above its centre (even sides off by one)"),
    _m("reference-no-rounding", KR, "cols = np.floor(u[keep] + _HALF).astype(np.int64)",
       "cols = np.floor(u[keep]).astype(np.int64)", T_BASE, "reference: pixel columns truncated, not rounded"),
    _m("naive-last-row-dropped", KN, "for r in range(max(r0, 0), min(r0 + side, height)):",
       "for r in range(max(r0, 0), min(r0 + side, height - 1)):", T_BASE, "naive: the last image row is never drawn"),
    _m("naive-no-culling", KN, "if not ((nx[k] * cl[0] + ny[k] * cl[1]) + nz[k] * cl[2]) > ndotv[k]:",
       "if not ((nx[k] * cl[0] + ny[k] * cl[1]) + nz[k] * cl[2]) > -np.inf:", T_BASE,
       "naive: back-facing vertices are drawn too"),
    _m("simd-top-rows-dropped", KS, "& (row0 > -f_side) & (row0 < f_height)", "& (row0 > -f_side + 1) & (row0 < f_height)",
       T_BASE, "simd: a patch whose top row is side - 1 rows above the image is dropped"),
    _m("simd-box-right-short", KS, "right = min(u_hi - first + side + 2.0, width - 1.0)",
       "right = min(u_hi - first + side + 2.0, width - 65.0)", T_CONTRACT + ["-k", "border or one_pixel"],
       "simd: the joint box misses the last word of a row"),
    _m("cone-cull-sign", KCL, "along * cos_t[i] + across * sin_t[i] + rho[i] + 1e-6",
       "along * cos_t[i] + across * sin_t[i] - rho[i] + 1e-6",
       T_CONTRACT + ["tests/test_kernels_clusters.py", "-k", "reference or cluster"],
       "simd: the cone test ignores the cluster's extent (culls visible vertices)"),
    _m("threads-overlap", KN, "            overlap[p, c] = (m + foreground[c] - x) // 2\n\n\n#",
       "            overlap[p, c] = (m + foreground[c] - x) // 2 + (p == 1)\n\n\n#", T_CONTRACT + ["-k", "reference"],
       "threads: a wrong |M∩F| for the second pose only"),
    _m("rotation-sign", "mmocap/skeleton.py", "out[0, 1] = cz * sy * sx - sz * cx", "out[0, 1] = cz * sy * sx + sz * cx",
       ["tests/test_skeleton.py"], "Rz Ry Rx: one sign wrong"),
    _m("fk-offset-unrotated", "mmocap/skeleton.py",
       "g[r, 3] = gp[r, 3] + gp[r, 0] * offsets[j, 0] + gp[r, 1] * offsets[j, 1] + gp[r, 2] * offsets[j, 2]",
       "g[r, 3] = gp[r, 3] + offsets[j, r]", ["tests/test_skeleton.py"], "forward kinematics: offsets not rotated by the parent"),
    _m("limits-in-degrees", "mmocap/skeleton.py", "np.radians(lo), np.radians(hi)", "lo, hi", ["tests/test_skeleton.py"],
       "joint limits read as radians (the YAML holds degrees)"),
    _m("bounds-not-clipped", "mmocap/search/stage.py", "inside = np.clip(raw, self.lower, self.upper)", "inside = raw",
       ["tests/test_search_stage.py"], "candidates (CMA-ES's samples) evaluated outside the joint limits"),
    _m("best-unclipped", "mmocap/search/stage.py", "self.best_x = float(values[i]), inside[i].copy()",
       "self.best_x = float(values[i]), raw[i].copy()", ["tests/test_search_stage.py"],
       "a stage's best pose is the candidate before clipping into the limits"),
    _m("budget-remainder-skipped", "mmocap/search/stage.py", "        values = space.evaluate(candidates[: space.left])\n",
       "        if len(candidates) > space.left:\n            break\n        values = space.evaluate(candidates)\n",
       ["tests/test_search_stage.py"], "the last partial generation is not evaluated (budget not spent exactly)"),
    _m("friedman-ranks-reversed", "mmocap/report/statistics.py", "rankdata(values, axis=1)", "rankdata(-values, axis=1)",
       ["tests/test_report_statistics.py"], "Friedman: the highest error ranks first"),
    _m("pareto-equal-dominates", "mmocap/report/statistics.py", "np.all(q <= p) and np.any(q < p)", "np.all(q <= p)",
       ["tests/test_report_statistics.py"], "Pareto: equal points dominate each other"),
    _m("recommend-l1", "mmocap/report/statistics.py", "float(np.hypot(*scaled[i]))", "float(scaled[i].sum())",
       ["tests/test_report_statistics.py"], "recommendation: L1 distance to utopia instead of Euclidean"),
    _m("run-cost-no-frames", "mmocap/sweep_progress.py", "return float(config.tracker.evaluations * frames)",
       "return float(config.tracker.evaluations)", ["tests/test_sweep.py", "-k", "cost"],
       "sweep time left: a run's cost leaves out its frame count"),
    _m("time-left-per-run", "mmocap/sweep.py", "time_left.done(run_cost(run.config))", "time_left.done(1.0)",
       ["tests/test_sweep.py", "-k", "time_left"], "sweep time left: finished runs counted, not their cost"),
    _m("searches-ranked-together", "mmocap/report/groups.py",
       "keys = [column for column in GROUP_COLUMNS if column in runs.extra]", "keys = []",
       ["tests/test_report_groups.py", "-k", "paper_grid"], "report: both searches' 24 configurations in one Friedman test"),
    _m("report-negative-error", "mmocap/report/runs.py",
       '_check_range(used["mean_error_mm"], frame, "mean_error_mm", source, False,',
       '_check_range(used["mean_error_mm"].abs(), frame, "mean_error_mm", source, False,',
       ["tests/test_report_runs.py", "-k", "negative"], "runs.csv: a negative error is read as its size"),
    _m("report-count-overflow", "mmocap/report/runs.py", "~values.between(lowest, LARGEST_COUNT)", "(values < lowest)",
       ["tests/test_report_runs.py", "-k", "count"], "runs.csv: a count past 2**53 (1e20) overflows int64"),
    _m("report-repeated-run-averaged", "mmocap/report/runs.py", "    _check_one_row_per_run(used, source)\n", "",
       ["tests/test_report_runs.py", "-k", "one_run"], "runs.csv: two rows of one run averaged as two seeds"),
    _m("report-cut-file-not-complete", "mmocap/report/runs.py", "    check_whole_rows(text, source)\n", "",
       ["tests/test_report_runs.py", "-k", "cut"], "runs.csv: a file cut in its last row read as a run not complete"),
    _m("report-group-folders-collide", "mmocap/report/groups.py", "    _check_folder_names(values, keys, runs.source)\n", "",
       ["tests/test_report_groups.py", "-k", "folder or empty"], "report: groups x.y and x_y written into one folder"),
    _m("paper-cells-wrong-search", "scripts/paper_tables.py", '"table3_flat": _arm_table3(tables["flat-cmaes"], numbers)',
       '"table3_flat": _arm_table3(tables["default"], numbers)', ["tests/test_paper_tables.py", "-k", "published_page"],
       "paper page: the default arm's Table 3 written under the flat-cmaes heading"),
    # The published page cannot drift from what it is made of: each edit below must fail the drift test.
    _m("paper-page-number", "docs/paper.md", "| 27393 | 1500 | 49.9 | 4.83 | 941 | 29.9 |",
       "| 27393 | 1500 | 49.9 | 4.83 | 941 | 28.9 |", T_PAPER, "paper page: one of our numbers typed over"),
    _m("paper-typed-in-number", "results/paper/paper_numbers.yaml", "S1 walking: [0.0830, 0.0486,",
       "S1 walking: [0.0830, 0.0468,", T_PAPER, "paper's numbers: one Table 3 value edited, the page not regenerated"),
    _m("paper-run-json", f"results/paper/runs/{PAPER_RUN}/run.json", '"frame_ms_per_frame": 239.90721441641654',
       '"frame_ms_per_frame": 229.90721441641654', T_PAPER, "paper sweep: one run.json's frame time edited"),
    _m("paper-errors-row", f"results/paper/runs/{PAPER_RUN}/errors.csv", "\n6,3.37608168066491,", "\n6,3.47608168066491,",
       T_PAPER, "paper sweep: one errors.csv row's error edited"),
    _m("readme-number", "README.md", "27,393-vertex body to 11.1 mm in 325 ms", "27,393-vertex body to 10.1 mm in 325 ms",
       ["tests/test_readme.py"],
       "README: one of the paper study's figures typed over", must_kill=True),
    _m("floor-markers-row", "results/floor/markers.csv",
       "floor/all/runs/S1_Gestures__ev500__v27393__s0__threads-simd__arm-flat-cmaes,6,41.018704",
       "floor/all/runs/S1_Gestures__ev500__v27393__s0__threads-simd__arm-flat-cmaes,6,141.018704", T_PAPER,
       "floor study: one frame's marker error edited, the page not regenerated", must_kill=True),
    _m("floor-errors-row", f"results/floor/all/runs/{FLOOR_RUN}/errors.csv", "\n6,14.304873921482804,",
       "\n6,14.314873921482804,", T_PAPER, "floor study: one errors.csv row's error edited", must_kill=True),
    _m("floor-tables-stale", "results/floor/floor.md", "| 1500 | 49.9 |", "| 1500 | 48.9 |",
       ["tests/test_floor_tables.py", "-k", "committed"], "floor study: floor.md typed over", must_kill=True),
    _m("tracking-page-number", "docs/tracking.md", "| S1_Gestures | 65.4 | 19.0 |", "| S1_Gestures | 65.4 | 18.0 |",
       ["tests/test_tracking_tables.py", "-k", "published"], "tracking page: one of the lean sweep's numbers typed over"),
    _m("tracking-runs-csv", "results/sweeps/cmaes_lean/runs.csv", ",78.27452710360951,", ",68.27452710360951,",
       ["tests/test_tracking_tables.py", "-k", "published"], "lean sweep: one run's error edited in runs.csv"),
    _m("plot-band-mean", "mmocap/plots.py", "low[known] = np.nanmin(per_joint_mm[known], axis=1)",
       "low[known] = np.nanmean(per_joint_mm[known], axis=1)", ["tests/test_plots.py"],
       "error figure: the band's lower edge is the mean joint, not the best"),
    _m("plot-run-median", "mmocap/plots.py", "mean = float(np.nanmean(error_mm))", "mean = float(np.nanmedian(error_mm))",
       ["tests/test_plots.py"], "error figure: the 'run mean' line is the median"),
    _m("plot-axis-unit", "mmocap/plots.py", 'axes.set_ylabel("joint error (mm)")', 'axes.set_ylabel("joint error")',
       ["tests/test_plots.py"], "error figure: the y axis loses its unit"),
    _m("plot-fitness-series", "mmocap/plots.py", 'axes.plot(frames, fitness, color="tab:green"',
       'axes.plot(frames, fitness[::-1], color="tab:green"', ["tests/test_plots.py"],
       "fitness figure: the values are not in frame order"),
    _m("bench-per-pose-only", "mmocap/bench.py", "us_per_eval=median / (population * n_cameras) * 1e6",
       "us_per_eval=median / population * 1e6", ["tests/test_bench.py"], "bench: microseconds per pose, not per (pose, camera)"),
    _m("bench-speedup-inverted", "mmocap/bench.py", 'speedup_vs_naive=medians["naive", part] / median',
       'speedup_vs_naive=median / medians["naive", part]',
       ["tests/test_bench.py"], "bench: the speedup over naive inverted"),
    _m("bench-min-is-max", "mmocap/bench.py", "us_per_eval_min=min(times)", "us_per_eval_min=max(times)",
       ["tests/test_bench.py"], "bench: the 'min' column holds the slowest call"),
    _m("bench-first-call-timed", "mmocap/bench.py", "times[key].append(time.perf_counter() - start)",
       "times[key].append(time.perf_counter() - start + (len(times[key]) == 0))", ["tests/test_bench.py"],
       "bench: the first timed call carries the compile time (1 s extra)"),
    _m("patch-side-l_t", "mmocap/body.py", "    return mean_side / math.sqrt(2.0)\n", "    return mean_side\n",
       ["tests/test_body.py", "-k", "patch_side"], "Eq. 4: l_r = l_t, not l_t / sqrt(2)"),
    _m("knee-mean-weights", "mmocap/datasets/mocap.py",
       'out[side + "knee"] = 0.5 * (point(xf[s + "thigh"], thigh) + point(xf[s + "tibia"], 0.0))',
       'out[side + "knee"] = point(xf[s + "tibia"], 0.0)', T_HE, "HumanEva knee: the tibia's start only"),
    _m("elbow-shoulder-end-only", "mmocap/datasets/mocap.py",
       'out[side + "elbow"] = 0.5 * (point(shoulder, -upper) + point(elbow, 0.0))',
       'out[side + "elbow"] = point(shoulder, -upper)', T_HE, "HumanEva elbow: the upper arm's end only"),
    _m("shoulder-tilt-sign", "mmocap/datasets/mocap.py", "shoulder = xf[s + \"shoulder\"] @ _y_rotation(-tilt)",
       "shoulder = xf[s + \"shoulder\"] @ _y_rotation(tilt)", T_HE, "HumanEva: the shoulder offset tilts the wrong way"),
    _m("wrist-wrong-direction", "mmocap/datasets/mocap.py", 'out[side + "wrist"] = point(elbow, -lower)',
       'out[side + "wrist"] = point(elbow, lower)', T_HE, "HumanEva wrist: along +z of the forearm"),
    _m("pelvis-no-offset", "mmocap/datasets/mocap.py", "[[1, 0, 0, -50.0], [0, 1, 0, 0]", "[[1, 0, 0, 0.0], [0, 1, 0, 0]",
       T_HE, "HumanEva pelvis: the toolkit's 50 mm offset forgotten"),
    _m("torso-tilt-full-radius", "mmocap/datasets/mocap.py", "np.arctan2(torso_radius / 2.0, torso)",
       "np.arctan2(torso_radius, torso)", T_HE, "HumanEva thorax: the torso tilt from the radius, not half of it"),
    _m("float-magnitude-unchecked", "mmocap/config_input.py", "if not math.isfinite(value) or abs(value) > MAX_FLOAT:",
       "if not math.isfinite(value):", ["tests/test_config.py", "-k", "overflowing or not_numbers"],
       "config: a float of 1e308 taken (the searches then make NaN poses)"),
    _m("bool-as-number", "mmocap/config_input.py", "if isinstance(value, bool) and not _accepts(members, bool):",
       "if False:", ["tests/test_config.py", "-k", "true_false"], "config: tracker.evaluations=true read as 1"),
    _m("yaml-duplicate-kept", "mmocap/config_input.py", "            if duplicate:\n", "            if False:\n",
       ["tests/test_config_input.py", "-k", "twice"], "YAML: a key given twice, the last kept silently"),
    _m("frames-reversed-range", "mmocap/cli/data.py", "        if hi < lo:", "        if False:",
       ["tests/test_cli.py", "-k", "masks_frames"], "masks --frames 10-6: told the frames lie outside the usable ones"),
    _m("export-over-input", "mmocap/export.py",
       'atomic.check_not_input(atomic.check_target(output, source="--out"), inputs, source="--out")',
       'atomic.check_target(output, source="--out")', ["tests/test_export.py", "-k", "never_writes"],
       "export --out RUN/poses.csv replaces the run's own poses"),
    _m("calib-name-unchecked", "mmocap/calib.py", '        check_path_name(name, "name")\n', '        str(name)\n',
       ["tests/test_calib.py", "-k", "camera_name"], "calib: a camera named ../../evil writes outside the target folder"),
    _m("dead-worker-fails-all", "mmocap/sweep_pool.py", "                future.set_exception(WorkerDied(process.exitcode))\n",
       "                future.set_exception(WorkerDied(process.exitcode))\n                self._stopping.set()\n",
       ["tests/test_sweep_pool.py", "-k", "killed_worker"], "sweep pool: one killed worker fails every run not yet done"),
    _m("arm-change-not-rerun", "mmocap/sweep.py", "run_track(config, overwrite=holds_another_config(config), progress=False)",
       "run_track(config, progress=False)", ["tests/test_sweep.py", "-k", "changing_an_arm"],
       "sweep: a changed arm's runs fail with 'holds a run of a different config'"),
    # -- recordings: calibrations, working resolution, keypoints, plate-free masks, run folders -------------
    _m("qualisys-no-flip", "mmocap/qualisys.py", "rotation = _FLIP @ (u @ vt)", "rotation = u @ vt",
       ["tests/test_qualisys.py"], "Qualisys: the camera axes taken as OpenCV's (no 180-degree turn about x)"),
    _m("resize-no-pixel-centre", "mmocap/camera.py", "sx * (K[0, 2] + 0.5) - 0.5", "sx * K[0, 2]",
       ["tests/test_camera.py", "-k", "resized"], "working resolution: the principal point scaled without pixel centres"),
    _m("keypoints-no-pixel-centre", "mmocap/keypoints.py", "frame[..., 0] = sx * (frame[..., 0] + 0.5) - 0.5",
       "frame[..., 0] = sx * frame[..., 0]", ["tests/test_keypoints.py", "-k", "layout"],
       "keypoints rescaled to the working image without pixel centres"),
    _m("intact-rows-frame-unchecked", "mmocap/run_folder.py", "if pose[0] != str(int(expected[i])):", "if False:",
       ["tests/test_run_folder.py", "-k", "damaged"], "run folder: a row of another frame kept as if it were the next"),
    _m("masked-fit-keeps-the-person", "mmocap/background.py", "    keep = ~exclude", "    keep = np.ones_like(exclude)",
       ["tests/test_plate.py", "-k", "never_leaves"], "plate-free background: the person prior ignored"),
    _m("keypoint-term-uncapped", "mmocap/keypoint_fitness.py", "np.minimum(distance, 1.0), 1.0)", "distance, 1.0)",
       ["tests/test_keypoint_fitness.py"], "keypoint term: a far-off detection pulls without limit"),
    _m("skin-marker-wrong-vertex", "mmocap/track.py", "self.vertices = skin_marker_vertices(self.mesh)",
       "self.vertices = skin_marker_vertices(self.mesh) + 1", T_SKIN,
       "marker error: the tracker's skin markers one vertex off the placement rule", True),
    _m("skin-marker-error-in-metres", "mmocap/track.py", "[0] - truth, axis=1) * 1000.0", "[0] - truth, axis=1)",
       T_SKIN, "marker error: metres written as millimetres", True),
    _m("old-errors-header-not-kept", "mmocap/run_folder.py",
       "files = dataclasses.replace(files, error_columns=joints_only)  # a run from before the skin columns",
       "pass", ["tests/test_run_folder.py", "-k", "skin"],
       "resume: a run from before the skin columns is rewritten under the new header", True),
)


# -- running ----------------------------------------------------------------------------------


def _project_files() -> list[str]:
    """The repository's tracked and untracked, not ignored, files (relative paths).

    Outside a git checkout (an exported tree): every file but caches, data and results.
    """
    listing = subprocess.run(["git", "ls-files", "-co", "--exclude-standard", "-z"], cwd=REPO, capture_output=True)
    if listing.returncode == 0:
        names = listing.stdout.decode().split("\0")
    else:
        top, anywhere = {"data", "results", "build", ".git"}, {"__pycache__", ".pytest_cache"}
        parts = [p.relative_to(REPO).parts for p in REPO.rglob("*") if p.is_file()]
        names = ["/".join(q) for q in parts if q[0] not in top and not anywhere & set(q)]
    return sorted(p for p in names if p and "__pycache__" not in p and (REPO / p).is_file())


def _copy_repository(destination: Path, files: list[str]) -> None:
    if destination.exists():
        shutil.rmtree(destination)
    for relative in files:
        target = destination / relative
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(REPO / relative, target)


def _target(mutant: Mutant) -> str | None:
    """The one file of ``mutant.path`` ("a.py" or "a.py|b.py": where the code may have moved) holding the snippet."""
    holding = [p for p in mutant.path.split("|") if (REPO / p).is_file() and mutant.old in (REPO / p).read_text(encoding="utf-8")]
    return holding[0] if len(holding) == 1 else None


def _status(mutant: Mutant) -> str:
    """'ok', or why the mutant cannot be applied to the current code."""
    target = _target(mutant)
    if target is None:
        return "snippet not found (code moved?)"
    count = (REPO / target).read_text(encoding="utf-8").count(mutant.old)
    if count != 1:
        return f"snippet found {count} times"
    files = [t.split("::")[0] for t in mutant.tests if t.startswith("tests/")]
    missing = [f for f in files if not (REPO / f).is_file()]
    if files and len(missing) == len(files):
        return f"no test file exists ({', '.join(missing)})"
    return "ok"


def _test_args(tests: tuple[str, ...]) -> list[str]:
    """The pytest arguments, without test files that do not exist (yet)."""
    return [t for t in tests if not t.startswith("tests/") or (REPO / t.split("::")[0]).is_file()]


def _module_name(path: str) -> str:
    return path.removesuffix(".py").replace("/", ".")


def _stale_cache_stems(mutated: str, files: list[str]) -> set[tuple[str, str]]:
    """(folder, stem) of the mutated module and of every project module that imports it."""
    module = _module_name(mutated)
    stale = {(str(Path(mutated).parent), Path(mutated).stem)}
    for relative in files:
        if relative.endswith(".py") and relative.startswith("mmocap/"):
            text = (REPO / relative).read_text(encoding="utf-8")
            if module in text:
                stale.add((str(Path(relative).parent), Path(relative).stem))
    return stale


def _numba_cache_folder(source_folder: Path) -> str:
    """The folder numba's cache uses for sources in ``source_folder`` under NUMBA_CACHE_DIR.

    numba names it after the folder's last component and the SHA-1 of its absolute path
    (``_CacheLocator.get_suitable_cache_subpath``).
    """
    absolute = os.path.abspath(source_folder)
    return f"{os.path.basename(absolute)}_{hashlib.sha1(absolute.encode()).hexdigest()}"


def _prepare_cache(warm: Path, cache: Path, repo_copy: Path, stale: set[tuple[str, str]]) -> None:
    """``cache`` = a copy of ``warm`` without the entries of the ``stale`` modules of ``repo_copy``."""
    if cache.exists():
        shutil.rmtree(cache)
    if not warm.exists():
        cache.mkdir(parents=True)
        return
    shutil.copytree(warm, cache)
    for folder, stem in stale:
        for entry in (cache / _numba_cache_folder(repo_copy / folder)).glob(f"{stem}.*"):
            entry.unlink()


def _pytest(repo_copy: Path, cache: Path, args: list[str], timeout: float) -> tuple[str, float, str]:
    """Run pytest in the copy; ('passed' | 'failed' | 'timeout' | 'error', seconds, last output lines)."""
    env = dict(os.environ, PYTHONPATH=str(repo_copy), NUMBA_CACHE_DIR=str(cache), PYTHONDONTWRITEBYTECODE="1")
    command = ["nice", "-n", "10", sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", *args]
    start = time.perf_counter()
    try:
        run = subprocess.run(command, cwd=repo_copy, env=env, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return "timeout", time.perf_counter() - start, ""
    seconds = time.perf_counter() - start
    tail = "\n".join((run.stdout + run.stderr).strip().splitlines()[-3:])
    # pytest: 0 all passed, 1 some failed, 2 collection errors (a mutant that breaks an import).
    outcome = {0: "passed", 1: "failed", 2: "failed"}.get(run.returncode, "error")
    return outcome, seconds, tail


def _check_imports_copy(repo_copy: Path, cache: Path) -> None:
    env = dict(os.environ, PYTHONPATH=str(repo_copy), NUMBA_CACHE_DIR=str(cache))
    out = subprocess.run([sys.executable, "-c", "import mmocap; print(mmocap.__file__)"], cwd=repo_copy, env=env,
                         capture_output=True, text=True, check=True).stdout.strip()
    if not Path(out).resolve().is_relative_to(repo_copy.resolve()):
        raise SystemExit(f"the copy imports mmocap from {out}, not from {repo_copy}: cannot test mutants")


def _table(rows: list[tuple[Mutant, str, float]]) -> str:
    lines = ["| mutant | must kill | result | s | bug |", "| --- | --- | --- | ---: | --- |"]
    for mutant, result, seconds in rows:
        lines.append(f"| {mutant.name} | {'yes' if mutant.must_kill else ''} | {result} | {seconds:.0f} | {mutant.description} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--list", action="store_true", help="list the mutants and whether they apply, then stop")
    parser.add_argument("--only", action="append", metavar="NAME", help="run only this mutant (repeatable)")
    parser.add_argument("--no-baseline", action="store_true", help="skip the unmutated run (its cache warming too)")
    parser.add_argument("--timeout", type=float, default=TIMEOUT_S, help="seconds per pytest run (default %(default)s)")
    args = parser.parse_args(argv)

    names = [m.name for m in MUTANTS]
    if len(set(names)) != len(names):
        raise SystemExit("mutant names must be unique")
    selected = list(MUTANTS)
    if args.only:
        unknown = sorted(set(args.only) - set(names))
        if unknown:
            raise SystemExit(f"unknown mutant(s) {', '.join(unknown)}; see --list")
        selected = [m for m in MUTANTS if m.name in args.only]
    if args.list:
        for m in selected:
            print(f"{m.name:28s} {'must-kill' if m.must_kill else '         '} {_status(m):34s} {m.path}: {m.description}")
        return 0

    files = _project_files()
    scratch = Path(tempfile.mkdtemp(prefix="mmocap-mutants-"))
    repo_copy, warm, cache = scratch / "repo", scratch / "numba-warm", scratch / "numba"
    print(f"scratch folder: {scratch}", flush=True)
    try:
        applicable = [m for m in selected if _status(m) == "ok"]
        if not args.no_baseline and applicable:
            _copy_repository(repo_copy, files)
            warm.mkdir()
            _check_imports_copy(repo_copy, warm)
            selection = list(dict.fromkeys(t for m in applicable for t in _test_args(m.tests) if t.startswith("tests/")))
            outcome, seconds, tail = _pytest(repo_copy, warm, selection, args.timeout * 2)
            print(f"baseline ({len(selection)} test selections): {outcome} in {seconds:.0f} s", flush=True)
            if outcome != "passed":
                print(tail)
                raise SystemExit("the tests fail without any mutant; fix them first")
        rows = []
        for m in selected:
            status = _status(m)
            if status != "ok":
                rows.append((m, f"not applicable: {status}", 0.0))
                print(f"{m.name}: not applicable: {status}", flush=True)
                continue
            _copy_repository(repo_copy, files)
            relative = _target(m)
            target = repo_copy / relative
            target.write_text(target.read_text(encoding="utf-8").replace(m.old, m.new, 1), encoding="utf-8")
            _prepare_cache(warm, cache, repo_copy, _stale_cache_stems(relative, files))
            outcome, seconds, tail = _pytest(repo_copy, cache, _test_args(m.tests), args.timeout)
            result = {"failed": "killed", "timeout": "killed (timeout)", "passed": "survived"}.get(outcome, f"error: {tail}")
            rows.append((m, result, seconds))
            print(f"{m.name}: {result} ({seconds:.0f} s)", flush=True)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    print()
    print(_table(rows))
    survivors = [m.name for m, result, _ in rows if m.must_kill and not result.startswith("killed")]
    if survivors:
        print(f"\nmust-kill mutants not killed: {', '.join(survivors)}")
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
