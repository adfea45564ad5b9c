"""Time per frame of a recording at several working resolutions, in alternated rounds.

Each round tracks the same frames once at every resolution (``mmocap track --recording FOLDER
--set sequence.image_scale=S``, a fresh run folder each time, the mask cache filled beforehand so
that only tracking is timed) and reads the time per frame from the run's ``run.json``; the table
gives the median over the rounds and the ratio to the first resolution. Alternating the
resolutions within each round keeps a load that changes during the measurement from favouring one.

    python scripts/recording_speed.py data/recordings/pose2sim-demo --scale 0.125 --scale 0.25 --scale 0.5
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np


def track(folder: Path, scale: float, out: Path, frames: int) -> dict:
    """One ``mmocap track`` run; its run.json summary."""
    command = [sys.executable, "-m", "mmocap", "track", "-q", "--recording", str(folder), "--out", str(out), "--overwrite",
               "--set", f"sequence.image_scale={scale}", "--set", f"sequence.last_frame={frames}",
               "--set", "body.vertices=27393"]  # the body of the published table (the default is 13,695 since)
    subprocess.run(command, check=True)
    return json.loads((out / "run.json").read_text())["summary"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folder", type=Path, help="the recording folder")
    parser.add_argument("--scale", type=float, action="append", required=True, help="a working resolution (repeatable)")
    parser.add_argument("--frames", type=int, default=30, help="frames tracked per run (from frame 1)")
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args()
    times: dict[float, list[float]] = {scale: [] for scale in args.scale}
    fitness: dict[float, list[float]] = {scale: [] for scale in args.scale}
    with tempfile.TemporaryDirectory() as scratch:
        for scale in args.scale:  # fills the mask cache: not timed
            track(args.folder, scale, Path(scratch) / "warm", args.frames)
        for round_ in range(args.rounds):
            for scale in args.scale:
                summary = track(args.folder, scale, Path(scratch) / f"{scale}", args.frames)
                times[scale].append(summary["frame_ms_per_frame"])
                fitness[scale].append(summary["fitness_ms_per_frame"])
                print(f"round {round_ + 1}, scale {scale}: {summary['frame_ms_per_frame']:.1f} ms a frame", file=sys.stderr)
    first = float(np.median(times[args.scale[0]]))
    print("| working scale | ms a frame (median) | fitness ms | ratio to the first | rounds |")
    print("| ---: | ---: | ---: | ---: | --- |")
    for scale in args.scale:
        median = float(np.median(times[scale]))
        rounds = ", ".join(f"{t:.0f}" for t in times[scale])
        print(f"| {scale} | {median:.1f} | {float(np.median(fitness[scale])):.1f} | {median / first:.2f} | {rounds} |")


if __name__ == "__main__":
    main()
