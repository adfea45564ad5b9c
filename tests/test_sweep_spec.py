"""Sweep files: grid expansion, arms, run folder names and validation (mmocap.sweep_spec)."""

from pathlib import Path

import pytest
from sweep_files import write_sweep

from mmocap.errors import MmocapError
from mmocap.sweep_spec import load_sweep


def test_grid_expands_in_order_into_named_absolute_run_folders(tmp_path):
    path = write_sweep(
        tmp_path,
        {"sequence.name": ["S1_Walking", "S2_Walking"], "tracker.evaluations": [500, 1500], "body.vertices": ["13k"]},
        base={"sequence": {"root": "rel/sequences"}, "tracker": {"seed": 3}},
    )
    spec = load_sweep(path)
    names = [run.name for run in spec.runs]
    assert names == [
        "S1_Walking__ev500__v13695__s3__threads-simd",
        "S1_Walking__ev1500__v13695__s3__threads-simd",
        "S2_Walking__ev500__v13695__s3__threads-simd",
        "S2_Walking__ev1500__v13695__s3__threads-simd",
    ]
    run = spec.runs[3]
    assert run.index == 3 and run.values == {"sequence.name": "S2_Walking", "tracker.evaluations": 1500, "body.vertices": "13k"}
    assert run.config.tracker.evaluations == 1500 and run.config.body.vertices == 13695 and run.config.tracker.seed == 3
    assert run.config.run_folder == tmp_path / "out" / "runs" / names[3]
    assert run.config.sequence.root.is_absolute() and run.config.sequence.root.name == "sequences"


def test_base_config_file_is_relative_to_the_sweep_file_and_base_merges_over_it(tmp_path):
    (tmp_path / "configs").mkdir()
    (tmp_path / "configs" / "track.yaml").write_text("tracker: {evaluations: 700, population: 20}\nsequence: {short: true}\n")
    path = write_sweep(
        tmp_path / "configs", {"tracker.seed": [0, 1]}, base={"tracker": {"population": 30}}, base_config="track.yaml"
    )
    run = load_sweep(path).runs[1]
    assert (run.config.tracker.evaluations, run.config.tracker.population, run.config.tracker.seed) == (700, 30, 1)
    assert run.name == "S1_Walking_short__ev700__v13695__s1__threads-simd"
    other = load_sweep(path, output=tmp_path / "elsewhere")
    assert other.folder == tmp_path / "elsewhere"


def test_other_grid_keys_are_spelled_out_in_run_names(tmp_path):
    path = write_sweep(tmp_path, {"tracker.sigma_rotation": [0.05, 0.1], "sequence.cameras": [["C1", "C2"]]})
    assert load_sweep(path).runs[1].name == "S1_Walking__ev1500__v13695__s0__threads-simd__sigma_rotation-0.1__cameras-C1-C2"


@pytest.mark.parametrize(
    ("grid", "extra", "message"),
    [
        ({"tracker.evaluation": [500]}, {}, r"sweep.yaml: grid: tracker.evaluation: no such config key"),
        ({"trackr.evaluations": [500]}, {}, r"sweep.yaml: grid: trackr.evaluations: no such config key"),
        ({"tracker": [500]}, {}, r"grid: tracker: no such config key"),
        ({"output.folder": ["x"]}, {}, r"grid: output.folder: the sweep sets each run's output folder"),
        ({}, {}, r"sweep.yaml: grid: is empty"),
        ({"tracker.seed": []}, {}, r"sweep.yaml: grid: tracker.seed: the list of values is empty"),
        ({"tracker.seed": 3}, {}, r"sweep.yaml: grid.tracker.seed: Input should be a valid list"),
        ({"tracker.evaluations": [100, -5]}, {}, r"grid point 2 \(tracker.evaluations=-5\): tracker.evaluations"),
        ({"tracker.strategy": ["threads", "quantum"]}, {}, r"grid point 2 .*unknown strategy 'quantum'"),
        ({"tracker.seed": [1, 1]}, {}, r"grid points 1 and 2 get the same run folder"),
        ({"tracker.seed": [1]}, {"workers": 2}, r"sweep.yaml: workers: unknown key"),
        ({"tracker.evaluations": [1000, 10], "tracker.search": ["flat"]}, {},
         r"grid point 2 .*tracker.evaluations: must be at least the population \(20\)"),
        ({"tracker.evaluations": [1000, 20]}, {"base": {"tracker": {"search": "hierarchical"}}},
         r"grid point 2 .*tracker.evaluations: must be at least the population of every stage: .* gets \d+ evaluations"),
        ({"tracker.seed": [0, -1]}, {}, r"grid point 2 .*: tracker.seed: must be >= 0"),
        ({"body.seed": [-3]}, {}, r"grid point 1 .*: body.seed: Input should be greater than or equal to 0"),
        ({"sequence.subject": ["../S1"]}, {"base": {"sequence": {"source": "humaneva", "action": "Walking"}}},
         r"grid point 1 \(sequence.subject=../S1\): sequence.subject: '../S1' becomes part of a path"),
        ({"sequence.action": ["Walking/x"]}, {"base": {"sequence": {"source": "humaneva", "subject": "S1"}}},
         r"grid point 1 .*: sequence.action: 'Walking/x' becomes part of a path"),
        ({"arm": ["paper"]}, {}, r"sweep.yaml: grid: arm: names arms, but the sweep file has no arms"),
        ({"tracker.seed": [0]}, {"arms": {"paper": {}}}, r"sweep.yaml: arms: given, but the grid has no arm key"),
        ({"arm": ["papr"]}, {"arms": {"paper": {}}}, r"grid: arm: unknown arm 'papr'; the sweep's arms are paper"),
        ({"arm": ["a"]}, {"arms": {"a": {"tracker.optimiser": "pso"}}}, r"sweep.yaml: arms: a: tracker.optimiser: no such"),
        ({"arm": ["a/b"]}, {"arms": {"a/b": {}}}, r"arms: 'a/b': an arm name is letters, digits"),
        ({"arm": ["a"], "tracker.seed": [0]}, {"arms": {"a": {"tracker.seed": 1}}}, r"arms: a: tracker.seed: the grid gives"),
        ({"arm": ["a"]}, {"arms": {"a": {"tracker.prediction": 2}}}, r"grid point 1 \(arm=a\): tracker.prediction: "),
    ],
)
def test_bad_sweep_files_fail_up_front_with_one_line(tmp_path, grid, extra, message):
    path = write_sweep(tmp_path, grid, **extra)
    with pytest.raises(MmocapError, match=message) as error:
        load_sweep(path)
    assert "\n" not in str(error.value)
    assert not (tmp_path / "out").exists()


def test_bad_base_names_the_file_and_every_error(tmp_path):
    path = write_sweep(tmp_path, {"tracker.seed": [0]}, base={"tracker": {"evaluations": 0}, "body": {"vertices": 3}})
    with pytest.raises(MmocapError, match=r"sweep.yaml \(base\): body.vertices: .*; tracker.evaluations: "):
        load_sweep(path)


# Each sweep file shipped in configs/, with the runs its grid expands to (docs/sweeps.md).
SHIPPED_SWEEPS = {
    "sweep_quick.yaml": 12,
    "sweep_paper.yaml": 432,
    "sweep_accuracy.yaml": 72,
    "sweep_optimizers.yaml": 96,
    "sweep_cmaes_population.yaml": 54,
    "sweep_cmaes_variants.yaml": 90,
    "sweep_cmaes_lean.yaml": 72,
    "sweep_recordings.yaml": 24,
    "sweep_recordings_seed1.yaml": 12,
    "sweep_floor.yaml": 144,
    "sweep_floor_knobs.yaml": 126,
}


def test_every_shipped_sweep_file_loads_into_its_runs():
    # A user runs these files as they are: each must pass the checks a sweep makes up front and
    # expand into distinct run folders inside the project's results/.
    configs = Path(__file__).resolve().parents[1] / "configs"
    assert {path.name for path in configs.glob("sweep_*.yaml")} == set(SHIPPED_SWEEPS)
    for name, runs in SHIPPED_SWEEPS.items():
        sweep = load_sweep(configs / name)
        assert len(sweep.runs) == runs, name
        assert sweep.folder.is_relative_to(configs.parent / "results"), name
        assert len({run.config.run_folder for run in sweep.runs}) == runs, name


# -- values a sweep file may not hold, and its size -----------------------------------------------------


def test_a_huge_grid_is_counted_not_built(tmp_path):
    import time

    from typer.testing import CliRunner

    from mmocap.cli import app

    path = write_sweep(tmp_path, {"tracker.seed": list(range(1000)), "tracker.evaluations": list(range(100, 1100))})
    started = time.monotonic()
    with pytest.raises(MmocapError, match=r"sweep.yaml: grid: 1,000,000 runs \(tracker.seed 1000 x tracker.evaluations 1000\), "
                       r"more than the 10,000 one sweep may hold; split it"):
        load_sweep(path)
    result = CliRunner().invoke(app, ["sweep", str(path), "--plan"])
    assert isinstance(result.exception, MmocapError) and "1,000,000 runs" in str(result.exception)
    assert time.monotonic() - started < 20 and not (tmp_path / "out").exists()


@pytest.mark.parametrize(("output", "message"), [
    ("''", r"sweep.yaml: output: is empty; give a folder or file"),
    ("2024-01-01", r"sweep.yaml: output: was read as a date \(2024-01-01\); quote it"),
    ('"results/a\\nb"', r"sweep.yaml: output: holds a control character \('\\n'\)"),
])
def test_an_output_that_is_no_folder_name_is_refused(tmp_path, output, message):
    path = tmp_path / "sweep.yaml"
    path.write_text(f"grid: {{tracker.seed: [0]}}\noutput: {output}\n")
    with pytest.raises(MmocapError, match=message) as error:
        load_sweep(path)
    assert "\n" not in str(error.value)


def test_an_alias_bomb_in_an_arm_is_refused_before_anything_builds_its_text(tmp_path):
    import time

    lines = ["b0: &b0 [C1, C1, C1, C1, C1, C1, C1, C1, C1]"]
    lines += [f"b{i}: &b{i} [{', '.join([f'*b{i - 1}'] * 9)}]" for i in range(1, 9)]
    lines += ["arms:", "  big: {sequence.cameras: *b8}", "grid:", "  arm: [big]", f"output: {tmp_path / 'out'}"]
    path = tmp_path / "sweep.yaml"
    path.write_text("\n".join(lines) + "\n")
    started = time.monotonic()
    with pytest.raises(MmocapError, match=r"sweep.yaml: not a usable YAML value: holds more than 100,000 values once its"):
        load_sweep(path)
    assert time.monotonic() - started < 5


def test_a_numeric_grid_value_keeps_the_config_rules(tmp_path):
    path = write_sweep(tmp_path, {"tracker.sigma_rotation": [0.05, float("inf")], "tracker.evaluations": [True]})
    with pytest.raises(MmocapError, match=r"grid point 1 .*: tracker.evaluations: expects a number, got true"):
        load_sweep(path)
    path = write_sweep(tmp_path, {"tracker.sigma_rotation": [0.05, float("inf")]})
    with pytest.raises(MmocapError, match=r"grid point 2 .*: tracker.sigma_rotation: Input should be a finite number"):
        load_sweep(path)
