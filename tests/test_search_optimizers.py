"""The NumPy stage optimisers (PSO, DE, APF): exact budgets, bounds, seeds, their config and errors."""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml

from mmocap import skeleton
from mmocap.config import load_track_config
from mmocap.errors import MmocapError
from mmocap.run_folder import config_digest
from mmocap.search import make_search
from mmocap.search.apf import Apf, annealing_weights, layer_sizes
from mmocap.search.base import StageProblem
from mmocap.search.de import De
from mmocap.search.pso import Pso

OPTIMIZERS = {"pso": Pso, "de": De, "apf": Apf}
MASK = skeleton.DEFAULT_DOF_MASK
LIMITS = skeleton.load_joint_limits()


def _counting(target):
    """A quadratic bowl around ``target`` (51,) that records every batch it is given."""
    calls = []

    def fitness(poses):
        calls.append(poses.copy())
        return ((poses - target) ** 2).sum(axis=1)

    return fitness, calls


def _stage(fitness, evaluations, population, active=MASK, start=None, sigma=0.06):
    start = skeleton.rest_pose([0.5, 0.2, 1.0]) if start is None else start
    steps = np.full(51, sigma)
    steps[:3] = 0.02
    return StageProblem(fitness, LIMITS.clip(start), active, LIMITS.lower, LIMITS.upper, steps, evaluations, population)


def _left_arm():
    from mmocap.search.hierarchy import joint_parameters

    return joint_parameters([skeleton.JOINTS.index(name) for name in ("LShoulder", "LElbow", "LWrist")]) & MASK


@pytest.mark.parametrize("name", OPTIMIZERS)
@pytest.mark.parametrize("evaluations", [200, 203, 20])
def test_spends_exactly_the_budget_in_whole_populations(name, evaluations):
    fitness, calls = _counting(skeleton.rest_pose([0.5, 0.2, 1.0]))
    outcome = OPTIMIZERS[name]().run(_stage(fitness, evaluations, 20), np.random.default_rng(0))
    sizes = [len(batch) for batch in calls]
    assert sum(sizes) == evaluations == outcome.evaluations
    if name == "apf":  # layers of at least a population each: 203 = 21 + 21 + 21 + 20 * 7
        assert sizes == layer_sizes(evaluations, 20, 10) and min(sizes) >= 20
    else:  # generations of the population, the last one cut to what is left
        assert sizes[:-1] == [20] * (len(sizes) - 1) and sizes[-1] == evaluations - 20 * (len(sizes) - 1)
    assert outcome.fitness_seconds >= 0 and outcome.optimizer_seconds > 0


@pytest.mark.parametrize("name", OPTIMIZERS)
def test_stays_inside_the_bounds_and_holds_the_inactive_parameters(name):
    active = _left_arm()
    start = LIMITS.clip(skeleton.rest_pose([0.5, 0.2, 1.0]) + 0.3)
    start[active] = LIMITS.upper[active] - 0.01  # steps of 0.5 rad from here leave the bounds
    fitness, calls = _counting(start + 10.0)  # and the optimum lies outside them
    outcome = OPTIMIZERS[name]().run(_stage(fitness, 300, 12, active, start, sigma=0.5), np.random.default_rng(1))
    every = np.concatenate(calls)
    assert np.all(every >= LIMITS.lower) and np.all(every <= LIMITS.upper)
    assert np.any(every[:, active] == LIMITS.upper[active])  # candidates put back on the bound, not past it
    np.testing.assert_array_equal(every[:, ~active], np.broadcast_to(start[~active], (len(every), int((~active).sum()))))
    np.testing.assert_array_equal(outcome.pose[~active], start[~active])


@pytest.mark.parametrize("name", OPTIMIZERS)
def test_the_same_seed_repeats_and_another_differs_without_global_state(name):
    target = LIMITS.clip(skeleton.rest_pose([0.5, 0.2, 1.0]) + 0.05)

    def run(seed):
        fitness, calls = _counting(target)
        outcome = OPTIMIZERS[name]().run(_stage(fitness, 150, 14, _left_arm()), np.random.default_rng(seed))
        return outcome.pose, np.concatenate(calls)

    np.random.seed(1)
    state = np.random.get_state()[1].copy()
    pose, candidates = run(7)
    np.testing.assert_array_equal(np.random.get_state()[1], state)  # nothing drawn from NumPy's global generator
    np.random.seed(2)
    again = run(7)
    np.testing.assert_array_equal(again[0], pose)
    np.testing.assert_array_equal(again[1], candidates)
    other = run(8)
    assert not np.array_equal(other[0], pose) and not np.array_equal(other[1], candidates)


@pytest.mark.parametrize("name", OPTIMIZERS)
def test_a_stage_quadratic_ends_well_below_its_start_and_returns_its_best_candidate(name):
    active = _left_arm()  # 6 parameters, a hierarchical stage of the default 6-step
    start = skeleton.rest_pose([0.5, 0.2, 1.0])
    target = start.copy()
    target[active] += np.random.default_rng(3).normal(scale=0.06, size=int(active.sum()))  # a frame's motion
    target = LIMITS.clip(target)
    fitness, calls = _counting(target)
    outcome = OPTIMIZERS[name]().run(_stage(fitness, 400, 20, active, start), np.random.default_rng(4))
    start_f = fitness(start[None])[0]
    assert outcome.fitness < 0.25 * start_f
    every = np.concatenate(calls)
    values = ((every - target) ** 2).sum(axis=1)
    assert outcome.fitness == values.min()
    np.testing.assert_array_equal(outcome.pose, every[np.argmin(values)])


@pytest.mark.parametrize("name", OPTIMIZERS)
def test_the_first_population_is_the_start_and_draws_spread_by_each_step_size(name):
    wide = np.full(51, 100.0)
    sigma = np.full(51, 0.3)
    sigma[:3] = [0.01, 0.05, 0.05]
    start = np.zeros(51)
    fitness, calls = _counting(np.ones(51))
    population = 400
    OPTIMIZERS[name]().run(StageProblem(fitness, start, MASK, -wide, wide, sigma, 2 * population, population),
                           np.random.default_rng(5))  # fmt: skip
    first = calls[0]
    np.testing.assert_array_equal(first[0], start)
    draws = first[1:, MASK]
    # 399 draws of start + sigma_i N(0, 1): spreads within 15 % of sigma_i, means within 4 standard errors
    np.testing.assert_allclose(draws.std(axis=0), sigma[MASK], rtol=0.15)
    assert np.all(np.abs(draws.mean(axis=0)) < 4 * sigma[MASK] / np.sqrt(len(draws)))


@pytest.mark.parametrize("population", [2, 3])
def test_de_runs_with_too_few_members_for_distinct_donors(population):
    fitness, calls = _counting(skeleton.rest_pose([0.5, 0.2, 1.0]) + 0.02)
    outcome = De().run(_stage(fitness, 31, population, _left_arm()), np.random.default_rng(0))
    assert sum(len(batch) for batch in calls) == 31 and np.isfinite(outcome.fitness)


def test_apf_weights_keep_the_survival_rate_and_its_diffusion_narrows():
    values = np.random.default_rng(0).random(150) * 0.02 + 0.3
    for survival in (0.2, 0.5, 0.8):
        weights = annealing_weights(values, survival)
        assert weights.sum() == pytest.approx(1.0)
        assert weights.sum() ** 2 / (len(values) * (weights**2).sum()) == pytest.approx(survival, abs=0.01)
        assert np.all(np.diff(weights[np.argsort(values)]) <= 0)  # the fitter, the heavier
    np.testing.assert_array_equal(annealing_weights(np.full(5, 0.4), 0.5), np.full(5, 0.2))
    fitness, calls = _counting(skeleton.rest_pose([0.5, 0.2, 1.0]))
    Apf().run(_stage(fitness, 400, 20, _left_arm()), np.random.default_rng(2))
    spreads = [batch[:, _left_arm()].std(axis=0).mean() for batch in calls]
    assert len(spreads) == 10 and spreads[-1] < 0.3 * spreads[0]


def test_apf_layers_split_the_budget_exactly_and_give_way_to_small_budgets():
    assert layer_sizes(1500, 20, 10) == [150] * 10
    assert layer_sizes(1503, 20, 10) == [151, 151, 151] + [150] * 7
    assert layer_sizes(115, 20, 10) == [23] * 5  # a neck stage: 5 layers of at least a population
    assert layer_sizes(20, 20, 10) == [20]


class _Evaluator:
    def evaluate(self, poses):
        return poses[:, 0]


# -- the config --------------------------------------------------------------------------------------


@pytest.mark.parametrize("search", ["flat", "hierarchical"])
@pytest.mark.parametrize("name", OPTIMIZERS)
def test_make_search_hands_the_chosen_optimizer_its_options(search, name):
    options = {"pso": "tracker.pso={chi: 0.6, velocity: 1.0}", "de": "tracker.de.cr=0.3", "apf": "tracker.apf.layers=4"}
    config = load_track_config(None, [f"tracker.search={search}", f"tracker.optimizer={name}", options[name]])
    built = make_search(config.tracker, _Evaluator(), LIMITS.lower, LIMITS.upper, MASK).optimizer
    assert isinstance(built, OPTIMIZERS[name])
    expected = {"pso": {"chi": 0.6, "velocity": 1.0}, "de": {"cr": 0.3}, "apf": {"layers": 4}}[name]
    assert {key: getattr(built, key) for key in expected} == expected


@pytest.mark.parametrize(
    "search,overrides,options",
    [
        ("flat", [], {}),
        ("hierarchical", [], {"CMA_active": False}),
        ("flat", ["tracker.cmaes.active=false"], {"CMA_active": False}),
        ("flat", ["tracker.cmaes.covariance=diagonal"], {"CMA_diagonal": True}),
        ("hierarchical", ["tracker.cmaes.covariance=diagonal"], {"CMA_active": False, "CMA_diagonal": True}),
    ],
)
def test_cmaes_gets_tracker_cmaes_as_pycma_options(search, overrides, options):
    from mmocap.search.cmaes import CmaEs

    config = load_track_config(None, [f"tracker.search={search}", "tracker.optimizer=cmaes", *overrides])
    built = make_search(config.tracker, _Evaluator(), LIMITS.lower, LIMITS.upper, MASK).optimizer
    assert isinstance(built, CmaEs) and built.options == options


@pytest.mark.parametrize("search,active", [("flat", True), ("hierarchical", False)])
def test_cmaes_implementation_numpy_builds_the_lean_sep_cmaes_loop(search, active):
    from mmocap.search.sep_cmaes import SepCmaEs

    config = load_track_config(None, [f"tracker.search={search}", "tracker.optimizer=cmaes",
                                      "tracker.cmaes.covariance=diagonal", "tracker.cmaes.implementation=numpy"])  # fmt: skip
    built = make_search(config.tracker, _Evaluator(), LIMITS.lower, LIMITS.upper, MASK).optimizer
    assert isinstance(built, SepCmaEs) and built.active == active


def test_cmaes_implementation_keeps_the_runs_digest():
    # Both loops send the same candidates, so a sweep run with either resumes with the other, and
    # sep-CMA-ES runs from before the key keep their folders.
    def digest(*overrides):
        sep = ["tracker.optimizer=cmaes", "tracker.cmaes.covariance=diagonal"]
        return config_digest(load_track_config(None, [*sep, *overrides]))

    assert digest("tracker.cmaes.implementation=numpy") == digest("tracker.cmaes.implementation=pycma") == digest()


def test_cmaes_options_that_change_nothing_leave_the_digest_of_pycmas_defaults():
    # Run folders and sweeps of CMA-ES from before tracker.cmaes existed must resume.
    def digest(*overrides):
        return config_digest(load_track_config(None, ["tracker.optimizer=cmaes", *overrides]))

    plain = digest()
    assert digest("tracker.cmaes.active=true", "tracker.cmaes.covariance=full") == plain
    assert digest("tracker.cmaes.active=false") != plain
    assert digest("tracker.cmaes.covariance=diagonal") != plain
    hierarchical = digest("tracker.search=hierarchical")
    assert digest("tracker.search=hierarchical", "tracker.cmaes.active=false") == hierarchical
    assert config_digest(load_track_config(None, ["tracker.cmaes.covariance=diagonal"])) == config_digest(
        load_track_config(None, [])
    )  # PSO, the default, ignores the section


def test_only_the_chosen_optimizers_options_change_a_runs_digest():
    def digest(*overrides):
        return config_digest(load_track_config(None, list(overrides)))

    cmaes = digest("tracker.optimizer=cmaes")
    assert digest("tracker.optimizer=cmaes", "tracker.de.f=0.9", "tracker.pso.c1=1.0", "tracker.apf.layers=3") == cmaes
    pso = digest()  # the default
    assert pso != cmaes
    assert digest("tracker.de.f=0.9") == pso
    assert digest("tracker.pso.c1=1.0") != pso


@pytest.mark.parametrize(
    "overrides,message",
    [
        (["tracker.optimizer=nelder-mead"], "tracker.optimizer: Input should be 'cmaes', 'pso', 'de' or 'apf'"),
        (["tracker.pso.chi=1.5"], "tracker.pso.chi: Input should be less than or equal to 1"),
        (["tracker.pso={c1: -1}"], "tracker.pso.c1: Input should be greater than or equal to 0"),
        (["tracker.de.cr=2"], "tracker.de.cr: Input should be less than or equal to 1"),
        (["tracker.de.np=50"], "tracker.de.np: unknown key"),
        (["tracker.apf.layers=0"], "tracker.apf.layers: Input should be greater than or equal to 1"),
        (["tracker.apf.survival=1"], "tracker.apf.survival: Input should be less than 1"),
        (["tracker.cmaes.covariance=sparse"], "tracker.cmaes.covariance: Input should be 'full' or 'diagonal'"),
        (["tracker.optimizer=cmaes", "tracker.cmaes.implementation=numpy"],
         "tracker.cmaes.implementation: numpy runs sep-CMA-ES only; set tracker.cmaes.covariance: diagonal"),
        (["tracker.optimizer=cmaes", "tracker.cmaes={covariance: diagonal, implementation: numpy}", "tracker.population=5"],
         "tracker.cmaes.implementation: numpy needs populations of at least 6 (pycma mirrors the samples of smaller ones"),
        (["tracker.optimizer=cmaes", "tracker.search=hierarchical", "tracker.cmaes.active=true"],
         "tracker.cmaes.active: active CMA is not available in the hierarchical search's stages; leave it null or false"),
        (["tracker.optimizer=de", "tracker.search=flat", "tracker.evaluations=12"],
         "tracker.evaluations: must be at least the population (20), got 12"),
        (["tracker.optimizer=apf", "tracker.search=hierarchical", "tracker.evaluations=20"],
         "tracker.evaluations: must be at least the population of every stage: stage 2 (Neck) gets 1 evaluations"),
    ],
)
def test_bad_optimizer_options_name_the_key(overrides, message):
    with pytest.raises(MmocapError) as error:
        load_track_config(None, overrides)
    assert message in str(error.value)


def test_a_bad_option_on_the_command_line_is_one_line_and_exit_2(tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]  # this checkout's mmocap
    result = subprocess.run([sys.executable, "-m", "mmocap", "track", "--set", "tracker.de.f=0", "--out", str(tmp_path / "run")],
                            capture_output=True, text=True, timeout=120, cwd=root)  # fmt: skip
    assert result.returncode == 2
    assert result.stderr.strip() == "error: --set tracker.de.f=0: tracker.de.f: Input should be greater than 0"
    assert not (tmp_path / "run").exists()


def test_yaml_options_and_the_sweep_file_of_the_comparison(tmp_path):
    from pathlib import Path

    from mmocap.sweep_spec import load_sweep

    path = tmp_path / "track.yaml"
    path.write_text("tracker:\n  optimizer: apf\n  apf: {layers: 5, survival: 0.4}\n")
    tracker = load_track_config(path).tracker
    assert (tracker.optimizer, tracker.apf.layers, tracker.apf.survival) == ("apf", 5, 0.4)
    sweep_file = Path(__file__).resolve().parents[1] / "configs" / "sweep_optimizers.yaml"
    sweep = load_sweep(sweep_file, output=tmp_path / "out")
    assert len(sweep.runs) == 6 * 2 * 2 * 4
    assert {run.config.tracker.optimizer for run in sweep.runs} == {"cmaes", "pso", "de", "apf"}
    assert {run.config.tracker.evaluations for run in sweep.runs} == {500, 1500}
    spans = {(run.config.sequence.first_frame, run.config.sequence.last_frame, run.config.body.vertices) for run in sweep.runs}
    assert spans == {(6, 65, 27393)}
    assert yaml.safe_load(sweep_file.read_text())["output"] == "results/sweeps/optimizers"


def test_a_sweep_folder_from_before_the_optimizers_still_resumes(tmp_path):
    from test_sweep import fake_runner, write_sweep

    from mmocap.sweep import run_sweep
    from mmocap.sweep_spec import load_sweep

    path = write_sweep(tmp_path, {"tracker.seed": [0]})
    run_sweep(load_sweep(path), progress=False, runner=fake_runner, prepare=None)
    record_path = tmp_path / "out" / "sweep.json"
    record = json.loads(record_path.read_text())
    for key in ("optimizer", "pso", "de", "apf"):
        del record["base"]["tracker"][key]  # what sweep.json held before tracker.optimizer existed
    record_path.write_text(json.dumps(record))
    assert run_sweep(load_sweep(path), progress=False, runner=fake_runner, prepare=None).skipped == 1
    changed = write_sweep(tmp_path, {"tracker.seed": [0]}, base={"tracker": {"optimizer": "de"}}, name="de.yaml")
    with pytest.raises(MmocapError, match="different base config"):
        run_sweep(load_sweep(changed), progress=False, runner=fake_runner, prepare=None)


def test_the_report_keeps_each_optimizer_apart(tmp_path):
    from test_sweep import fake_runner, write_sweep

    from mmocap.report import load_runs
    from mmocap.sweep import run_sweep
    from mmocap.sweep_spec import load_sweep

    path = write_sweep(tmp_path, {"tracker.optimizer": ["cmaes", "apf"], "tracker.evaluations": [100, 200]})
    run_sweep(load_sweep(path), progress=False, runner=fake_runner, prepare=None)
    assert load_runs(tmp_path / "out").configurations == [
        "ev100 v27393 tracker.optimizer=cmaes", "ev100 v27393 tracker.optimizer=apf",
        "ev200 v27393 tracker.optimizer=cmaes", "ev200 v27393 tracker.optimizer=apf",
    ]  # fmt: skip
