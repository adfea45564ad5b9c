import re
from pathlib import Path

import pytest

from mmocap.config import ACTIVE_DOF, TrackConfig, load_track_config
from mmocap.errors import MmocapError
from mmocap.plan import default_population


def test_default_yaml_spells_out_the_model_defaults():
    assert load_track_config() == TrackConfig()
    assert TrackConfig().tracker.evaluations == 1500
    assert TrackConfig().body.vertices == 27393


def test_overrides_reach_nested_keys_and_parse_yaml_values():
    config = load_track_config(None, ["tracker.evaluations=500", "body.vertices=13k", "sequence.cameras=[C1, C2]"])
    assert config.tracker.evaluations == 500
    assert config.body.vertices == 13695
    assert config.sequence.cameras == ["C1", "C2"]


def test_run_folder_names_the_sequence():
    config = load_track_config(None, ["sequence.name=S2_Gestures", "sequence.short=true"])
    assert config.run_folder.name == "S2_Gestures_short"


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("tracker.evaluation=500", "tracker.evaluation: unknown key"),
        ("tracker.evaluations=-1", "tracker.evaluations"),
        ("tracker.evaluations=lots", "tracker.evaluations"),
        ("tracker.strategy=quantum", "unknown strategy 'quantum'"),
        ("sequence.name=S9_Running", "unknown synthetic sequence"),
        ("sequence.source=humaneva", "sequence.subject: required for a humaneva sequence"),
        ("background.detection_rate=2", "background.detection_rate"),
        ("tracker.seed=-1", r"tracker.seed: must be >= 0, got -1"),
        ("tracker.prediction=1.5", r"tracker.prediction: Input should be less than or equal to 1"),
        ("body.seed=-2", r"body.seed: Input should be greater than or equal to 0"),
        ("tracker.evaluations=19", r"tracker.evaluations: must be at least the population \(20\), got 19"),
        ("background.per_camera={C1: {cdd: 4}}", r"background.per_camera.C1.cdd: unknown threshold; choose from cd, diff"),
    ],
)
def test_bad_values_name_the_key(override, message):
    with pytest.raises(MmocapError, match=message):
        load_track_config(None, [override])


def test_config_file_errors_name_the_file(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("tracker: {evaluations: 100\n")
    with pytest.raises(MmocapError, match="bad.yaml: not valid YAML"):
        load_track_config(bad)
    with pytest.raises(MmocapError, match="missing.yaml: no such file"):
        load_track_config(tmp_path / "missing.yaml")
    typo = tmp_path / "typo.yaml"
    typo.write_text("trackr: {evaluations: 100}\n")
    with pytest.raises(MmocapError, match="typo.yaml: trackr: unknown key"):
        load_track_config(typo)


def test_malformed_override_is_rejected():
    with pytest.raises(MmocapError, match=r"^--set: expected KEY=VALUE, got 'tracker.evaluations'$"):
        load_track_config(None, ["tracker.evaluations"])
    with pytest.raises(MmocapError, match=r"^--set tracker.seed.x=1: tracker.seed.x: seed is not a section$"):
        load_track_config(None, ["tracker.seed.x=1"])


def test_a_bad_override_is_blamed_on_the_override_not_the_file(tmp_path):
    with pytest.raises(MmocapError, match=r"^--set tracker.evaluations=-5: tracker.evaluations"):
        load_track_config(None, ["tracker.evaluations=-5"])
    config = tmp_path / "x.yaml"
    config.write_text("tracker: {population: 10}\nbody: {vertices: 3}\n")
    with pytest.raises(MmocapError) as error:
        load_track_config(config, ["tracker.seed=-1", "tracker.population=30"])
    # every error, each blamed where its value came from, on one line
    assert str(error.value) == (
        f"{config}: body.vertices: Input should be greater than or equal to 500; "
        "--set tracker.seed=-1: tracker.seed: must be >= 0, got -1"
    )


def test_evaluations_below_the_default_population_are_caught_on_loading():
    assert default_population() == 14
    flat = ["tracker.search=flat", "tracker.population=null"]
    load_track_config(None, [*flat, "tracker.evaluations=14"])
    with pytest.raises(MmocapError, match=r"must be at least the population \(14\), got 13"):
        load_track_config(None, [*flat, "tracker.evaluations=13"])


def test_a_budget_too_small_for_the_hierarchys_stages_names_the_stage():
    # 20 evaluations: the stage population gives way down to 2, but the neck's share is 1.
    expected = r"^--set tracker.evaluations=20: tracker.evaluations: must be at least the population of every stage: stage \d+"
    with pytest.raises(MmocapError, match=expected + r" \(.+\) gets \d+ evaluations"):
        load_track_config(None, ["tracker.search=hierarchical", "tracker.evaluations=20"])
    load_track_config(None, ["tracker.search=hierarchical", "tracker.evaluations=40"])


def test_the_active_dof_count_is_the_skeletons():
    from mmocap.skeleton import DEFAULT_DOF_MASK

    assert int(DEFAULT_DOF_MASK.sum()) == ACTIVE_DOF


@pytest.mark.parametrize(
    ("override", "key"),
    [
        ("sequence.subject=../S1", "sequence.subject"),
        ("sequence.action=Walking/../../x", "sequence.action"),
        ("sequence.action='..'", "sequence.action"),
        ("sequence.subject=S1\\x", "sequence.subject"),
        ("sequence.cameras=[C1, ../C2]", "sequence.cameras"),
    ],
)
def test_names_that_become_paths_cannot_leave_their_folder(override, key):
    base = ["sequence.source=humaneva", "sequence.subject=S1", "sequence.action=Walking"]
    with pytest.raises(MmocapError, match=rf"^--set {re.escape(override)}: {key}: .* becomes part of a path"):
        load_track_config(None, base + [override])


def test_shortcuts_are_typed_values_blamed_on_their_option():
    shortcut = {"output.folder": (Path("2024-01-01"), "--out")}
    assert load_track_config(None, values=shortcut).run_folder == Path("2024-01-01")
    assert load_track_config(None, values={"output.folder": (Path("yes"), "--out")}).run_folder == Path("yes")
    with pytest.raises(MmocapError, match=r"^--evaluations: tracker.evaluations: must be at least the population"):
        load_track_config(None, ["tracker.search=flat", "tracker.evaluations=100"], {"tracker.evaluations": (5, "--evaluations")})


@pytest.mark.parametrize("out", ["2024-01-01", "yes", "1e3"])
def test_track_command_takes_any_folder_name_for_out(tmp_path, monkeypatch, out):
    import typer
    from typer.testing import CliRunner

    from mmocap.cli.track import track

    seen = []
    monkeypatch.setattr("mmocap.track.run_track", lambda config, **options: seen.append(config))
    app = typer.Typer()
    app.command()(track)
    result = CliRunner().invoke(app, ["--out", str(tmp_path / out), "--evaluations", "300", "--strategy", "numpy", "-q"])
    assert result.exit_code == 0, result.output
    assert seen[0].run_folder == tmp_path / out
    assert (seen[0].tracker.evaluations, seen[0].tracker.strategy) == (300, "numpy")
