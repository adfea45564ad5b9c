"""What config input must be (mmocap.config_input): YAML files and values, and the value rules."""

import time

import pytest

from mmocap.config_input import MAX_YAML_DEPTH, check_path_name, load_yaml_text, plain_value_problem, read_yaml
from mmocap.errors import MmocapError


def test_a_key_given_twice_is_an_error_naming_its_line(tmp_path):
    config = tmp_path / "twice.yaml"
    config.write_text("tracker:\n  evaluations: 500\nbody: {seed: 1}\ntracker:\n  seed: 2\n")
    with pytest.raises(MmocapError, match=r"twice.yaml: not valid YAML: line 4, column 1: the key 'tracker' is given twice$"):
        read_yaml(config)
    nested = tmp_path / "nested.yaml"
    nested.write_text("tracker:\n  seed: 1\n  seed: 2\n")
    with pytest.raises(MmocapError, match=r"line 3, column 3: the key 'seed' is given twice"):
        read_yaml(nested)


def test_a_merge_key_may_be_overridden_and_merged_keys_are_no_duplicates(tmp_path):
    config = tmp_path / "merge.yaml"
    config.write_text("common: &common {seed: 1, evaluations: 300}\ntracker:\n  <<: *common\n  seed: 2\n")
    assert read_yaml(config)["tracker"] == {"seed": 2, "evaluations": 300}


@pytest.mark.parametrize("encoding", ["utf-16", "utf-16-le", "utf-16-be", "utf-32"])
def test_a_utf16_or_utf32_file_is_told_to_be_utf8(tmp_path, encoding):
    config = tmp_path / "wide.yaml"
    config.write_bytes("tracker: {seed: 1}\n".encode(encoding))
    with pytest.raises(MmocapError, match=r"wide.yaml: is UTF-(16|32|16 or UTF-32) text( \(.*\))?; save it as UTF-8$"):
        read_yaml(config)


def test_utf8_with_a_byte_order_mark_is_read_and_other_bytes_are_named(tmp_path):
    config = tmp_path / "bom.yaml"
    config.write_bytes("tracker: {seed: 1}\n".encode("utf-8-sig"))
    assert read_yaml(config) == {"tracker": {"seed": 1}}
    latin = tmp_path / "latin.yaml"
    latin.write_bytes("output: {folder: caf\u00e9}\n".encode("latin-1"))
    with pytest.raises(MmocapError, match=r"latin.yaml: is not UTF-8 text \(byte 0xe9 at offset 20\); save it as UTF-8$"):
        read_yaml(latin)


def test_an_empty_file_a_folder_and_a_list_are_no_config(tmp_path):
    empty = tmp_path / "empty.yaml"
    empty.write_text("# nothing yet\n")
    with pytest.raises(MmocapError, match=r"empty.yaml: holds no settings \(it is empty or only comments\)"):
        read_yaml(empty)
    with pytest.raises(MmocapError, match=r": is a folder, not a YAML file$"):
        read_yaml(tmp_path)
    listed = tmp_path / "list.yaml"
    listed.write_text("- tracker\n")
    with pytest.raises(MmocapError, match=r"list.yaml: must be a mapping of config sections$"):
        read_yaml(listed)


def test_deep_nesting_is_one_line_not_a_recursion_error(tmp_path):
    deep = tmp_path / "deep.yaml"
    deep.write_text("{a: " * 1000 + "1" + "}" * 1000 + "\n")
    with pytest.raises(MmocapError, match=rf"deep.yaml: not a usable YAML value: nests deeper than {MAX_YAML_DEPTH} levels$"):
        read_yaml(deep)
    indented = tmp_path / "indented.yaml"
    indented.write_text("".join("  " * level + f"k{level}:\n" for level in range(40)) + "  " * 40 + "x: 1\n")
    with pytest.raises(MmocapError, match=r"nests deeper than"):
        read_yaml(indented)
    fine = tmp_path / "fine.yaml"
    fine.write_text("tracker: {hierarchy: [{joints: [Root, Neck], share: 0.5}]}\n")
    assert read_yaml(fine)["tracker"]["hierarchy"][0]["joints"] == ["Root", "Neck"]


def test_an_alias_bomb_is_refused_at_once_without_expanding_it(tmp_path):
    lines = ["a0: &a0 [x, x, x, x, x, x, x, x, x]"]
    lines += [f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 9)}]" for i in range(1, 10)]
    bomb = tmp_path / "bomb.yaml"
    bomb.write_text("\n".join(lines) + "\n")
    started = time.monotonic()
    with pytest.raises(MmocapError, match=r"bomb.yaml: not a usable YAML value: holds more than 100,000 values once its aliases"):
        read_yaml(bomb)
    assert time.monotonic() - started < 5  # its 9^10 values are never built
    recursive = tmp_path / "recursive.yaml"
    recursive.write_text("tracker: &t {seed: *t}\n")
    with pytest.raises(MmocapError, match=r"recursive.yaml: not a usable YAML value: holds itself \(a recursive YAML alias\)$"):
        read_yaml(recursive)


def test_a_few_aliases_are_fine():
    assert load_yaml_text("a: &c [C1, C2]\nb: *c\n", "x") == {"a": ["C1", "C2"], "b": ["C1", "C2"]}


@pytest.mark.parametrize("name", ["", ".", "..", "../S1", "S1/x", "S1\\x", "a..b", "C1\n", "C\t1", "C\x001", "C\x7f"])
def test_names_that_would_leave_their_folder_or_split_a_line_are_refused(name):
    with pytest.raises(ValueError, match=r"^camera: .* becomes part of a path"):
        check_path_name(name, "camera")


@pytest.mark.parametrize("name", ["C1", "BW4", "cam_0", "Cam-1", "S1.left"])
def test_plain_names_pass(name):
    assert check_path_name(name, "camera") == name


def test_values_of_a_dict_and_a_list_are_checked_by_their_item_type():
    thresholds = dict[str, dict[str, float]]
    assert plain_value_problem({"C1": {"diff": True}}, thresholds) == "C1.diff: expects a number, got true (a true/false value)"
    assert plain_value_problem([1, False], list[int] | None) == "expects a number, got false (a true/false value)"
    assert plain_value_problem({"C1": {"diff": 9.0}}, thresholds) is None
    assert plain_value_problem(True, bool | None) is None
