"""``mmocap sweep`` (a grid of tracking runs into one runs.csv) and ``mmocap report`` (its analysis)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer


def sweep(
    config: Annotated[
        Path,
        typer.Argument(
            help="Sweep YAML: base (track-config sections) and/or base_config (a track config file, relative to the "
            "sweep file), grid (dotted config keys -> lists of values) and output (the sweep folder). "
            "See configs/sweep_quick.yaml and configs/sweep_paper.yaml."
        ),
    ],
    workers: Annotated[
        int,
        typer.Option(
            min=1,
            help="Runs in parallel. 1 runs them one by one in this process; N > 1 uses a local process pool "
            "(or, with --dask, a local Dask cluster) with cores // N numba threads per run.",
        ),
    ] = 1,
    scheduler: Annotated[
        str | None,
        typer.Option(
            help="Address of a running Dask scheduler (tcp://HOST:PORT); one task per run. Its workers must see the "
            "sweep folder and the sequences at the same absolute paths (a shared filesystem)."
        ),
    ] = None,
    dask: Annotated[
        bool, typer.Option("--dask", help="Run on a local Dask cluster of --workers single-threaded processes.")
    ] = False,
    out: Annotated[str | None, typer.Option(help="Sweep folder, instead of the file's output.")] = None,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar and no summary.")] = False,
    plan: Annotated[
        bool,
        typer.Option(
            "--plan", help="Print how many runs the grid has, how many are finished and the cost still to run; run nothing."
        ),
    ] = False,
    yes: Annotated[
        bool, typer.Option("--yes", "-y", help="Run more than 1,000 runs without asking (a run without a terminal needs it).")
    ] = False,
) -> None:
    """Run every grid point of a sweep as one tracking run, into runs.csv.

    Each grid point gets a run folder OUTPUT/runs/NAME, NAME spelling out
    the point; OUTPUT/runs.csv has one row per point, in grid order.
    Rerunning the same command skips finished runs and resumes the others.
    A failed run is recorded (status failed, with its error) and the sweep
    goes on; the exit status is then 1. Next: mmocap report OUTPUT.
    """
    from mmocap.atomic import output_path
    from mmocap.sweep import run_sweep
    from mmocap.sweep_spec import load_sweep

    spec = load_sweep(config, output=None if out is None else output_path(out, "--out"))
    if plan:
        from mmocap.sweep_progress import plan_text

        typer.echo(plan_text(spec))
        return
    if not yes:
        _confirm_size(spec, config)
    result = run_sweep(spec, workers=workers, scheduler=scheduler, dask=dask, progress=not quiet)
    failed = [row for row in result.rows if row["status"] == "failed"]
    if not quiet:
        typer.echo(
            f"{len(result.rows)} runs ({result.skipped} already finished, {len(failed)} failed): {result.runs_csv}\n"
            f"next: mmocap report {result.folder}"
        )
    for row in failed:
        typer.secho(f"failed: {row['run_folder']}: {row['message']}", err=True, fg=typer.colors.RED)
    if failed:
        raise typer.Exit(1)


def _confirm_size(spec, config: Path) -> None:
    """Ask before a sweep of more than ``CONFIRM_RUNS`` runs still to run: at a terminal, yes or no;
    without one, MmocapError saying how to go on."""
    import sys

    from mmocap.errors import MmocapError
    from mmocap.sweep import finished_row
    from mmocap.sweep_spec import CONFIRM_RUNS

    if len(spec.runs) <= CONFIRM_RUNS:
        return
    left = sum(finished_row(run.config) is None for run in spec.runs)
    if left <= CONFIRM_RUNS:
        return
    question = f"{config}: {left:,} runs to run (more than {CONFIRM_RUNS:,})"
    if not sys.stdin.isatty():
        raise MmocapError(f"{left:,} runs to run, more than {CONFIRM_RUNS:,}: give --yes to run them (--plan shows them "
                          "first)", source=config)
    if not typer.confirm(f"{question}. Run them?", default=False):
        typer.echo("nothing was run", err=True)
        raise typer.Exit(1)


def report(
    runs: Annotated[Path, typer.Argument(help="A sweep folder, or a runs.csv (also one assembled by hand with its columns).")],
    out: Annotated[Path | None, typer.Option(help="Report folder; default: report/ beside the runs.csv.")] = None,
) -> None:
    """Write report.md, CSV tables and PNG figures for a sweep (paper, sec. 6).

    Table 3 (mean error per sequence and configuration, seeds averaged, with
    Friedman ranks and test), time per frame and FPS (Table 1), FPS against
    evaluations (Fig. 3), Pareto fronts of time against error on means and
    on ranks (Fig. 4) with a recommended trade-off, and per-frame errors
    when the run folders are there. Runs of several tracker.search values
    get one such report per search, in report/<search>/, and a top
    report.md that sets them side by side.
    """
    from mmocap.report import write_report

    path = write_report(runs, out)
    typer.echo(f"report: {path}")
