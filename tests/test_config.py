import pytest

from mmocap.config import TrackConfig, apply_overrides, load_track_config
from mmocap.errors import MmocapError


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
        ("sequence.source=humaneva", "subject and action are required"),
        ("background.detection_rate=2", "background.detection_rate"),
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
    with pytest.raises(MmocapError, match="--set"):
        apply_overrides({}, ["tracker.evaluations"])


def test_a_bad_override_is_blamed_on_the_override():
    with pytest.raises(MmocapError, match=r"^--set tracker.evaluations=-5: tracker.evaluations"):
        load_track_config(None, ["tracker.evaluations=-5"])
