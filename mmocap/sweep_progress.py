"""The sweep's progress bar: runs done and failed, and a time left weighted by each run's cost.

A sweep's runs differ tenfold in cost (500 against 5000 evaluations a frame), so the rate in runs
per second that tqdm would extrapolate from says little while cheap and dear runs alternate, and
is wrong by that factor when the cheap ones go first. The time left here is the time spent so far
(in this execution) scaled by the cost still to run over the cost finished, where a run's cost is
its evaluations times its frames (:func:`run_cost`): the fitness and the optimiser, which take
most of a frame once the masks are cached (docs/tracking.md), grow with the evaluations. A run
resumed after some of its frames counts its whole cost, so the estimate just after a resume is
a little high.
"""

from __future__ import annotations

import time
from collections.abc import Iterable

from mmocap.config import TrackConfig

_clock = time.monotonic
"""The clock the estimate reads (the tests replace it with a fake one)."""


def run_cost(config: TrackConfig) -> float:
    """A run's cost in evaluation-frames: evaluations per frame times frames, times its passes (a
    refined run, ``background.refine_passes``, tracks its frames once more per refinement).

    Parameters
    ----------
    config : TrackConfig
        The run's config. Its frame count is ``last_frame - first_frame + 1`` when both are set;
        otherwise the sequence's length is not known without opening it, and the cost is the
        evaluations alone (runs of the same sequence still compare right).

    Returns
    -------
    float
        Proportional to the run's expected time.
    """
    sequence = config.sequence
    frames = 1
    if sequence.first_frame is not None and sequence.last_frame is not None:
        frames = sequence.last_frame - sequence.first_frame + 1
    passes = config.background.refine_passes
    if passes == "auto":  # what it will be where the sequence has no keypoints (not known without opening it)
        passes = int(sequence.source == "recording" and not sequence.keypoints)
    return float(config.tracker.evaluations * frames * (1 + passes))


class TimeLeft:
    """The time left of a sweep, from the cost of the runs finished since it started.

    Parameters
    ----------
    costs : iterable of float
        :func:`run_cost` of every run still to do; the clock starts now.
    """

    def __init__(self, costs: Iterable[float]) -> None:
        self.start = _clock()
        self.remaining = float(sum(costs))
        self.finished = 0.0

    def done(self, cost: float) -> None:
        """Count one run of ``cost`` as finished (complete or failed)."""
        self.remaining = max(0.0, self.remaining - cost)
        self.finished += cost

    def seconds(self) -> float | None:
        """Estimated seconds left: elapsed × remaining cost / finished cost; None before any cost is finished."""
        if self.finished <= 0:
            return None
        return (_clock() - self.start) * self.remaining / self.finished

    def text(self) -> str:
        """The estimate as tqdm writes intervals (``1:01:40``, ``00:21``), or ``?`` before the first run ends."""
        from tqdm import tqdm

        seconds = self.seconds()
        return "?" if seconds is None else tqdm.format_interval(seconds)


def plan_text(sweep) -> str:
    """What ``mmocap sweep --plan`` prints: the runs, how many are finished, the cost still to run.

    Parameters
    ----------
    sweep : mmocap.sweep_spec.Sweep
        From :func:`mmocap.sweep_spec.load_sweep`; nothing is run or written.

    Returns
    -------
    str
        Lines: the count and folder, the grid's sizes, the first and last run folder names.
    """
    from mmocap.run_folder import finished_summary

    todo = [run for run in sweep.runs if finished_summary(run.config) is None]
    cost = sum(run_cost(run.config) for run in todo)
    sizes = " x ".join(f"{key} {len(values)}" for key, values in sweep.grid.items())
    return "\n".join([
        f"{sweep.source}: {len(sweep.runs)} runs into {sweep.folder} ({len(sweep.runs) - len(todo)} finished, "
        f"{len(todo)} to run: {cost:,.0f} evaluation-frames)",
        f"grid: {sizes} (the last varies fastest)",
        f"first run: {sweep.runs[0].name}",
        f"last run: {sweep.runs[-1].name}",
    ])


def progress_bar(total: int, done: int):
    """A tqdm bar of runs (``done`` of ``total`` already finished) without tqdm's own time left,
    which :class:`TimeLeft` replaces in the postfix; every update is drawn (runs are minutes apart)."""
    from tqdm import tqdm

    return tqdm(
        total=total, initial=done, unit="run", desc="sweep", dynamic_ncols=True, mininterval=0,
        bar_format="{l_bar}{bar}| {n_fmt}/{total_fmt} runs [{elapsed}{postfix}]",
    )
