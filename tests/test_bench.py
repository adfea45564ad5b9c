"""``run_bench`` and the ``bench`` command on a tiny setting, and the ``opencv-triangles`` peer."""

from __future__ import annotations

import json

import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from mmocap.bench import run_bench, to_json, to_table
from mmocap.cli_bench import bench
from mmocap.errors import MmocapError
from mmocap.kernels import make_evaluator
from mmocap.kernels.base import Scene, projection_parameters
from mmocap.kernels.reference import render_silhouette
from scenes import tiny_scene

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
            "--population", "2", "--repeats", "1", "--json", str(out)]  # fmt: skip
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
