"""The hierarchical search: stage plans and their errors, the hierarchy's cap, exact budgets,
sub-tree rendering in the loop, the built-in hierarchies' body parts."""

from __future__ import annotations

import numpy as np
import pytest
from helpers.search import LIMITS, OPTIMIZER_CONFIGS, counting, optimizer
from scenes import tiny_scene

from mmocap import skeleton
from mmocap.config import StageConfig, TrackerConfig, load_track_config
from mmocap.errors import MmocapError
from mmocap.kernels import make_evaluator
from mmocap.plan import (
    BODY_PARTS,
    BUILTIN_HIERARCHIES,
    hierarchy_capped,
    joint_parameters,
    make_plan,
    plan_stages,
    refinement_share,
)
from mmocap.search import HierarchicalSearch, make_search

SIX_STEP = TrackerConfig(hierarchy="6-step").stages()
MASK = skeleton.DEFAULT_DOF_MASK


def _target(seed=0):
    target = skeleton.rest_pose([0.5, 0.2, 1.0])
    target[MASK] += np.random.default_rng(seed).normal(scale=0.05, size=39)
    return LIMITS, LIMITS.clip(target)


@pytest.mark.parametrize("name,passes,refine", [("6-step", 1, 0.0), ("6-step", 2, 0.2), ("12-step", 1, 0.1)])
def test_builtin_plans_cover_every_free_parameter_and_spend_exactly_the_budget(name, passes, refine):
    stages = plan_stages(TrackerConfig(hierarchy=name).stages(), 1500, MASK, passes, refine, 20)
    assert 1 + sum(stage.evaluations for stage in stages) == 1500
    assert len(stages) == passes * int(name.split("-")[0]) + (refine > 0)
    one_pass = stages[: int(name.split("-")[0])]
    np.testing.assert_array_equal(np.logical_or.reduce([s.active for s in one_pass]), MASK)
    assert sum(int(s.active.sum()) for s in one_pass) == 39  # no parameter in two stages of a pass
    # Shares by free parameters: the 12-DOF torso of 6-step gets twice an arm's 6-DOF budget.
    if name == "6-step" and passes == 1:
        assert [s.evaluations for s in stages] == [461, 115, 231, 231, 231, 230]


def test_stage_parameters_are_the_joints_rotations_and_the_translation_with_the_root():
    assert np.flatnonzero(joint_parameters([skeleton.JOINTS.index("LElbow")])).tolist() == [18, 19, 20]
    assert np.flatnonzero(joint_parameters([0])).tolist() == [0, 1, 2, 3, 4, 5]


@pytest.mark.parametrize(
    "stages,message",
    [
        ((StageConfig(joints=["Root"]), StageConfig(joints=["LHand"])), "stage 2: unknown joint 'LHand'"),
        ((StageConfig(joints=["Root", "Neck"]), StageConfig(joints=["Neck"])), "Neck is in stages 1 and 2"),
        ((StageConfig(joints=["Root"], share=0.5), StageConfig(joints=["Neck"], share=0.3)), "add up to 1"),
        ((StageConfig(joints=["Root"], share=0.5), StageConfig(joints=["Neck"])), "every stage or to none"),
        ((), "at least one stage"),
    ],
)
def test_bad_stage_lists_are_named(stages, message):
    with pytest.raises(MmocapError, match="tracker.hierarchy") as error:
        plan_stages(stages, 1500, MASK)
    assert message in str(error.value)


def test_a_stage_below_its_population_names_the_budget():
    # pycma's default population (7 at the neck's 3 parameters) does not give way to the budget...
    with pytest.raises(MmocapError, match="tracker.evaluations.*stage 2 \\(Neck\\).*population 7"):
        plan_stages(SIX_STEP, 60, MASK)
    # ... tracker.stage_population does, down to 2: 60 evaluations run, 25 do not.
    assert [s.population for s in plan_stages(SIX_STEP, 60, MASK, stage_population=20)] == [18, 5, 9, 9, 9, 9]
    with pytest.raises(MmocapError, match="stage 2 \\(Neck\\) gets 1 evaluations, fewer than its population 2"):
        plan_stages(SIX_STEP, 20, MASK, stage_population=20)


@pytest.mark.parametrize(
    "overrides,message",
    [
        (["tracker.search=greedy"], "tracker.search"),
        (["tracker.search=hierarchical", "tracker.hierarchy=7-step"], "unknown hierarchy '7-step'"),
        (["tracker.search=hierarchical", "tracker.hierarchy=[{joints: [Root]}, {joints: [Neck, Toe]}]"],
         "stage 2: unknown joint 'Toe'"),
        (["tracker.search=hierarchical", "tracker.hierarchy=[{joints: [Root], weight: 1}]"], "stage 1: weight: unknown key"),
        (["tracker.search=hierarchical", "tracker.evaluations=19"], "must be at least the population (20), got 19"),
        (["tracker.search=hierarchical", "tracker.evaluations=20"],
         "stage 2 (Neck) gets 1 evaluations, fewer than its population 2"),
        (["tracker.search=hierarchical", "tracker.refine=1.5"], "tracker.refine"),
        (["tracker.search=hierarchical", "tracker.hierarchy_evaluations=0"], "tracker.hierarchy_evaluations"),
    ],
)
def test_config_errors_name_the_key(overrides, message):
    with pytest.raises(MmocapError, match="tracker") as error:
        load_track_config(None, overrides)
    assert message in str(error.value)


@pytest.mark.parametrize("evaluations,cap,hierarchy,refinement", [
    (1500, 1500, 1499, 0),  # within the cap: the default run has no refinement
    (5000, 1500, 1500, 3499),  # the budget beyond the cap goes to the full-body stage
    (5000, None, 4999, 0),
    (3000, 1000, 1000, 1999),
])
def test_the_hierarchy_spends_at_most_its_cap_and_the_rest_refines_the_whole_body(evaluations, cap, hierarchy, refinement):
    stages = plan_stages(SIX_STEP, evaluations, MASK, refine_population=20, stage_population=20,
                         hierarchy_evaluations=cap)
    assert sum(s.evaluations for s in stages[:6]) == hierarchy
    assert sum(s.evaluations for s in stages[6:]) == refinement
    if refinement:
        assert len(stages) == 7 and stages[-1].active.sum() == 39  # one last stage over every free parameter


def test_a_larger_refinement_share_than_the_caps_wins():
    wider = plan_stages(SIX_STEP, 5000, MASK, refine=0.8, refine_population=20, hierarchy_evaluations=1500)
    assert wider[-1].evaluations == 3999


def test_yaml_stages_with_shares_steps_and_populations(tmp_path):
    path = tmp_path / "track.yaml"
    path.write_text(
        "tracker:\n  search: hierarchical\n  evaluations: 400\n  passes: 2\n  hierarchy:\n"
        "    - {joints: [Root, BottomSpine, UpperSpine, Neck], share: 0.5, population: 12}\n"
        "    - {joints: [LShoulder, LElbow, LWrist, RShoulder, RElbow, RWrist], share: 0.3, sigma_scale: 2.0}\n"
        "    - {joints: [LHip, LKnee, LAnkle, RHip, RKnee, RAnkle], share: 0.2}\n"
    )
    stages = make_plan(load_track_config(path).tracker)
    # 399 split 0.25 / 0.15 / 0.1 per pass: 99.75, 59.85, 39.9; the five left go to the largest remainders.
    assert [s.evaluations for s in stages] == [100, 60, 40, 99, 60, 40]
    assert [s.population for s in stages[:3]] == [12, 20, 20]  # tracker.stage_population for the others
    assert stages[1].sigma_scale == 2.0


@pytest.mark.parametrize("name", OPTIMIZER_CONFIGS)
def test_hierarchical_search_spends_exactly_the_budget_and_moves_one_stage_at_a_time(name):
    limits, target = _target()
    fitness, calls = counting(target)
    stages = plan_stages(SIX_STEP, 3000, MASK, passes=2, refine=0.1, refine_population=14)
    chosen = optimizer(name, "hierarchical")
    search = HierarchicalSearch(fitness, limits.lower, limits.upper, np.where(np.arange(51) < 3, 0.05, 0.1), stages, chosen)
    start = target.copy()
    start[MASK] += 0.05
    result = search.optimize(start, seed=3)
    assert result.evaluations == 3000 == sum(len(c) for c in calls)
    assert result.fitness < 0.5 * fitness(start[None])[0]
    assert result.fitness == pytest.approx(((result.pose - target) ** 2).sum())
    every = np.concatenate(calls)
    assert np.all(every >= limits.lower) and np.all(every <= limits.upper)
    # The first call is the start; then each stage's calls vary only that stage's parameters.
    at = 1
    for stage in stages:
        batch = np.concatenate(calls)[at : at + stage.evaluations]
        varying = np.flatnonzero((batch != batch[0]).any(axis=0))
        assert set(varying) <= set(np.flatnonzero(stage.active))
        at += stage.evaluations
    again = HierarchicalSearch(counting(target)[0], limits.lower, limits.upper, np.full(51, 0.1), stages, chosen)
    np.testing.assert_array_equal(again.optimize(start, 3).pose, again.optimize(start, 3).pose)


@pytest.mark.parametrize("strategy", ["numpy", "simd"])
def test_hierarchical_search_on_a_real_evaluator_renders_sub_trees_with_full_render_fitness(strategy):
    body, cameras, masks, poses = tiny_scene(n_poses=1, seed=20)
    evaluator = make_evaluator(strategy, body, cameras)
    evaluator.set_masks(masks)
    config = load_track_config(None, ["tracker.search=hierarchical", "tracker.hierarchy=12-step", "tracker.evaluations=200",
                                      "tracker.refine=0.1", "tracker.stage_population=null"])
    limits = skeleton.load_joint_limits()
    search = make_search(config.tracker, evaluator, limits.lower, limits.upper, MASK)
    result = search.optimize(limits.clip(poses[0]), seed=1)
    assert result.evaluations == 200
    assert evaluator.static is None  # cleared after the frame
    full = make_evaluator("numpy", body, cameras)
    full.set_masks(masks)
    assert full.evaluate(result.pose[None])[0] == result.fitness
    assert result.fitness <= full.evaluate(limits.clip(poses[0])[None])[0]


def test_the_hierarchys_cap_changes_a_runs_digest_only_where_it_splits_the_budget():
    from mmocap.run_folder import config_digest

    def digest(*overrides):
        return config_digest(load_track_config(None, ["tracker.search=hierarchical", *overrides]))

    # Within the cap (the default 1500) and for the flat search the cap changes nothing, so those
    # runs keep the digests they had before it existed and resume.
    assert digest("tracker.hierarchy_evaluations=1000", "tracker.evaluations=900") == digest("tracker.evaluations=900")
    assert digest("tracker.hierarchy_evaluations=null") == digest()
    assert digest("tracker.search=flat", "tracker.hierarchy_evaluations=100") == digest("tracker.search=flat")
    # Where it splits the budget it is part of the run.
    assert digest("tracker.evaluations=5000") != digest("tracker.evaluations=5000", "tracker.hierarchy_evaluations=null")
    assert digest("tracker.evaluations=5000") != digest("tracker.evaluations=5000", "tracker.hierarchy_evaluations=2000")


def test_the_builtin_hierarchies_stages_are_the_named_body_parts():
    six, twelve = BUILTIN_HIERARCHIES["6-step"], BUILTIN_HIERARCHIES["12-step"]
    assert six[1:] == tuple(BODY_PARTS[part] for part in ("head", "left-arm", "right-arm", "left-leg", "right-leg"))
    assert BODY_PARTS["left-forearm"] in twelve and BODY_PARTS["head"] in twelve
    for part, joints in BODY_PARTS.items():  # each a chain from its first joint down, in skeleton order
        indices = [skeleton.JOINTS.index(name) for name in joints]
        assert indices == sorted(indices) and all(skeleton.PARENTS[j] == i for i, j in zip(indices, indices[1:])), part


def test_the_plans_refinement_follows_the_configs_budget_rule():
    # The plan and a run's digest read one rule: the cap splits a budget only beyond cap + 1.
    assert not hierarchy_capped(1501, 1500) and hierarchy_capped(1502, 1500)
    assert not hierarchy_capped(10**6, None)
    assert refinement_share(1501, 0.0, 1500) == 0.0
    assert refinement_share(3001, 0.1, 1500) == 0.5  # 1500 of the 3000 stage evaluations refine
    assert refinement_share(3001, 0.8, 1500) == 0.8
    stages = plan_stages(SIX_STEP, 3001, MASK, refine_population=20, hierarchy_evaluations=1500)
    assert stages[-1].evaluations == 1500 and sum(s.evaluations for s in stages[:6]) == 1500
