import re
from pathlib import Path
from types import UnionType

import pytest

from mmocap.config import ACTIVE_DOF, TrackConfig, load_track_config
from mmocap.errors import MmocapError
from mmocap.plan import default_population


def test_default_yaml_spells_out_the_model_defaults():
    assert load_track_config() == TrackConfig()
    assert TrackConfig().tracker.evaluations == 1500
    assert TrackConfig().body.vertices == 13695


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


# -- the rules every field keeps (mmocap.config_input), on every section ------------------------------


def _number_fields(model, prefix=""):
    """(dotted key, int or float) of every numeric field under ``model``, sections included."""
    import typing

    from pydantic import BaseModel

    for name, field in model.model_fields.items():
        members = typing.get_args(field.annotation) if typing.get_origin(field.annotation) in (typing.Union, UnionType) else (
            field.annotation,)
        for member in members:
            if isinstance(member, type) and issubclass(member, BaseModel):
                yield from _number_fields(member, f"{prefix}{name}.")
            elif member in (int, float):
                yield f"{prefix}{name}", member


NUMBER_FIELDS = sorted(set(_number_fields(TrackConfig)))
FLOAT_KEYS = [key for key, kind in NUMBER_FIELDS if kind is float]
INT_KEYS = [key for key, kind in NUMBER_FIELDS if kind is int]


def test_the_rules_reach_every_section():
    # the optimiser sections and the sequence are edited elsewhere; the base class covers them all
    assert {"tracker.pso.c1", "tracker.pso.velocity", "tracker.sigma_translation", "background.detection_rate"} <= set(FLOAT_KEYS)
    assert {"tracker.evaluations", "body.seed", "sequence.trial", "tracker.apf.layers"} <= set(INT_KEYS)


@pytest.mark.parametrize("key", FLOAT_KEYS)
@pytest.mark.parametrize("value", [".inf", "-.inf", ".nan", "1.0e+308"])
def test_every_float_key_refuses_infinities_nan_and_overflowing_values(key, value):
    item = f"{key}={value}"
    with pytest.raises(MmocapError, match=rf"^--set {re.escape(item)}: {re.escape(key)}: "):
        load_track_config(None, [item])


@pytest.mark.parametrize("key", INT_KEYS)
@pytest.mark.parametrize("value", ["true", "false", "no"])
def test_no_int_key_takes_a_true_false_value_for_a_number(key, value):
    item = f"{key}={value}"
    with pytest.raises(MmocapError, match=rf"^--set {item}: {re.escape(key)}: expects a number, got (true|false)"):
        load_track_config(None, [item])


@pytest.mark.parametrize("key", INT_KEYS)
def test_every_int_key_refuses_a_value_beyond_32_bits(key):
    item = f"{key}={2**31}"
    with pytest.raises(MmocapError, match=rf"^--set {item}: {re.escape(key)}: "):
        load_track_config(None, [item])


@pytest.mark.parametrize(
    ("override", "message"),
    [
        # the corpus's: each ran today, to a null in run.json or a NaN pose
        ("tracker.sigma_translation=.inf", r"tracker.sigma_translation: Input should be a finite number"),
        ("tracker.sigma_rotation=.inf", r"tracker.sigma_rotation: Input should be a finite number"),
        ("tracker.pso.velocity=.inf", r"tracker.pso.velocity: Input should be a finite number"),
        ("tracker.pso.c1=.inf", r"tracker.pso.c1: Input should be a finite number"),
        ("background.per_camera={C1: {diff: .inf}}", r"background.per_camera.C1.diff: Input should be a finite number"),
        ("tracker.sigma_rotation=1e308", r"tracker.sigma_rotation: must be a finite number within -1e\+06..1e\+06, got 1e\+308"),
        ("tracker.evaluations=true", r"tracker.evaluations: expects a number, got true \(a true/false value\)"),
        ("body.seed=true", r"body.seed: expects a number, got true"),
        ("sequence.trial=true", r"sequence.trial: expects a number, got true"),
        # variants: a stage's factor, a threshold's bool, a string that overflows, a huge seed
        ("tracker.hierarchy=[{joints: [Root], sigma_scale: .inf}]", r"tracker.hierarchy: stage 1: sigma_scale: Input should be"),
        ("tracker.hierarchy=[{joints: [Root], population: true}]", r"tracker.hierarchy: stage 1: population: expects a number"),
        ("background.per_camera={C1: {diff: true}}", r"background.per_camera.C1.diff: expects a number, got true"),
        ("tracker.pso.c2=1e400", r"tracker.pso.c2: Input should be a finite number"),
        ("tracker.seed=99999999999999999999", r"tracker.seed: must be an integer within -2147483647..2147483647"),
        ("tracker.sigma_translation=1000000.5", r"tracker.sigma_translation: must be a finite number within"),
    ],
)
def test_numbers_that_are_not_numbers_are_refused_naming_the_key(override, message):
    with pytest.raises(MmocapError, match=rf"^--set {re.escape(override)}: {message}"):
        load_track_config(None, [override])


def test_the_largest_magnitudes_are_still_taken():
    from mmocap.config_input import MAX_FLOAT, MAX_INT

    config = load_track_config(None, [f"tracker.sigma_translation={MAX_FLOAT!r}", f"tracker.seed={MAX_INT}"])
    assert (config.tracker.sigma_translation, config.tracker.seed) == (MAX_FLOAT, MAX_INT)
    assert load_track_config(None, ["tracker.cmaes.active=true"]).tracker.cmaes.active is True  # a bool key takes a bool


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("output.folder=2024-01-01", r"output.folder: was read as a date \(2024-01-01\); quote it \('2024-01-01'\)"),
        ("sequence.subject=2024-01-01", r"sequence.subject: was read as a date"),
        ("sequence.subject=yes", r"sequence.subject: was read as true \(YAML reads yes, no, on and off so\); quote it"),
        ("output.folder=''", r"output.folder: is empty; give a folder or file"),
        ("output.mask_cache_folder=''", r"output.mask_cache_folder: is empty"),
        ('output.folder="runs/a\\nb"', r"output.folder: holds a control character \('\\n'\)"),
        ('sequence.cameras=[C1, "C\\t2"]', r"sequence.cameras: holds a control character \('\\t'\)"),
        ('background.per_camera={"C\\r1": {diff: 9.0}}', r"background.per_camera: holds a control character \('\\r'\)"),
    ],
)
def test_dates_bools_empty_paths_and_control_characters_are_not_taken_for_text(override, message):
    with pytest.raises(MmocapError, match=rf"^--set {re.escape(override)}: {message}"):
        load_track_config(None, [override])


def test_a_quoted_date_is_a_folder_name():
    assert load_track_config(None, ["output.folder='2024-01-01'"]).run_folder == Path("2024-01-01")


def test_an_error_that_a_set_brought_about_blames_the_set(tmp_path):
    # the file's 30 evaluations are fine until the --set raises the population above them
    config = tmp_path / "x.yaml"
    config.write_text("tracker: {evaluations: 30, search: flat}\n")
    expected = r"^--set tracker.population=40: tracker.evaluations: must be at least the population \(40\)"
    with pytest.raises(MmocapError, match=expected):
        load_track_config(config, ["tracker.seed=3", "tracker.population=40"])
    config.write_text("tracker: {evaluations: 20, search: flat}\n")
    with pytest.raises(MmocapError, match=r"^--set tracker.search=hierarchical: tracker.evaluations: must be at least the "
                       "population of every stage"):
        load_track_config(config, ["tracker.search=hierarchical"])
    # an error the file makes alone stays the file's, whatever else is set
    config.write_text("tracker: {evaluations: 10, search: flat}\n")
    expected = rf"^{re.escape(str(config))}: tracker.evaluations: must be at least the population \(20\)"
    with pytest.raises(MmocapError, match=expected):
        load_track_config(config, ["tracker.seed=3"])


def test_an_empty_config_file_is_not_the_defaults(tmp_path):
    for text in ("", "\n\n", "# all defaults, I thought\n"):
        empty = tmp_path / "empty.yaml"
        empty.write_text(text)
        with pytest.raises(MmocapError, match=r"empty.yaml: holds no settings \(it is empty or only comments\)"):
            load_track_config(empty)


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("tracker..seed=1", r"tracker..seed: a part of the key is empty"),
        (".seed=1", r".seed: a part of the key is empty"),
        ("tracker.seed={a: 1, a: 2}", r"cannot parse the value of 'tracker.seed': not valid YAML: line 1, column 8: the key"),
        ("sequence.cameras=&a [*a]", r"cannot parse the value of 'sequence.cameras': not a usable YAML value: holds itself"),
    ],
)
def test_malformed_set_items_name_the_item(override, message):
    with pytest.raises(MmocapError, match=rf"^--set {re.escape(override)}: {message}"):
        load_track_config(None, [override])


def test_a_long_or_multi_line_set_item_is_named_on_one_short_line():
    deep = "[" * 500 + "]" * 500
    with pytest.raises(MmocapError) as info:
        load_track_config(None, [f"sequence.cameras={deep}"])
    assert str(info.value).startswith("--set sequence.cameras=[[[[") and len(str(info.value)) < 250
    assert "...: cannot parse the value of 'sequence.cameras': not a usable YAML value: nests deeper than 32" in str(info.value)
    with pytest.raises(MmocapError, match=r"^--set tracker.seed=-1\\n: tracker.seed: must be >= 0, got -1$"):
        load_track_config(None, ["tracker.seed=-1\n"])


def test_a_float_too_large_for_an_int_key_says_so():
    with pytest.raises(MmocapError, match=r"^--set sequence.last_frame=1.0e\+30: sequence.last_frame: must be an integer within"):
        load_track_config(None, ["sequence.last_frame=1.0e+30"])
    assert load_track_config(None, ["sequence.last_frame=12.0"]).sequence.last_frame == 12
