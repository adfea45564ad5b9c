"""The search package: ``make_search`` and ``make_optimizer`` build what ``tracker`` asks for, with
the config's options; the optimisers' config, its errors and what it does to a run's digest."""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml
from helpers.search import LIMITS, MASK

from mmocap.config import TrackerConfig, load_track_config
from mmocap.errors import MmocapError
from mmocap.run_folder import config_digest
from mmocap.search import OPTIMIZERS, SEARCHES, FlatSearch, HierarchicalSearch, make_optimizer, make_search
from mmocap.search.apf import Apf
from mmocap.search.de import De
from mmocap.search.pso import Pso

NUMPY_OPTIMIZERS = {"pso": Pso, "de": De, "apf": Apf}


class _Evaluator:
    def evaluate(self, poses):
        return poses[:, 0]


# -- the config --------------------------------------------------------------------------------------


def test_the_searches_and_optimizers_are_the_configs_choices():
    from mmocap.search.cmaes import CmaEs

    assert SEARCHES == ("flat", "hierarchical") and OPTIMIZERS == ("cmaes", "pso", "de", "apf")
    kinds = dict(NUMPY_OPTIMIZERS, cmaes=CmaEs)
    for search in SEARCHES:
        for name in OPTIMIZERS:
            assert isinstance(make_optimizer(TrackerConfig(search=search, optimizer=name)), kinds[name])


@pytest.mark.parametrize("search,kind", [("flat", FlatSearch), ("hierarchical", HierarchicalSearch)])
def test_make_search_builds_the_search_the_config_names(search, kind):
    config = load_track_config(None, [f"tracker.search={search}"])
    built = make_search(config.tracker, _Evaluator(), LIMITS.lower, LIMITS.upper, MASK)
    assert isinstance(built, kind) and isinstance(built.optimizer, Pso)  # PSO, the config's default
    assert built.evaluations == 1500


@pytest.mark.parametrize("population,expected", [(20, 20), (None, 14)])
def test_the_flat_population_is_the_configs_or_pycmas_default(population, expected):
    config = TrackerConfig(population=population)
    assert make_search(config, _Evaluator(), LIMITS.lower, LIMITS.upper, MASK).population == expected
    fewer = MASK.copy()
    fewer[np.flatnonzero(MASK)[:19]] = False  # 20 free parameters: 4 + floor(3 ln 20) = 12
    assert make_search(config, _Evaluator(), LIMITS.lower, LIMITS.upper, fewer).population == (20 if population else 12)


def test_the_numpy_optimizers_get_the_published_constants_from_the_configs_defaults():
    def built(name):
        return make_optimizer(TrackerConfig(optimizer=name))

    assert (built("pso").chi, built("pso").c1, built("pso").c2) == (0.7298, 2.05, 2.05)  # Clerc & Kennedy 2002
    assert (built("de").f, built("de").cr) == (0.5, 0.9)  # Storn & Price 1997
    assert (built("apf").layers, built("apf").survival) == (10, 0.5)  # Deutscher & Reid 2005


@pytest.mark.parametrize("search", ["flat", "hierarchical"])
@pytest.mark.parametrize("name", NUMPY_OPTIMIZERS)
def test_make_search_hands_the_chosen_optimizer_its_options(search, name):
    options = {"pso": "tracker.pso={chi: 0.6, velocity: 1.0}", "de": "tracker.de.cr=0.3", "apf": "tracker.apf.layers=4"}
    config = load_track_config(None, [f"tracker.search={search}", f"tracker.optimizer={name}", options[name]])
    built = make_search(config.tracker, _Evaluator(), LIMITS.lower, LIMITS.upper, MASK).optimizer
    assert isinstance(built, NUMPY_OPTIMIZERS[name])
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
                                      "tracker.cmaes.covariance=diagonal", "tracker.cmaes.implementation=numpy"])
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
                            capture_output=True, text=True, timeout=120, cwd=root)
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
        "ev100 v13695 tracker.optimizer=cmaes", "ev100 v13695 tracker.optimizer=apf",
        "ev200 v13695 tracker.optimizer=cmaes", "ev200 v13695 tracker.optimizer=apf",
    ]
