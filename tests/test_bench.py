"""``run_bench`` and the ``bench`` command on a tiny setting, and the ``opencv-triangles`` peer."""

from __future__ import annotations

import json

import numpy as np
import pytest
import typer
from scenes import tiny_scene
from typer.testing import CliRunner

from mmocap.bench import run_bench, to_json, to_table
from mmocap.cli.bench import bench
from mmocap.errors import MmocapError
from mmocap.kernels import make_evaluator
from mmocap.kernels.base import Scene, projection_parameters
from mmocap.kernels.reference import render_silhouette

TINY = dict(vertices=(600, 800), width=96, height=72, n_cameras=2, population=3, repeats=2)
STRATEGIES = ["numpy", "naive", "simd", "threads", "threads-simd", "opencv-triangles"]


@pytest.fixture(scope="module")
def result():
    return run_bench(STRATEGIES, **TINY)


def test_run_bench_has_a_row_per_strategy_and_size(result):
    assert [(row.strategy, row.vertices) for row in result.rows] == [(s, n) for n in (600, 800) for s in STRATEGIES]
    for row in result.rows:
        assert row.us_per_eval > 0 and row.us_per_eval_min > 0 and row.ms_per_call > 0
        assert 1 <= row.repeats <= 2 and row.first_call_s > 0
        assert row.speedup_vs_naive > 0 and row.speedup_vs_numpy > 0
    assert result.row("naive", 600).speedup_vs_naive == 1.0
    assert result.row("numpy", 800).speedup_vs_numpy == 1.0
    # The columns agree with each other: per-evaluation time is the call time over P * C, the
    # fastest call is no slower than the median, speedups are ratios of the same run's medians.
    for row in result.rows:
        assert row.us_per_eval * 3 * 2 / 1e3 == pytest.approx(row.ms_per_call)
        assert row.us_per_eval_min <= row.us_per_eval
        for base, speedup in (("naive", row.speedup_vs_naive), ("numpy", row.speedup_vs_numpy)):
            assert speedup == pytest.approx(result.row(base, row.vertices).ms_per_call / row.ms_per_call)


def test_json_and_table(result):
    data = json.loads(json.dumps(to_json(result)))
    assert set(data) >= {"machine", "settings", "rows", "first_call_s", "unit"}
    assert {"cpu", "cores", "numba_threads", "versions"} <= set(data["machine"])
    assert data["settings"]["population"] == 3 and data["settings"]["vertices"] == [600, 800]
    assert set(data["first_call_s"]) == set(STRATEGIES)
    assert {"strategy", "vertices", "us_per_eval", "speedup_vs_naive", "speedup_vs_numpy", "repeats"} <= set(data["rows"][0])
    table = to_table(result)
    assert all(f"| {name} |" in table for name in STRATEGIES) and "600 vertices" in table


def test_run_bench_rejects_unknown_strategies():
    with pytest.raises(MmocapError, match="unknown strategy"):
        run_bench(["fast"], **TINY)


def test_bench_command_writes_json(tmp_path):
    app = typer.Typer()
    app.command()(bench)
    out = tmp_path / "bench.json"
    args = ["-s", "simd", "-s", "naive", "--vertices", "600", "--width", "64", "--height", "48", "--cameras", "1",
            "--population", "2", "--repeats", "1", "--json", str(out)]
    run = CliRunner().invoke(app, args)
    assert run.exit_code == 0, run.output
    assert "| simd |" in run.stdout
    rows = json.loads(out.read_text())["rows"]
    assert [row["strategy"] for row in rows] == ["simd", "naive"]


@pytest.mark.parametrize("args", [["-s", "nope"], ["--vertices", "99"]])
def test_bench_command_rejects_bad_options(args):
    app = typer.Typer()
    app.command()(bench)
    run = CliRunner().invoke(app, ["--vertices", "600", "--width", "64", "--height", "48", *args])
    assert isinstance(run.exception, MmocapError)


@pytest.mark.parametrize("args", [["--population", "0"], ["--cameras", "9"], ["--seed", "-1"], ["--width", "4"]])
def test_bench_command_range_checks_name_the_option(args):
    app = typer.Typer()
    app.command()(bench)
    run = CliRunner().invoke(app, ["--vertices", "600", *args])
    assert run.exit_code == 2 and f"Invalid value for '{args[0]}'" in run.output


def test_bench_json_below_a_file_is_refused_before_timing(tmp_path):
    (tmp_path / "notes").write_text("mine")
    app = typer.Typer()
    app.command()(bench)
    run = CliRunner().invoke(app, ["-s", "nope-not-checked-yet", "--json", str(tmp_path / "notes" / "bench.json")])
    assert isinstance(run.exception, MmocapError) and "notes is a file, not a folder" in str(run.exception)
    assert "--json" in str(run.exception) and (tmp_path / "notes").read_text() == "mine"


def test_opencv_triangles_fitness_is_lower_for_the_true_pose():
    body, cameras, _, poses = tiny_scene(width=160, height=120, n_poses=1, seed=2)
    scene = Scene.from_body(body, cameras)
    params = projection_parameters(poses, scene)
    masks = np.stack([render_silhouette(params, scene, 0, c) for c in range(len(cameras))])
    evaluator = make_evaluator("opencv-triangles", body, cameras)
    evaluator.set_masks(masks)
    far = poses.copy()
    far[:, 0] += 0.4
    far[:, 3:] += 0.5
    fitness = evaluator.evaluate(np.vstack([poses, far]))
    assert np.all((fitness >= 0) & (fitness <= 1))
    assert fitness[0] < 0.2 < fitness[1]


class _Clock:
    """A fake ``time.perf_counter`` that only the fake evaluators move, by known amounts."""

    def __init__(self):
        self.now = 1000.0

    def perf_counter(self):
        return self.now


def _fake_strategies(monkeypatch, durations, setup_s=0.5, first_s=2.0):
    """Evaluators whose calls take ``durations[name]`` seconds in turn (cycled) on a fake clock.

    Returns the clock's log of (strategy, call) in the order the calls were made.
    """
    import types

    from mmocap import bench, kernels

    clock, log = _Clock(), []

    class Fake:
        def __init__(self, name):
            self.name, self.calls = name, 0
            clock.now += setup_s

        def set_masks(self, masks):
            pass

        def evaluate(self, poses):
            if self.calls == 0:
                clock.now += first_s
            else:
                sequence = durations[self.name]
                clock.now += sequence[(self.calls - 1) % len(sequence)]
                log.append(self.name)
            self.calls += 1
            return np.zeros(len(poses))

    monkeypatch.setattr(bench, "time", types.SimpleNamespace(perf_counter=clock.perf_counter))
    monkeypatch.setattr(kernels, "make_evaluator", lambda name, body, cameras: Fake(name))
    return log


def test_bench_arithmetic_on_known_call_times(monkeypatch):
    # population 3 x 2 cameras = 6 evaluations per call.
    _fake_strategies(monkeypatch, {"numpy": [0.030, 0.010, 0.020], "naive": [0.006], "simd": [0.003, 0.001, 0.002]})
    result = run_bench(["numpy", "naive", "simd"], vertices=(600,), width=64, height=48, n_cameras=2, population=3,
                       repeats=3, budget_s=10.0)
    numpy_row, naive_row, simd_row = (result.row(name, 600) for name in ("numpy", "naive", "simd"))
    assert [row.repeats for row in result.rows] == [3, 3, 3]
    assert numpy_row.us_per_eval == pytest.approx(0.020 / 6 * 1e6)  # the median call, not the mean (0.020) or the first
    assert numpy_row.us_per_eval_min == pytest.approx(0.010 / 6 * 1e6)
    assert numpy_row.ms_per_call == pytest.approx(20.0)
    assert simd_row.us_per_eval == pytest.approx(0.002 / 6 * 1e6) and simd_row.us_per_eval_min == pytest.approx(0.001 / 6 * 1e6)
    assert (numpy_row.speedup_vs_naive, naive_row.speedup_vs_naive, simd_row.speedup_vs_naive) == pytest.approx((0.3, 1.0, 3.0))
    speedups = (numpy_row.speedup_vs_numpy, naive_row.speedup_vs_numpy, simd_row.speedup_vs_numpy)
    assert speedups == pytest.approx((1.0, 20 / 6, 10.0))
    assert all(row.first_call_s == pytest.approx(2.0) and row.setup_s == pytest.approx(0.5) for row in result.rows)
    table = to_table(result)
    assert "| numpy | 3333.3 | 0.3x | 1.0x | 2.00 |" in table and "| simd | 333.3 | 3.0x | 10.0x | 2.00 |" in table


def test_bench_interleaves_the_strategies_and_stops_each_at_its_budget(monkeypatch):
    log = _fake_strategies(monkeypatch, {"numpy": [0.03], "naive": [0.006], "simd": [0.001]})
    result = run_bench(["numpy", "naive", "simd"], vertices=(600,), width=64, height=48, n_cameras=2, population=3,
                       repeats=20, budget_s=0.05)
    # numpy: 0.03, 0.06 s > 0.05 after 2 calls; naive: 9 calls reach 0.054 s; simd: all 20 repeats.
    assert [row.repeats for row in result.rows] == [2, 9, 20]
    assert log[:6] == ["numpy", "naive", "simd"] * 2  # rounds: one call of each strategy in turn
    assert log[6:9] == ["naive", "simd", "naive"]


def test_bench_json_on_a_full_disk_is_one_error_and_no_file(tmp_path):
    from test_atomic import file_size_limit

    app = typer.Typer()
    app.command()(bench)
    out = tmp_path / "bench.json"
    args = ["-s", "numpy", "--vertices", "600", "--width", "64", "--height", "48", "--cameras", "1",
            "--population", "2", "--repeats", "1", "--json", str(out)]
    warm = CliRunner().invoke(app, [*args[:-1], str(tmp_path / "warm.json")])  # numba's caches before the limit
    assert warm.exit_code == 0, warm.output
    with file_size_limit(100):
        run = CliRunner().invoke(app, args)
    assert isinstance(run.exception, MmocapError) and str(run.exception) == f"{out}: cannot write: File too large"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["warm.json"]


def test_moving_sets_are_the_hierarchys_body_parts_or_joint_names():
    from mmocap.bench import moving_joints
    from mmocap.plan import BODY_PARTS

    assert {part: moving_joints(part) for part in BODY_PARTS} == BODY_PARTS
    assert moving_joints("left-arm") == ("LShoulder", "LElbow", "LWrist")
    assert moving_joints(" RKnee, RAnkle ") == ("RKnee", "RAnkle")
    with pytest.raises(MmocapError, match="unknown body part or joint LToe; parts are left-arm, ") as error:
        moving_joints("LKnee,LToe")
    assert error.value.source == "--moving"


def test_the_paper_presets_are_timed_when_no_size_is_given(monkeypatch):
    from mmocap import bench as bench_module

    _fake_strategies(monkeypatch, {"numpy": [0.01]})
    built = []

    def tiny(n_vertices, width, height, n_cameras, population, seed):
        built.append(n_vertices)
        body, cameras, masks, poses = tiny_scene(width=width, height=height, n_poses=population, seed=seed)
        return body, cameras[:n_cameras], masks[:n_cameras], poses

    monkeypatch.setattr(bench_module, "bench_scene", tiny)
    result = run_bench(["numpy"], width=64, height=48, n_cameras=1, population=2, repeats=1)
    assert built == [27393, 20544, 13695] == result.settings["vertices"]
    monkeypatch.setattr(bench_module, "run_bench", lambda names, sizes, **options: built.append(sizes) or result)
    app = typer.Typer()
    app.command()(bench)
    run = CliRunner().invoke(app, ["-s", "numpy", "--vertices", "13k"])
    assert run.exit_code == 0, run.output
    run = CliRunner().invoke(app, ["-s", "numpy"])
    assert run.exit_code == 0, run.output
    assert built[-2:] == [[13695], [27393, 20544, 13695]]


def test_a_moving_body_part_gets_its_rows_over_a_static_rest_of_the_body():
    tiny = dict(TINY, vertices=(600,))
    result = run_bench(["numpy", "simd"], moving=["left-arm"], **tiny)
    assert [(row.strategy, row.moving) for row in result.rows] == [
        ("numpy", None), ("simd", None), ("numpy", "left-arm"), ("simd", "left-arm")
    ]
    assert result.settings["moving"] == {"left-arm": ["LShoulder", "LElbow", "LWrist"]}
    assert result.row("numpy", 600, "left-arm").speedup_vs_numpy == 1.0
    assert "| simd, left-arm moving |" in to_table(result)
    with pytest.raises(MmocapError, match="opencv-triangles has no static part"):
        run_bench(["numpy", "opencv-triangles"], moving=["head"], **tiny)
