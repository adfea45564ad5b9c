"""Score the floor study's runs as the paper does: skin points at the markers against the markers.

Usage::

    python scripts/floor_markers.py [--out results/floor/markers.csv]

The runs of ``results/floor/all`` and ``results/floor/knobs`` (configs/sweep_floor*.yaml) and the
27,393-vertex runs of ``results/paper`` were tracked before ``errors.csv`` carried the marker
error, so this scores their committed poses afterwards as the tracker now does
(:class:`mmocap.track.SkinMarkers`): the 8 skin markers placed on the tracker's own surface,
posed with each frame's tracked pose, against the subject's markers in the sequence's ground truth
(the paper's Eq. 8 on markers; HumanEva-I's scoring). It needs the sequences (``mmocap sweep`` made them) and
writes ``run,frame,marker_error_mm`` rows, the run named by its folder below ``results/``, for
frames 6-35 (the study's frames), atomically. ``scripts/floor_tables.py`` reads that file.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from mmocap import atomic  # noqa: E402
from mmocap.errors import MmocapError  # noqa: E402
from mmocap.inputs import body_subject, build_body, open_sequence  # noqa: E402
from mmocap.run_folder import read_poses, read_run_config  # noqa: E402
from mmocap.track import skin_markers_of  # noqa: E402

RESULTS = ROOT / "results"
SWEEPS = ("floor/all", "floor/knobs", "paper")
LAST_FRAME = 35
"""The study's frames are 6-35; results/paper's runs go on to 65."""
PAPER_VERTICES = 27393


def run_folders() -> list[Path]:
    """The floor study's run folders: both floor sweeps and results/paper's 27,393-vertex runs."""
    folders = []
    for sweep in SWEEPS:
        runs = pd.read_csv(RESULTS / sweep / "runs.csv", dtype=str, keep_default_na=False)
        if sweep == "paper":
            runs = runs[runs["vertices"] == str(PAPER_VERTICES)]
        folders += [RESULTS / sweep / folder for folder in runs[runs["status"] == "complete"]["run_folder"]]
    return folders


def score(folder: Path, cache: dict) -> pd.DataFrame:
    """``run, frame, marker_error_mm`` rows of one run folder's frames up to :data:`LAST_FRAME`."""
    config = read_run_config(folder)
    key = (str(config.sequence.root), config.sequence.name, config.sequence.subject_mismatch,
           config.sequence.calibration_error_px, str(config.body.measurements))
    if key not in cache:
        sequence = open_sequence(config, progress=False, generate=False)
        markers = skin_markers_of(sequence, build_body(config, sequence), body_subject(config, sequence))
        if markers is None:
            raise MmocapError("the sequence's ground truth has no skin markers", source=folder)
        cache[key] = (sequence.frames, markers, markers.truth(sequence))
    frames, markers, truth = cache[key]
    poses = read_poses(folder)
    keep = poses.frames <= LAST_FRAME
    index = np.searchsorted(frames, poses.frames[keep])
    errors = [markers.errors_mm(pose, truth[i])[0] for pose, i in zip(poses.poses[keep], index)]
    return pd.DataFrame({"run": str(folder.relative_to(RESULTS)), "frame": poses.frames[keep], "marker_error_mm": errors})


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, default=RESULTS / "floor" / "markers.csv")
    options = parser.parse_args(argv)
    try:
        cache: dict = {}
        folders = run_folders()
        tables = []
        for i, folder in enumerate(folders, 1):
            tables.append(score(folder, cache))
            if i % 50 == 0 or i == len(folders):
                print(f"{i}/{len(folders)} runs scored", file=sys.stderr)
    except MmocapError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    atomic.write_text(options.out, pd.concat(tables).to_csv(index=False, float_format="%.6f"))
    print(f"{options.out}: {len(folders)} runs")
    return 0


if __name__ == "__main__":
    sys.exit(main())
