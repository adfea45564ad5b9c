"""Sweeps: runs.csv bookkeeping, the sweep folder, resume after a kill, process pools and Dask."""

import json
from pathlib import Path

import pandas as pd
import pytest
from processes import default_sigint
from sweep_files import write_sweep

from mmocap import sweep as sweep_module
from mmocap.errors import MmocapError
from mmocap.sweep import TIMING_COLUMNS, run_sweep
from mmocap.sweep_spec import load_sweep


def test_a_grid_may_give_what_the_base_lacks(tmp_path):
    base = {"sequence": {"source": "humaneva", "root": "/data/HumanEva"}}
    path = write_sweep(tmp_path, {"sequence.subject": ["S1", "S2"], "sequence.action": ["Walking"]}, base=base)
    spec = load_sweep(path)
    assert [run.name for run in spec.runs] == [
        "S1_Walking_1__ev1500__v13695__s0__threads-simd__subject-S1__action-Walking",
        "S2_Walking_1__ev1500__v13695__s0__threads-simd__subject-S2__action-Walking",
    ]
    # a grid value that becomes a folder name cannot lead out of the sweep folder
    assert all(run.config.run_folder.parent == tmp_path / "out" / "runs" for run in spec.runs)
    run_sweep(spec, progress=False, runner=fake_runner, prepare=None)
    # the grid may grow, and the base is the same as long as the grid gives the subject
    grown = write_sweep(tmp_path, {"sequence.subject": ["S1", "S2", "S3"], "sequence.action": ["Walking"]}, base=base)
    assert run_sweep(load_sweep(grown), progress=False, runner=fake_runner, prepare=None).skipped == 2


# -- bookkeeping, with a fake runner ---------------------------------------------------------------


def fake_runner(config_dict, threads):
    """Writes a complete run as run_track does (4 frames: poses.csv, errors.csv, run.json), fails for
    seed 13; picklable for the pool."""
    import numpy as np

    from mmocap.body import MARKER_NAMES
    from mmocap.config import TrackConfig
    from mmocap.run_folder import POSE_COLUMNS, config_digest, error_columns, error_row, format_pose_row, format_rows

    config = TrackConfig.model_validate(config_dict)
    if config.tracker.seed == 13:
        raise RuntimeError("seed 13 is unlucky\nsecond line")
    error = config.tracker.evaluations / 10.0
    summary = {"frames": 4, "mean_error_mm": error, "fitness_ms_per_frame": 1.0, "frame_ms_per_frame": 2.0, "fps": 500.0}
    folder = config.run_folder
    folder.mkdir(parents=True, exist_ok=True)
    first = config.sequence.first_frame or 6
    frames = range(first, first + 4)
    poses = [format_pose_row(f, 0.2, config.tracker.evaluations, 1.0, 2.0, np.zeros(51)) for f in frames]
    errors = [error_row(f, len(MARKER_NAMES), error, np.full(len(MARKER_NAMES), error)) for f in frames]
    (folder / "poses.csv").write_text(format_rows(POSE_COLUMNS, poses))
    (folder / "errors.csv").write_text(format_rows(error_columns(MARKER_NAMES), errors))
    record = {"status": "complete", "config_digest": config_digest(config), "summary": summary}
    (folder / "run.json").write_text(json.dumps(record))
    return sweep_module._row(config, "complete", summary)


def test_failed_runs_are_recorded_and_retried_and_finished_ones_skipped(tmp_path):
    path = write_sweep(tmp_path, {"tracker.seed": [0, 13, 1], "tracker.evaluations": [100, 200]})
    calls = []

    def runner(config_dict, threads):
        calls.append((config_dict["tracker"]["seed"], config_dict["tracker"]["evaluations"]))
        return fake_runner(config_dict, threads)

    result = run_sweep(load_sweep(path), progress=False, runner=runner, prepare=None)
    assert (result.skipped, result.failed) == (0, 2) and len(calls) == 6
    table = pd.read_csv(tmp_path / "out" / "runs.csv", keep_default_na=False)
    assert table["seed"].tolist() == [0, 0, 13, 13, 1, 1]
    assert table["status"].tolist() == ["complete", "complete", "failed", "failed", "complete", "complete"]
    assert table["message"][2] == "RuntimeError: seed 13 is unlucky" and table["mean_error_mm"][2] == ""
    assert table["run_folder"][1] == "runs/S1_Walking__ev200__v13695__s0__threads-simd"
    assert json.loads((tmp_path / "out" / "sweep.json").read_text())["format"] == sweep_module.SWEEP_FORMAT
    calls.clear()
    again = run_sweep(load_sweep(path), progress=False, runner=runner, prepare=None)
    assert calls == [(13, 100), (13, 200)] and (again.skipped, again.failed) == (4, 2)
    assert pd.read_csv(tmp_path / "out" / "runs.csv", keep_default_na=False).equals(table)


def test_the_time_left_is_weighted_by_each_runs_evaluations_and_frames(tmp_path, monkeypatch, capsys):
    import re

    from mmocap import sweep_progress

    # Runs alternate 100 and 1000 evaluations over 4 frames; each takes 10 ms per evaluation-frame
    # of a fake clock: 4 s, 40 s, 4 s, 40 s. After the first (cheap) run 84 s are left, not the
    # 12 s that 4 s per run would give; after the second, 44 s.
    now = [0.0]
    monkeypatch.setattr(sweep_progress, "_clock", lambda: now[0])
    base = {"sequence": {"first_frame": 6, "last_frame": 9}}
    path = write_sweep(tmp_path, {"tracker.seed": [0, 1], "tracker.evaluations": [100, 1000]}, base=base)

    def runner(config_dict, threads):
        now[0] += config_dict["tracker"]["evaluations"] * 4 * 0.01
        return fake_runner(config_dict, threads)

    run_sweep(load_sweep(path), progress=True, runner=runner, prepare=None)
    shown = re.findall(r"(\d+)/4 runs [^\r\n]*?left=([0-9:]+)", capsys.readouterr().err)
    assert list(dict.fromkeys(shown)) == [("1", "01:24"), ("2", "00:44"), ("3", "00:40"), ("4", "00:00")]


def test_a_resumed_sweep_estimates_from_the_runs_of_this_execution(monkeypatch):
    from mmocap import sweep_progress

    now = [100.0]
    monkeypatch.setattr(sweep_progress, "_clock", lambda: now[0])
    left = sweep_progress.TimeLeft([500.0, 5000.0])  # the runs still to do; finished ones do not count
    assert left.seconds() is None and left.text() == "?"
    now[0] += 5.0
    left.done(500.0)
    assert left.seconds() == pytest.approx(50.0)  # 5 s per 500 evaluation-frames, 5000 to go


def test_a_runs_cost_is_its_evaluations_times_its_frames():
    from mmocap.config import TrackConfig
    from mmocap.sweep_progress import run_cost

    paper = TrackConfig.model_validate({"sequence": {"first_frame": 6, "last_frame": 65}, "tracker": {"evaluations": 1500}})
    assert run_cost(paper) == 1500 * 60
    # without a last frame the length is unknown: evaluations alone (runs of one sequence compare right)
    assert run_cost(TrackConfig.model_validate({"tracker": {"evaluations": 500}})) == 500
    # a refined run tracks its frames once more per refinement
    refined = {"tracker": {"evaluations": 500}, "background": {"refine_passes": 2}}
    assert run_cost(TrackConfig.model_validate(refined)) == 1500


def test_plan_counts_the_runs_left_and_their_cost_and_writes_nothing(tmp_path):
    from typer.testing import CliRunner

    from mmocap.cli import app

    base = {"sequence": {"first_frame": 6, "last_frame": 9}}
    run_sweep(load_sweep(write_sweep(tmp_path, {"tracker.seed": [0], "tracker.evaluations": [100, 1000]}, base=base)),
              progress=False, runner=fake_runner, prepare=None)
    grown = write_sweep(tmp_path, {"tracker.seed": [0, 1], "tracker.evaluations": [100, 1000]}, base=base)
    before = {p: p.read_bytes() for p in (tmp_path / "out").rglob("*") if p.is_file()}
    result = CliRunner().invoke(app, ["sweep", str(grown), "--plan"])
    assert result.exit_code == 0, result.output
    # seed 0 ran; seed 1 is left: (100 + 1000) evaluations x 4 frames
    assert "4 runs into " in result.output and "(2 finished, 2 to run: 4,400 evaluation-frames)" in result.output
    assert "grid: tracker.seed 2 x tracker.evaluations 2" in result.output
    assert "last run: S1_Walking__ev1000__v13695__s1__threads-simd" in result.output
    assert {p: p.read_bytes() for p in (tmp_path / "out").rglob("*") if p.is_file()} == before


def test_other_grid_keys_get_columns_and_separate_report_configurations(tmp_path):
    from mmocap.report import load_runs

    path = write_sweep(tmp_path, {"tracker.population": [14, 20], "tracker.evaluations": [100]})
    run_sweep(load_sweep(path), progress=False, runner=fake_runner, prepare=None)
    table = pd.read_csv(tmp_path / "out" / "runs.csv")
    assert table["tracker.population"].tolist() == [14, 20]
    assert list(table.columns[-3:]) == ["tracker.population", "run_folder", "message"]
    expected = ["ev100 v13695 tracker.population=14", "ev100 v13695 tracker.population=20"]
    assert load_runs(tmp_path / "out").configurations == expected


def test_arms_set_several_keys_at_once_and_are_reported_apart(tmp_path):
    from mmocap.config import TrackerConfig
    from mmocap.report import load_runs, split_runs

    arms = {"paper": {"tracker.optimizer": "cmaes", "tracker.search": "flat"}, "ours": {}}
    path = write_sweep(tmp_path, {"tracker.evaluations": [100, 200], "arm": ["paper", "ours"]},
                       base={"tracker": {"optimizer": "pso"}}, arms=arms)
    spec = load_sweep(path)
    assert [run.name for run in spec.runs][:2] == ["S1_Walking__ev100__v13695__s0__threads-simd__arm-paper",
                                                   "S1_Walking__ev100__v13695__s0__threads-simd__arm-ours"]
    paper, ours = spec.runs[0].config.tracker, spec.runs[1].config.tracker
    assert (paper.optimizer, paper.search, ours.optimizer) == ("cmaes", "flat", "pso")
    assert ours.search == TrackerConfig().search  # an empty arm is the base as it is
    run_sweep(spec, progress=False, runner=fake_runner, prepare=None)
    assert pd.read_csv(tmp_path / "out" / "runs.csv")["arm"].tolist() == ["paper", "ours"] * 2
    groups = split_runs(load_runs(tmp_path / "out"))
    configurations = ["ev100 v13695", "ev200 v13695"]
    assert [(g.folder, g.runs.configurations) for g in groups] == [("paper", configurations), ("ours", configurations)]
    # What an arm sets is not the base's: changing an arm changes its runs, not the sweep.
    arms["paper"]["tracker.optimizer"] = "de"
    again = write_sweep(tmp_path, {"tracker.evaluations": [100, 200], "arm": ["paper", "ours"]},
                        base={"tracker": {"optimizer": "pso"}}, arms=arms, name="again.yaml")
    assert run_sweep(load_sweep(again), progress=False, runner=fake_runner, prepare=None).skipped == 2


def test_a_raising_runner_in_a_process_pool_fails_only_its_run(tmp_path):
    path = write_sweep(tmp_path, {"tracker.seed": [13, 0, 1]})
    result = run_sweep(load_sweep(path), workers=2, progress=False, runner=fake_runner, prepare=None)
    assert [row["status"] for row in result.rows] == ["failed", "complete", "complete"]
    assert result.rows[0]["message"] == "RuntimeError: seed 13 is unlucky"


def test_incompatible_or_different_sweep_folders_are_refused_untouched(tmp_path):
    path = write_sweep(tmp_path, {"tracker.seed": [0]})
    run_sweep(load_sweep(path), progress=False, runner=fake_runner, prepare=None)
    record = tmp_path / "out" / "sweep.json"
    before = {p: p.read_bytes() for p in (tmp_path / "out").rglob("*") if p.is_file()}
    changed = write_sweep(tmp_path, {"tracker.seed": [0]}, base={"tracker": {"evaluations": 99}}, name="changed.yaml")
    with pytest.raises(MmocapError, match="sweep.json: holds a sweep of a different base config"):
        run_sweep(load_sweep(changed), progress=False, runner=fake_runner, prepare=None)
    record.write_text(json.dumps(dict(json.loads(record.read_text()), format=99)))
    before[record] = record.read_bytes()
    with pytest.raises(MmocapError, match="sweep.json: written by sweep format 99"):
        run_sweep(load_sweep(path), progress=False, runner=fake_runner, prepare=None)
    assert {p: p.read_bytes() for p in (tmp_path / "out").rglob("*") if p.is_file()} == before


def test_a_local_dask_cluster_runs_each_point_as_a_task(tmp_path):
    path = write_sweep(tmp_path, {"tracker.seed": [0, 13]})
    result = run_sweep(load_sweep(path), dask=True, workers=1, progress=False, runner=fake_runner, prepare=None)
    assert [row["status"] for row in result.rows] == ["complete", "failed"]
    assert result.rows[1]["message"] == "RuntimeError: seed 13 is unlucky"


def test_an_unreachable_scheduler_leaves_no_files(tmp_path, monkeypatch):
    monkeypatch.setattr(sweep_module, "SCHEDULER_TIMEOUT", "1s")
    spec = load_sweep(write_sweep(tmp_path, {"tracker.seed": [0]}))
    with pytest.raises(MmocapError, match=r"^--scheduler tcp://127.0.0.1:1: cannot connect to the Dask scheduler"):
        run_sweep(spec, scheduler="tcp://127.0.0.1:1", progress=False, runner=fake_runner, prepare=None)
    assert not (tmp_path / "out").exists()


def test_scheduler_and_dask_are_exclusive(tmp_path):
    spec = load_sweep(write_sweep(tmp_path, {"tracker.seed": [0]}))
    with pytest.raises(MmocapError, match="--dask: give either --scheduler"):
        run_sweep(spec, scheduler="tcp://localhost:1", dask=True, progress=False, runner=fake_runner, prepare=None)
    with pytest.raises(MmocapError, match="--workers: must be at least 1"):
        run_sweep(spec, workers=0, progress=False, runner=fake_runner, prepare=None)


def test_help_imports_neither_numba_nor_cma_nor_dask():
    import subprocess
    import sys

    code = (
        "import sys, typer; from mmocap.cli.sweep import sweep, report; app = typer.Typer(); "
        "app.command('sweep')(sweep); app.command('report')(report)\n"
        "try:\n    app(['sweep', '--help'])\nexcept SystemExit:\n    pass\n"
        "print(sorted(m for m in ('numba', 'cma', 'dask', 'distributed', 'matplotlib') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert "--scheduler" in out and out.strip().endswith("[]")


# -- the real thing: run_track on a short synthetic sequence ---------------------------------------

TINY_BASE = {
    "sequence": {"short": True, "cameras": ["C1", "C2"], "first_frame": 6, "last_frame": 9},
    "body": {"vertices": 2000},
    "tracker": {"search": "flat"},  # budgets of 50-150 evaluations: too small for the hierarchy's stages
    "background": {"background_frames": 10},
}
TINY_GRID = {"sequence.name": ["S1_Walking"], "tracker.evaluations": [50, 100, 150]}


def _without_timing(path: Path) -> pd.DataFrame:
    return pd.read_csv(path, keep_default_na=False).drop(columns=list(TIMING_COLUMNS))


@pytest.mark.slow
def test_tiny_sweep_killed_and_resumed_equals_one_on_a_dask_cluster(tmp_path, monkeypatch, short_sequence_root):
    from distributed import LocalCluster

    from mmocap import track
    from mmocap.report import write_report

    (tmp_path / "a").mkdir()
    # short_sequence_root is ROOT/short, where a short built-in sequence of root ROOT lives
    base = {**TINY_BASE, "sequence": {**TINY_BASE["sequence"], "root": str(short_sequence_root.parent)}}
    resumed = load_sweep(write_sweep(tmp_path / "a", TINY_GRID, base))
    real_run_track = track.run_track

    def interrupted(config, **options):
        # Ctrl-C in the middle of the second run, after two of its four frames
        def on_frame(done, error, seconds):
            if done == 2:
                raise KeyboardInterrupt

        return real_run_track(config, on_frame=on_frame if config.tracker.evaluations == 100 else None, **options)

    monkeypatch.setattr(track, "run_track", interrupted)
    with pytest.raises(KeyboardInterrupt):
        run_sweep(resumed, progress=False)
    monkeypatch.undo()
    runs_csv = resumed.folder / "runs.csv"
    assert pd.read_csv(runs_csv)["status"].tolist() == ["complete", "pending", "pending"]
    second = resumed.runs[1].config.run_folder
    assert json.loads((second / "run.json").read_text())["status"] == "running"
    assert len(pd.read_csv(second / "poses.csv")) == 2
    result = run_sweep(resumed, progress=False)
    assert (result.skipped, result.failed) == (1, 0)
    # The sequence's masks were computed once, before the runs, for the two cameras the runs use.
    cached = {p.parent.name.split("-")[0] for p in (short_sequence_root.parent / "mask-cache").rglob("*.masks")}
    assert cached == {"C1", "C2"}

    (tmp_path / "b").mkdir()
    uninterrupted = load_sweep(write_sweep(tmp_path / "b", TINY_GRID, base))
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=":0",
                      local_directory=str(tmp_path / "dask")) as cluster:
        on_dask = run_sweep(uninterrupted, scheduler=cluster.scheduler_address, progress=False)
    assert on_dask.failed == 0
    expected = _without_timing(uninterrupted.folder / "runs.csv")
    assert expected["status"].tolist() == ["complete"] * 3 and (expected["frames"] == 4).all()
    pd.testing.assert_frame_equal(_without_timing(runs_csv), expected)
    # the resumed run's poses are the uninterrupted run's, timing columns aside
    poses = [
        pd.read_csv(s.runs[1].config.run_folder / "poses.csv").drop(columns=["eval_ms", "frame_ms"])
        for s in (resumed, uninterrupted)
    ]
    pd.testing.assert_frame_equal(*poses)

    text = write_report(uninterrupted.folder).read_text()
    assert "| **rank** |" in text and "Friedman test on the errors: not computed" in text  # one sequence
    assert "the front is ev" in text and "Recommended: **ev" in text
    assert "errors_S1_Walking_short.png" in text


# -- killing a sweep stops its pool workers ------------------------------------------------------------


@pytest.fixture(scope="module")
def tiny_humaneva(tmp_path_factory):
    from mmocap.datasets.synthetic import generate_sequence

    root = tmp_path_factory.mktemp("humaneva")
    generate_sequence(root, "S1", "Walking", n_frames=10, seed=0, cameras=["C1", "C2"], image_scale=0.5)
    return root


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as stat:
            return stat.read().split(") ")[-1][0] != "Z"
    except FileNotFoundError:
        return False


@pytest.mark.slow
@pytest.mark.parametrize("signal_name", ["SIGINT", "SIGTERM"])
def test_killing_a_sweep_with_workers_stops_them(tmp_path, tiny_humaneva, signal_name):
    import signal
    import subprocess
    import sys
    import time

    base = {
        "sequence": {"source": "humaneva", "root": str(tiny_humaneva), "subject": "S1", "action": "Walking"},
        "body": {"vertices": 2000}, "tracker": {"evaluations": 20000}, "background": {"background_frames": 20},
    }
    path = write_sweep(tmp_path, {"tracker.seed": [0, 1]}, base=base)
    command = [sys.executable, "-m", "mmocap", "sweep", str(path), "--workers", "2", "-q"]
    with subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, preexec_fn=default_sigint) as sweep:
        try:
            # each run holds its folder's lock, which names the worker process running it
            deadline = time.monotonic() + 240
            locks = []
            while len(locks) < 2 and time.monotonic() < deadline and sweep.poll() is None:
                locks = [lock for lock in (tmp_path / "out" / "runs").glob("*/.lock") if lock.read_text().strip()]
                time.sleep(0.05)
            assert len(locks) == 2, "the two runs did not start"
            workers = [int(lock.read_text().split()[0]) for lock in locks]
            sweep.send_signal(getattr(signal, signal_name))
            signalled = time.monotonic()
            _, stderr = sweep.communicate(timeout=120)
            stopped_after = time.monotonic() - signalled
        finally:
            sweep.kill()
    # the runs (20,000 evaluations a frame) are far from done: the workers were stopped, not awaited
    assert stopped_after < 30 and sweep.returncode == 130 and "Traceback" not in stderr, stderr
    time.sleep(0.5)
    assert [pid for pid in workers if _alive(pid)] == []
    table = pd.read_csv(tmp_path / "out" / "runs.csv")
    assert table["status"].tolist() == ["pending", "pending"] and not (tmp_path / "out" / ".lock").exists()


def _forget_in_record(folder, key):
    """Make the sweep.json in ``folder`` what it was before ``tracker.<key>`` existed."""
    record = json.loads((folder / "sweep.json").read_text())
    del record["base"]["tracker"][key]
    (folder / "sweep.json").write_text(json.dumps(record))


def test_a_sweep_folder_from_before_a_config_key_existed_resumes_while_the_key_is_at_its_default(tmp_path):
    hierarchical = {"search": "hierarchical"}
    path = write_sweep(tmp_path, {"tracker.seed": [0]}, base={"tracker": hierarchical})
    run_sweep(load_sweep(path), progress=False, runner=fake_runner, prepare=None)
    _forget_in_record(tmp_path / "out", "hierarchy_evaluations")
    assert run_sweep(load_sweep(path), progress=False, runner=fake_runner, prepare=None).skipped == 1
    changed = write_sweep(tmp_path, {"tracker.seed": [0]}, base={"tracker": dict(hierarchical, hierarchy_evaluations=1000)},
                          name="cap.yaml")
    with pytest.raises(MmocapError, match="different base config"):
        run_sweep(load_sweep(changed), progress=False, runner=fake_runner, prepare=None)


def test_a_sweep_folder_from_before_the_prediction_existed_matches_only_prediction_off(tmp_path):
    # Before tracker.prediction existed every run started at the previous pose: its absence means 0,
    # not the default, so such a folder is not taken for a sweep with the default prediction.
    off = write_sweep(tmp_path, {"tracker.seed": [0]}, base={"tracker": {"prediction": 0.0}}, name="off.yaml")
    run_sweep(load_sweep(off), progress=False, runner=fake_runner, prepare=None)
    _forget_in_record(tmp_path / "out", "prediction")
    assert run_sweep(load_sweep(off), progress=False, runner=fake_runner, prepare=None).skipped == 1
    with pytest.raises(MmocapError, match="different base config"):
        run_sweep(load_sweep(write_sweep(tmp_path, {"tracker.seed": [0]})), progress=False, runner=fake_runner, prepare=None)


# -- sweeps that go on ----------------------------------------------------------------------------------


def dying_runner(config_dict, threads):
    """fake_runner, but the worker process is killed (SIGKILL, as the out-of-memory killer does) for seed 13."""
    import os
    import signal

    if config_dict["tracker"]["seed"] == 13:
        os.kill(os.getpid(), signal.SIGKILL)
    return fake_runner(config_dict, threads)


def test_a_killed_pool_worker_fails_only_its_run_and_the_sweep_goes_on(tmp_path):
    path = write_sweep(tmp_path, {"tracker.seed": [0, 13, 1, 2, 3, 4]})
    result = run_sweep(load_sweep(path), workers=2, progress=False, runner=dying_runner, prepare=None)
    assert [row["status"] for row in result.rows] == ["complete", "failed", "complete", "complete", "complete", "complete"]
    assert result.rows[1]["message"].startswith("its worker process died (killed by SIGKILL) before the run ended")
    assert result.failed == 1
    table = pd.read_csv(tmp_path / "out" / "runs.csv", keep_default_na=False)
    assert table["status"].tolist() == [row["status"] for row in result.rows]


def test_a_dask_cluster_without_workers_is_reported_within_the_set_time(tmp_path, monkeypatch):
    import time

    from distributed import LocalCluster

    monkeypatch.setattr(sweep_module, "NO_WORKER_TIMEOUT", 2.0)
    monkeypatch.setattr(sweep_module, "WORKER_POLL", 0.2)
    spec = load_sweep(write_sweep(tmp_path, {"tracker.seed": [0, 1]}))
    with LocalCluster(n_workers=0, processes=False, dashboard_address=":0") as cluster:
        address = cluster.scheduler_address
        started = time.monotonic()
        with pytest.raises(MmocapError, match=rf"^--scheduler {address}: the Dask cluster has had no worker for 2 s and 2 run"):
            run_sweep(spec, scheduler=address, progress=False, runner=fake_runner, prepare=None)
        assert time.monotonic() - started < 30
    table = pd.read_csv(tmp_path / "out" / "runs.csv")
    assert table["status"].tolist() == ["pending", "pending"] and not (tmp_path / "out" / ".lock").exists()


def test_a_run_folder_of_another_config_is_told_apart(tmp_path):
    path = write_sweep(tmp_path, {"tracker.seed": [0], "arm": ["a"]}, arms={"a": {"tracker.prediction": 0.0}})
    spec = load_sweep(path)
    config = spec.runs[0].config
    assert not sweep_module.holds_another_config(config)  # no folder yet
    fake_runner(sweep_module.config_to_dict(config), None)
    assert not sweep_module.holds_another_config(config)  # its own run
    changed = config.model_copy(update={"tracker": config.tracker.model_copy(update={"prediction": 0.5})})
    assert sweep_module.holds_another_config(changed)


def test_a_truncated_sweep_json_names_the_recovery_that_works(tmp_path):
    path = write_sweep(tmp_path, {"tracker.seed": [0, 1]})
    run_sweep(load_sweep(path), progress=False, runner=fake_runner, prepare=None)
    record = tmp_path / "out" / "sweep.json"
    record.write_text(record.read_text()[:40])  # cut short
    with pytest.raises(MmocapError, match=r"sweep.json: unreadable \(.*\); delete it and run the same command again \(the "
                       r"finished runs are kept"):
        run_sweep(load_sweep(path), progress=False, runner=fake_runner, prepare=None)
    record.unlink()  # the advice: the runs are found again, none is run twice
    assert run_sweep(load_sweep(path), progress=False, runner=fake_runner, prepare=None).skipped == 2


@pytest.mark.parametrize("name", ["runs.csv", "sweep.json"])
def test_a_read_only_runs_csv_or_sweep_json_is_reported_not_replaced(tmp_path, name):
    path = write_sweep(tmp_path, {"tracker.seed": [0]})
    run_sweep(load_sweep(path), progress=False, runner=fake_runner, prepare=None)
    kept = tmp_path / "out" / name
    before = kept.read_bytes()
    kept.chmod(0o444)
    with pytest.raises(MmocapError, match=rf"{name}: is read-only, so it is not replaced"):
        run_sweep(load_sweep(write_sweep(tmp_path, {"tracker.seed": [0, 1]})), progress=False, runner=fake_runner, prepare=None)
    assert kept.read_bytes() == before


def test_a_sweep_file_in_its_own_output_is_not_written_over(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    spec = {"grid": {"tracker.seed": [0]}, "output": str(out)}
    path = out / "sweep.json"
    path.write_text(json.dumps(spec))  # JSON is YAML
    with pytest.raises(MmocapError, match=r"output \(.*\): is .*sweep.json, which this command reads"):
        run_sweep(load_sweep(path), progress=False, runner=fake_runner, prepare=None)
    assert json.loads(path.read_text()) == spec


def test_a_dangling_link_or_a_loop_as_the_sweep_folder_is_named_for_what_it_is(tmp_path):
    (tmp_path / "out").symlink_to(tmp_path / "gone")
    path = write_sweep(tmp_path, {"tracker.seed": [0]})
    with pytest.raises(MmocapError, match=r"sweep.yaml: output: .*out is a symbolic link to .*gone, which does not exist$"):
        load_sweep(path)
    assert not (tmp_path / "gone").exists()
    (tmp_path / "out").unlink()
    (tmp_path / "out").symlink_to(tmp_path / "out")
    with pytest.raises(MmocapError, match=r"sweep.yaml: output: .*out is a symbolic link that leads back to itself"):
        load_sweep(path)
    with pytest.raises(MmocapError, match=r"sweep.yaml: sequence.root: .*loop cannot be followed"):
        (tmp_path / "loop").symlink_to(tmp_path / "loop")
        load_sweep(write_sweep(tmp_path, {"tracker.seed": [0]}, base={"sequence": {"root": str(tmp_path / "loop")}}),
                   output=tmp_path / "elsewhere")


# -- the size of a sweep ----------------------------------------------------------------------------------


def _big_sweep(tmp_path, monkeypatch, runs=4):
    """A sweep of ``runs`` fake runs, with the asking threshold lowered to 2 runs."""
    from mmocap import sweep_spec

    monkeypatch.setattr(sweep_spec, "CONFIRM_RUNS", 2)
    real = sweep_module.run_sweep
    monkeypatch.setattr(sweep_module, "run_sweep", lambda spec, **options: real(spec, **dict(options, runner=fake_runner,
                                                                                                 prepare=None)))
    return write_sweep(tmp_path, {"tracker.seed": list(range(runs))})


def test_a_big_sweep_without_a_terminal_needs_yes(tmp_path, monkeypatch):
    from typer.testing import CliRunner

    from mmocap.cli import app

    path = _big_sweep(tmp_path, monkeypatch)
    result = CliRunner().invoke(app, ["sweep", str(path), "-q"])
    assert isinstance(result.exception, MmocapError), result.output
    assert str(result.exception) == f"{path}: 4 runs to run, more than 2: give --yes to run them (--plan shows them first)"
    assert not (tmp_path / "out").exists()
    result = CliRunner().invoke(app, ["sweep", str(path), "-q", "--yes"])
    assert result.exit_code == 0, result.output
    assert pd.read_csv(tmp_path / "out" / "runs.csv")["status"].tolist() == ["complete"] * 4
    # finished runs do not count: growing the grid by one asks nothing
    grown = write_sweep(tmp_path, {"tracker.seed": list(range(5))})
    assert CliRunner().invoke(app, ["sweep", str(grown), "-q"]).exit_code == 0


@pytest.mark.parametrize(("answer", "code"), [("n", 1), ("y", 0)])
def test_a_big_sweep_at_a_terminal_asks(tmp_path, answer, code):
    import os
    import pty
    import subprocess
    import sys

    path = write_sweep(tmp_path, {"tracker.seed": list(range(4))})
    # mmocap sweep with a terminal for its input, the threshold at 2 runs and the fake runner
    program = (
        "import sys; sys.path.insert(0, sys.argv[1])\n"
        "import mmocap.sweep_spec, mmocap.sweep, mmocap.cli\n"
        "from test_sweep import fake_runner\n"
        "mmocap.sweep_spec.CONFIRM_RUNS = 2\n"
        "real = mmocap.sweep.run_sweep\n"
        "mmocap.sweep.run_sweep = lambda spec, **options: real(spec, **dict(options, runner=fake_runner, prepare=None))\n"
        "sys.argv = ['mmocap', 'sweep', sys.argv[2], '-q']\n"
        "mmocap.cli.main()\n"
    )
    terminal, worker_side = pty.openpty()
    checkout = str(Path(__file__).resolve().parents[1])
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([checkout, os.environ.get("PYTHONPATH", "")])}
    with subprocess.Popen([sys.executable, "-c", program, str(Path(__file__).parent), str(path)], stdin=worker_side,
                          stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env) as process:
        os.close(worker_side)
        os.write(terminal, f"{answer}\n".encode())
        out, err = process.communicate(timeout=120)
    os.close(terminal)
    assert process.returncode == code, err
    assert "4 runs to run (more than 2). Run them?" in out
    assert (tmp_path / "out").exists() == (code == 0)
    if code:
        assert err.strip() == "nothing was run"


def test_the_yes_option_tells_the_threshold():
    from typer.testing import CliRunner

    from mmocap.cli import app
    from mmocap.sweep_spec import CONFIRM_RUNS

    assert f"{CONFIRM_RUNS:,}" in " ".join(CliRunner().invoke(app, ["sweep", "--help"]).output.split())


@pytest.mark.slow
def test_changing_an_arm_reruns_that_arms_runs_only(tmp_path, short_sequence_root):
    base = {**TINY_BASE, "sequence": {**TINY_BASE["sequence"], "root": str(short_sequence_root.parent), "last_frame": 7},
            "output": {"mask_cache_folder": str(tmp_path / "masks")}}
    arms = {"still": {"tracker.prediction": 0.0}, "moving": {}}
    grid = {"tracker.evaluations": [50], "arm": ["still", "moving"]}
    first = run_sweep(load_sweep(write_sweep(tmp_path, grid, base, arms=arms)), progress=False)
    assert [row["status"] for row in first.rows] == ["complete", "complete"]
    still = load_sweep(write_sweep(tmp_path, grid, base, arms=arms)).runs[0].config.run_folder
    before = json.loads((still / "run.json").read_text())["config_digest"]
    arms["still"] = {"tracker.prediction": 0.5}  # the docs: changing an arm reruns its runs
    again = run_sweep(load_sweep(write_sweep(tmp_path, grid, base, arms=arms, name="again.yaml")), progress=False)
    assert (again.skipped, again.failed) == (1, 0)
    assert [row["status"] for row in again.rows] == ["complete", "complete"]
    record = json.loads((still / "run.json").read_text())
    assert record["config_digest"] != before and record["config"]["tracker"]["prediction"] == 0.5
    assert len(pd.read_csv(still / "poses.csv")) == 2  # frames 6-7, tracked again from the start


@pytest.mark.parametrize("out", ["", "runs\nx"])
def test_sweep_out_that_is_no_folder_name_is_refused(tmp_path, monkeypatch, out):
    from typer.testing import CliRunner

    from mmocap.cli import app

    monkeypatch.chdir(tmp_path)
    path = write_sweep(tmp_path, {"tracker.seed": [0]})
    result = CliRunner().invoke(app, ["sweep", str(path), "--out", out, "--plan"])
    assert isinstance(result.exception, MmocapError) and str(result.exception).startswith("--out: "), result.output
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sweep.yaml"]
