"""Whether today's code would choose a committed run's start again: its pass tracked over the first
frames only, with the same inputs.

Usage::

    python scripts/start_recheck.py RUN [RUN ...] [--first-pass] [--work /tmp/start-recheck]

Each ``RUN`` is a finished run folder without keypoints. Its config is tracked again into
``WORK/<run>``, but only over the :data:`mmocap.track.HYPOTHESIS_FRAMES` frames in which the start
chooses its heading. The inputs are the run's own: all of its frames stay in the sequence, so the
background is fitted from the same frames. A refined run's first pass is copied as it is, so only
the refined pass is tracked again; with ``--first-pass`` the run's ``previous-pass`` is rechecked
instead. A run is ``same`` when the chosen hypothesis's mean fitness matches the committed
``start_choice`` to 1e-9. Hypotheses are searched deterministically, one after another, so a run
that chooses the same start tracks the same from there on. Used when a change touched only the start
(docs/recordings.md, "Four hypotheses kept").
"""

from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path

import mmocap.track as track
from mmocap.config import TrackConfig
from mmocap.inputs import PREVIOUS_PASS


def _moved_config(run: Path, folder: Path) -> dict:
    """``run``'s config, its output folder set to ``folder``."""
    config = json.loads((run / "run.json").read_text(encoding="utf-8"))["config"]
    config["output"]["folder"] = str(folder)
    return config


def recheck(run: Path, work: Path) -> dict:
    """The committed and the rechecked start choice of ``run``, tracked into ``work / run.name``."""
    committed = json.loads((run / "run.json").read_text(encoding="utf-8"))["start_choice"]
    folder = work / (f"{run.parent.name}-first-pass" if run.name == PREVIOUS_PASS else run.name)
    if folder.exists():
        shutil.rmtree(folder)
    folder.mkdir(parents=True)
    if (run / PREVIOUS_PASS / "run.json").is_file():  # the first pass as it was: only this pass is tracked
        shutil.copytree(run / PREVIOUS_PASS, folder / PREVIOUS_PASS)
        moved = json.loads((folder / PREVIOUS_PASS / "run.json").read_text(encoding="utf-8"))
        moved["config"] = _moved_config(run / PREVIOUS_PASS, folder / PREVIOUS_PASS)
        (folder / PREVIOUS_PASS / "run.json").write_text(json.dumps(moved), encoding="utf-8")
    whole = track._Loop.track
    track._Loop.track = lambda self, todo, *args, **kwargs: whole(self, todo[:track.HYPOTHESIS_FRAMES], *args, **kwargs)
    try:
        track.run_track(TrackConfig.model_validate(_moved_config(run, folder)), progress=False, note=lambda line: None)
    finally:
        track._Loop.track = whole
    again = json.loads((folder / "run.json").read_text(encoding="utf-8"))["start_choice"]
    same = abs(again["chosen"]["mean_fitness"] - committed["chosen"]["mean_fitness"]) < 1e-9
    return {"run": str(run), "committed": committed["chosen"], "again": again["chosen"], "same": same}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", type=Path, help="finished run folders tracked without keypoints")
    parser.add_argument("--first-pass", action="store_true", help="recheck each run's previous-pass instead")
    parser.add_argument("--work", type=Path, default=Path("/tmp/start-recheck"), help="where the short runs go")
    args = parser.parse_args(argv)
    for run in args.runs:
        row = recheck(run / PREVIOUS_PASS if args.first_pass else run, args.work)
        print(f"{row['run']}: {'same' if row['same'] else 'changed'}; committed "
              f"{row['committed']['heading_deg']:.1f} deg, mean fitness {row['committed']['mean_fitness']:.4f}; "
              f"again {row['again']['heading_deg']:.1f} deg, {row['again']['mean_fitness']:.4f}", flush=True)


if __name__ == "__main__":
    main()
