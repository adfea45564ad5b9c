"""How clearly the keypoint-free start chooses its heading, and whether it chooses right.

Usage::

    python scripts/start_choice.py RECORDING [RECORDING ...] --out results/recordings/start_choice.md
    python scripts/start_choice.py --read RUN [RUN ...] --out FILE

Each recording is tracked without keypoints over its first :data:`mmocap.track.HYPOTHESIS_FRAMES`
frames (the built-in default config with ``--set`` options of ``--set``, 27,393 vertices as the
recordings' study; run folders under ``--runs``, so a second call reads them back), and its
run.json's ``start_choice`` gives the heading chosen among the hypotheses, the runner-up's heading
gap and how much worse its mean fitness was. Where the recording has ground truth, the chosen
heading is compared with the subject's own (its hip line) at the last of those frames. One row per
recording, so the table shows whether a small fitness gap warns of a wrong heading
(:func:`mmocap.quality.cautions`).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from mmocap.atomic import write_text
from mmocap.body import MARKER_NAMES
from mmocap.config import load_track_config
from mmocap.datasets.recording import open_recording
from mmocap.first_pose import hip_heading
from mmocap.run_folder import read_run_json
from mmocap.track import HYPOTHESIS_FRAMES, run_track


def choice_row(recording: Path, runs: Path, sets: list[str]) -> dict:
    """The start choice of one recording, tracked into ``runs/<name>``."""
    parts = recording.resolve().parts
    name = f"{parts[-3]}-{parts[-1]}" if len(parts) >= 3 else parts[-1]  # the seeds' sequences share names
    folder = runs / name
    config = load_track_config(None, ["sequence.source=recording", f"sequence.root={recording}", "sequence.keypoints=false",
                                      "body.vertices=27393", f"sequence.last_frame={HYPOTHESIS_FRAMES}",
                                      f"output.folder={folder}", *sets])
    run_track(config, progress=False)
    return scored(name, read_run_json(folder)["start_choice"], recording)


def read_row(run: Path) -> dict:
    """The start choice of a run folder already tracked, against its recording's ground truth."""
    record = read_run_json(run)
    if record is None or not record.get("start_choice"):
        raise SystemExit(f"error: {run}: no run.json with a start_choice (a run tracked without keypoints)")
    parts = run.resolve().parts
    name = f"{parts[-2]}/{parts[-1]}" if parts[-1] == "previous-pass" else parts[-1]
    return scored(name, record["start_choice"], Path(record["config"]["sequence"]["root"]))


def scored(name: str, choice: dict, recording: Path) -> dict:
    """``choice`` with the chosen heading's error against the subject's hip line at the last frame
    compared, where ``recording`` has ground truth."""
    sequence = open_recording(recording, keypoints=False)
    truth = sequence.joints[choice["frames"] - 1]
    error = None
    if np.isfinite(truth).all():
        true_heading = np.degrees(hip_heading(truth, MARKER_NAMES)) % 360.0
        gap = abs(choice["chosen"]["heading_deg"] - true_heading) % 360.0
        error = float(min(gap, 360.0 - gap))
    return {"recording": name, "choice": choice, "heading_error_deg": error}


def markdown(rows: list[dict]) -> str:
    lines = ["| recording | runner-up's heading gap (deg) | runner-up's fitness gap | chosen heading's error (deg) |",
             "| --- | ---: | ---: | ---: |"]
    for row in sorted(rows, key=lambda r: (r["choice"]["fitness_gap"] is None, r["choice"]["fitness_gap"] or 0.0)):
        choice = row["choice"]
        gap = "" if choice["heading_gap_deg"] is None else f"{choice['heading_gap_deg']:.0f}"
        fitness = "" if choice["fitness_gap"] is None else f"{choice['fitness_gap']:.4f}"
        error = "" if row["heading_error_deg"] is None else f"{row['heading_error_deg']:.0f}"
        lines.append(f"| {row['recording']} | {gap} | {fitness} | {error} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("recordings", nargs="+", type=Path, help="recording folders (run folders with --read)")
    parser.add_argument("--read", action="store_true", help="read the start choice of run folders already tracked")
    parser.add_argument("--runs", type=Path, default=Path("results/recordings/start-choice-runs"),
                        help="where the short runs go")
    parser.add_argument("--set", dest="sets", action="append", default=[], help="a config override, KEY=VALUE")
    parser.add_argument("--out", type=Path, help="also write the table to this markdown file")
    args = parser.parse_args(argv)
    rows = []
    for recording in args.recordings:
        rows.append(read_row(recording) if args.read else choice_row(recording, args.runs, args.sets))
        print(rows[-1]["recording"], rows[-1]["choice"]["fitness_gap"], rows[-1]["heading_error_deg"], flush=True)
    table = markdown(rows)
    print(table, end="")
    if args.out:
        write_text(args.out, table)


if __name__ == "__main__":
    main()
