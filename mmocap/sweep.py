"""Running a sweep (:mod:`mmocap.sweep_spec` reads the file) and its runs.csv.

``<output>/runs.csv`` holds one row per grid point in grid order and is rewritten (atomically)
after every finished run. Rerunning a sweep skips runs whose ``run.json`` is complete for the
same config digest and resumes the others (:func:`mmocap.track.run_track` resumes by itself), so
an interrupted sweep, run again, ends with the same runs.csv as an uninterrupted one (timing
columns aside).

One process at a time writes a sweep folder: :func:`run_sweep` holds its ``.lock``
(:func:`mmocap.locks.folder_lock`), as every run holds its run folder's.

Runs execute in-process, on a local process pool or on Dask; every path in a run's config is
absolute so that workers on other machines sharing the filesystem find the same folders.
"""

from __future__ import annotations

import contextlib
import copy
import csv
import io
import json
import math
import os
import signal
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mmocap import atomic
from mmocap.config import (
    ABSENT_MEANT,
    TrackConfig,
    config_to_dict,
    parse_track_config,
    pose_relevant,
)
from mmocap.errors import MmocapError
from mmocap.inputs import all_passes_ms_per_frame
from mmocap.runs_columns import RUNS_COLUMNS
from mmocap.sweep_progress import TimeLeft, progress_bar, run_cost
from mmocap.sweep_spec import SWEEP_FORMAT, Sweep, SweepRun, extra_columns, merge_sections, pop_dotted, varied_keys

SCHEDULER_TIMEOUT = "20s"
"""How long ``--scheduler`` tries to connect before the sweep gives up (and writes nothing)."""
NO_WORKER_TIMEOUT = 60.0
"""Seconds a Dask cluster may go without a worker while runs are left before the sweep stops (the
runs it had not finished stay pending in runs.csv)."""
WORKER_POLL = 1.0
"""Seconds between looks at the Dask cluster's workers."""
TIMING_COLUMNS = ("eval_ms_per_frame", "frame_ms_per_frame", "fps")
"""The runs.csv columns that differ between two executions of the same sweep."""
@dataclass(frozen=True)
class SweepResult:
    """The rows of runs.csv after a sweep, how many runs were already finished and how many failed."""

    folder: Path
    rows: list[dict[str, Any]]
    skipped: int
    failed: int

    @property
    def runs_csv(self) -> Path:
        return self.folder / "runs.csv"


# -- one run ----------------------------------------------------------------------------------------


def _row(config: TrackConfig, status: str, summary: dict[str, Any] | None = None, message: str = "") -> dict[str, Any]:
    """The runs.csv row of one run (its run_folder is filled in by the sweep)."""
    summary = summary or {}
    # What the run cost: a refined run's time per frame includes its previous passes'.
    fitness_ms, frame_ms = all_passes_ms_per_frame(config, summary.get("fitness_ms_per_frame"),
                                                   summary.get("frame_ms_per_frame"))
    return {
        "sequence": config.sequence.label,
        "vertices": config.body.vertices,
        "evaluations": config.tracker.evaluations,
        "strategy": config.tracker.strategy,
        "seed": config.tracker.seed,
        "frames": summary.get("frames"),
        "mean_error_mm": summary.get("mean_error_mm"),
        "eval_ms_per_frame": fitness_ms,
        "frame_ms_per_frame": frame_ms,
        "fps": None if not frame_ms else 1000.0 / frame_ms,
        "status": status,
        "run_folder": "",
        "message": message,
    }


def finished_row(config: TrackConfig) -> dict[str, Any] | None:
    """The row of a run whose folder already holds a complete run of this config, else None."""
    from mmocap.run_folder import finished_summary

    summary = finished_summary(config)
    return None if summary is None else _row(config, "complete", summary)


def _one_line(error: BaseException) -> str:
    text = str(error).strip().splitlines()
    return text[0] if isinstance(error, MmocapError) and text else f"{type(error).__name__}: {text[0] if text else ''}"


def run_one(config_dict: dict[str, Any], threads: int | None = None) -> dict[str, Any]:
    """Run one grid point (in this process, a pool worker or a Dask worker) and return its row.

    Parameters
    ----------
    config_dict : dict
        The run's resolved track config, as :func:`mmocap.config.config_to_dict` writes it
        (plain data, so that it pickles cheaply and across versions of pydantic).
    threads : int, optional
        numba threads for this run, so that parallel workers do not oversubscribe the cores.

    Returns
    -------
    dict
        The runs.csv row; an exception becomes status ``failed`` with its one line (the sweep
        goes on), but KeyboardInterrupt stops the sweep.
    """
    config = TrackConfig.model_validate(config_dict)
    try:
        if threads is not None:
            import numba

            numba.set_num_threads(max(1, min(threads, numba.config.NUMBA_NUM_THREADS)))
        from mmocap.track import run_track

        summary = run_track(config, overwrite=holds_another_config(config), progress=False)
    except Exception as error:  # noqa: BLE001 - every failure of one run is recorded, not raised
        return _row(config, "failed", message=_one_line(error))
    return _row(config, "complete", {**summary.__dict__, "fps": summary.fps})


def holds_another_config(config: TrackConfig) -> bool:
    """Whether the run's folder holds a run of another config: a grid point whose arm (or other
    setting outside the base) changed since it ran, which the sweep then runs again from the start
    (its folder is the sweep's own, ``runs/<name>``). An unreadable run.json is left to the run to report."""
    from mmocap.run_folder import config_digest, read_run_json

    try:
        record = read_run_json(config.run_folder)
    except MmocapError:
        return False
    return record is not None and record.get("config_digest") != config_digest(config)


def prepare_sequences(configs: Iterable[TrackConfig], progress: bool = True) -> None:
    """Generate the built-in synthetic sequences the runs need and fill their mask caches, once,
    before workers start (parallel workers would otherwise all make the same missing files at once)."""
    from mmocap.datasets import synthetic
    from mmocap.inputs import fill_masks, mask_cache_folder

    seen, filled = set(), set()
    for config in configs:
        spec = config.sequence
        key = (spec.name, str(spec.root), spec.short)
        if spec.source == "synthetic" and key not in seen:
            seen.add(key)
            synthetic.ensure_sequence(spec.name, spec.root, short=spec.short, progress=progress)
        # Each sequence's masks once, before the runs, which then only read them.
        data = config_to_dict(config)
        folder = mask_cache_folder(config)
        masks_key = json.dumps([data["sequence"], data["background"], str(folder.resolve()) if folder else None])
        if folder is not None and masks_key not in filled:
            filled.add(masks_key)
            fill_masks(config, progress=progress)


# -- the sweep folder -------------------------------------------------------------------------------


def _open_folder(sweep: Sweep) -> None:
    """Create the sweep folder, or check that an existing one holds this sweep in this format."""
    from mmocap.run_folder import read_json, write_json

    record_path = sweep.folder / "sweep.json"
    for path in (record_path, sweep.folder / "runs.csv"):
        atomic.check_not_input(path, [sweep.source], source=f"output ({sweep.folder})")
    try:
        previous = read_json(record_path)
    except MmocapError as error:
        raise MmocapError(f"{error}; delete it and run the same command again (the finished runs are kept: each is found "
                          "by its run folder), or choose another sweep output folder") from None
    if previous is not None:
        if previous.get("format") != SWEEP_FORMAT:
            raise MmocapError(
                f"written by sweep format {previous.get('format')!r}, this mmocap reads format {SWEEP_FORMAT}; "
                "choose another sweep output folder (nothing was changed)",
                source=record_path,
            )
        if not _same_base(previous, sweep.record()):
            raise MmocapError(
                "holds a sweep of a different base config; choose another sweep output folder (the grid may change, "
                "the base may not)",
                source=record_path,
            )
    try:
        write_json(record_path, sweep.record())
    except OSError as error:
        raise MmocapError(f"cannot write the sweep folder: {error.strerror}", source=f"output ({sweep.folder})") from None


def _same_base(previous: dict[str, Any], current: dict[str, Any]) -> bool:
    """Whether two sweep.json records have the same base, leaving out what either grid gives."""
    # Without the options of optimisers the base does not use: a record from before they existed matches.
    bases = [pose_relevant(copy.deepcopy(previous.get("base") or {})), pose_relevant(copy.deepcopy(current["base"]))]
    grid_keys = varied_keys(previous.get("grid") or {}, previous.get("arms") or {}) | varied_keys(
        current["grid"], current.get("arms") or {}
    )
    for base in bases:
        for key in grid_keys:
            pop_dotted(base, key)
    # A key the config gained after the previous record was written matches its absence at the
    # value it had before it existed: its default, or what ABSENT_MEANT says.
    defaults = merge_sections(config_to_dict(parse_track_config({}, source="the built-in default")), ABSENT_MEANT)
    _drop_added_defaults(*bases, defaults)
    return bases[0] == bases[1]


def _drop_added_defaults(old: dict[str, Any], new: dict[str, Any], defaults: dict[str, Any]) -> None:
    """Remove from ``new`` (in place) the keys ``old`` lacks whose value is their default."""
    for key in list(new):
        if key not in old:
            if key in defaults and new[key] == defaults[key]:
                del new[key]
        elif isinstance(new[key], dict) and isinstance(old[key], dict) and isinstance(defaults.get(key), dict):
            _drop_added_defaults(old[key], new[key], defaults[key])


def _csv_field(value: Any) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return ""
    return repr(value) if isinstance(value, float) else str(value)


def write_runs_csv(path: Path, rows: list[dict[str, Any]], extra: tuple[str, ...] = ()) -> None:
    """Write runs.csv atomically (floats in full precision, missing values empty), with the
    ``extra`` grid-key columns after the standard ones."""
    columns = RUNS_COLUMNS[:-2] + tuple(extra) + RUNS_COLUMNS[-2:]
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(columns)
    writer.writerows([_csv_field(row[column]) for column in columns] for row in rows)
    atomic.write_text(path, buffer.getvalue())


@contextlib.contextmanager
def _process_pool(workers: int):
    """``(submit, as_completed)`` of a :class:`mmocap.sweep_pool.ProcessPool`, whose dead worker
    fails only its run; its workers are all stopped when the block is left by an exception
    (Ctrl-C, SIGTERM), not left to finish their runs."""
    from concurrent.futures import as_completed

    from mmocap.sweep_pool import ProcessPool

    pool = ProcessPool(workers)
    try:
        yield pool.submit, as_completed
    except BaseException:
        pool.shutdown(terminate=True)
        raise
    pool.shutdown()


@contextlib.contextmanager
def _dask_client(workers: int, scheduler: str | None):
    """``(submit, as_completed)`` of a Dask cluster: the one at ``scheduler``, or a local one.

    Its ``as_completed`` raises MmocapError once the cluster has had no worker for
    :data:`NO_WORKER_TIMEOUT` seconds while runs are left (Dask would wait for one for ever).
    """
    from distributed import Client, LocalCluster

    with contextlib.ExitStack() as stack:
        if scheduler is not None:
            try:
                client = stack.enter_context(Client(scheduler, timeout=SCHEDULER_TIMEOUT))
            except (OSError, TimeoutError, ValueError) as error:
                raise MmocapError(f"cannot connect to the Dask scheduler: {error}", source=f"--scheduler {scheduler}") from None
        else:
            # ":0": a free port for the dashboard; 8787 may belong to another cluster on this machine.
            cluster = stack.enter_context(
                LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=":0")
            )
            client = stack.enter_context(Client(cluster))
        where = f"--scheduler {scheduler}" if scheduler is not None else "--dask"
        yield (lambda fn, *args: client.submit(fn, *args, pure=False)), lambda futures: _while_workers(client, futures, where)


def _while_workers(client, futures, where: str):
    """Yield Dask futures as they finish, or raise MmocapError naming ``where`` once the cluster
    has had no worker for :data:`NO_WORKER_TIMEOUT` seconds with futures left."""
    from distributed import wait

    pending = set(futures)
    alone_since = None
    while pending:
        try:
            done, pending = wait(pending, timeout=WORKER_POLL, return_when="FIRST_COMPLETED")
        except TimeoutError:
            done = set()
        yield from done
        if done or not pending:
            continue
        if client.scheduler_info(n_workers=-1).get("workers"):
            alone_since = None
        elif alone_since is None:
            alone_since = time.monotonic()
        elif time.monotonic() - alone_since >= NO_WORKER_TIMEOUT:
            raise MmocapError(f"the Dask cluster has had no worker for {NO_WORKER_TIMEOUT:g} s and {len(pending)} run(s) "
                              "are left; start workers and run the same command again (finished runs are kept)",
                              source=where)


@contextlib.contextmanager
def _sigterm_interrupts():
    """SIGTERM raises KeyboardInterrupt in the main thread while the block runs, so that a killed
    sweep stops its workers and keeps its runs.csv as Ctrl-C does."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def interrupt(signum, frame):
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def run_sweep(
    sweep: Sweep,
    *,
    workers: int = 1,
    scheduler: str | None = None,
    dask: bool = False,
    progress: bool = True,
    runner: Callable[[dict[str, Any], int | None], dict[str, Any]] = run_one,
    prepare: Callable[[Iterable[TrackConfig], bool], None] | None = prepare_sequences,
) -> SweepResult:
    """Run every unfinished grid point of a sweep and write its runs.csv.

    Parameters
    ----------
    sweep : Sweep
        From :func:`load_sweep`.
    workers : int
        Parallel runs: 1 runs them one after the other in this process; more use a local process
        pool (or a Dask LocalCluster with ``dask``), each worker with cores // workers numba threads.
    scheduler : str, optional
        ``tcp://HOST:PORT`` of a running Dask scheduler; its workers must see the sweep folder
        and the sequences at the same (absolute) paths.
    dask : bool
        Start a local Dask cluster of ``workers`` single-threaded worker processes.
    progress : bool
        A progress bar of runs done, failed and remaining, with the time left weighted by each run's
        evaluations × frames (:mod:`mmocap.sweep_progress`); the runs' own bars are always off.
    runner, prepare
        What runs one grid point, and what prepares the data before any runs (None: nothing);
        the defaults are :func:`run_one` and :func:`prepare_sequences`.

    Returns
    -------
    SweepResult
        Failed runs are in the rows with status ``failed``; the caller decides the exit status.

    Raises
    ------
    MmocapError
        Bad options, an unreachable scheduler (nothing is written then), a sweep folder that
        another process holds (its ``.lock``) or that holds another sweep.
    KeyboardInterrupt
        On Ctrl-C, and on SIGTERM while it runs: pool workers are stopped first, finished runs
        stay in runs.csv and unfinished ones resume next time.

    Notes
    -----
    Pool workers are spawned interpreters, which re-import the calling script: a script that
    calls this with ``workers > 1`` needs the ``if __name__ == "__main__":`` guard.
    """
    if workers < 1:
        raise MmocapError(f"must be at least 1, got {workers}", source="--workers")
    if scheduler is not None and dask:
        raise MmocapError("give either --scheduler (a running cluster) or --dask (a local one), not both", source="--dask")
    from mmocap.locks import folder_lock

    in_process = workers == 1 and scheduler is None and not dask
    with contextlib.ExitStack() as stack:
        stack.enter_context(_sigterm_interrupts())
        executor = None
        if not in_process:
            # Connect first: a scheduler that cannot be reached leaves no sweep folder behind.
            dask_cluster = scheduler is not None or dask
            executor = stack.enter_context(_dask_client(workers, scheduler) if dask_cluster else _process_pool(workers))
        atomic.make_folder(sweep.folder, source=f"output ({sweep.folder})")  # says what blocks it: a link, a device
        stack.enter_context(folder_lock(sweep.folder, "output"))
        return _run_locked(sweep, executor, None if scheduler is not None else max(1, (os.cpu_count() or 1) // workers),
                           progress, runner, prepare)


def _run_locked(sweep: Sweep, executor, threads: int | None, progress: bool, runner, prepare) -> SweepResult:
    """The body of :func:`run_sweep`, with the sweep folder locked; ``executor`` None runs in-process."""
    _open_folder(sweep)
    rows: list[dict[str, Any]] = []
    todo: list[SweepRun] = []
    extra = extra_columns(sweep)

    def located(run: SweepRun, row: dict[str, Any]) -> dict[str, Any]:
        return dict(row, run_folder=f"runs/{run.name}", **{key: run.values[key] for key in extra})

    for run in sweep.runs:
        row = finished_row(run.config)
        if row is None:
            row = _row(run.config, "pending")
            todo.append(run)
        rows.append(located(run, row))
    skipped = len(sweep.runs) - len(todo)
    write_runs_csv(sweep.folder / "runs.csv", rows, extra)
    if todo and prepare is not None:
        prepare([run.config for run in todo], progress)

    bar = time_left = None
    if progress:
        time_left = TimeLeft(run_cost(run.config) for run in todo)
        bar = progress_bar(len(rows), skipped)
    failed = 0

    def finish(run: SweepRun, row: dict[str, Any]) -> None:
        nonlocal failed
        rows[run.index] = located(run, row)
        failed += row["status"] == "failed"
        write_runs_csv(sweep.folder / "runs.csv", rows, extra)
        if bar is not None:
            time_left.done(run_cost(run.config))
            pending = sum(r["status"] == "pending" for r in rows)
            bar.set_postfix({"failed": failed, "remaining": pending, "left": time_left.text()}, refresh=False)
            bar.update(1)

    try:
        if executor is None:
            for run in todo:
                try:
                    row = runner(config_to_dict(run.config), None)
                except Exception as error:  # noqa: BLE001 - one run's failure is recorded, the sweep goes on
                    row = _row(run.config, "failed", message=_one_line(error))
                finish(run, row)
        else:
            submit, as_completed = executor
            futures = {submit(runner, config_to_dict(run.config), threads): run for run in todo}
            for future in as_completed(list(futures)):
                run = futures[future]
                try:
                    row = future.result()
                except Exception as error:  # noqa: BLE001 - a failed task or lost worker fails its run only
                    row = _row(run.config, "failed", message=_one_line(error))
                finish(run, row)
    finally:
        if bar is not None:
            bar.close()
    return SweepResult(sweep.folder, rows, skipped, failed)
