"""Tests of socm.scenario: the built-in scenario, file reading and validation messages."""

from __future__ import annotations

import copy
import json
import re
import warnings
from pathlib import Path

import pytest
import yaml

from socm import InputError, Scenario, ScenarioError, ScenarioWarning, load_scenario
from socm.core.errors import format_loc, suggest
from socm.core.scenario import validate_scenario
from socm.io.data import read_data

TASK_IDS = ["Door", "PU", "PD", "Fire-D", "Stairs", "R-S", "PTR", "PTW", "Float", "Fire-ex"]
FEATURES = ["Infrared", "Ultrasonic", "Camera", "CO2 detector", "Pan-tilt", "Arm", "Deploy O2",
            "Mobile", "Fast", "Battery >3h", "Land", "Aquatic", "Small"]


@pytest.fixture(scope="module")
def paper() -> Scenario:
    return load_scenario("paper")


@pytest.fixture
def data(paper) -> dict:
    """The paper scenario as plain, editable data."""
    return copy.deepcopy(paper.to_data())


def _problem(data, source: str = "s.yaml") -> ScenarioError:
    with pytest.raises(ScenarioError) as info:
        validate_scenario(data, source)
    return info.value


# -- the built-in scenario ------------------------------------------------------------
def test_paper_scenario_contents(paper):
    assert paper.name == "paper"
    assert paper.task_ids == TASK_IDS
    assert paper.feature_names == FEATURES
    assert [f.group for f in paper.features] == ["sensor"] * 4 + ["actuator"] * 3 + [
        "descriptor"] * 6
    assert paper.robot_names == ["Robot #1", "Robot #2", "Robot #3"]
    door = paper.tasks[0]
    assert door.title == "Opening a door"
    assert door.requires == dict.fromkeys(
        ["Infrared", "Ultrasonic", "Camera", "Pan-tilt", "Arm", "Mobile", "Land"], 1.0)
    assert paper.robots[2].capabilities == dict.fromkeys(
        ["Ultrasonic", "Deploy O2", "Fast", "Aquatic"], 1.0)
    assert [len(t.requires) for t in paper.tasks] == [7, 5, 7, 4, 6, 5, 9, 9, 6, 8]


def test_load_scenario_passes_a_scenario_through(paper):
    assert load_scenario(paper) is paper


@pytest.mark.parametrize("dump", [Scenario.to_yaml, Scenario.to_json])
def test_round_trip_through_text(paper, dump):
    text = dump(paper)
    loaded = yaml.safe_load(text) if dump is Scenario.to_yaml else json.loads(text)
    assert validate_scenario(loaded) == paper


def test_to_data_writes_binary_sets_as_lists_and_weights_as_mappings(data):
    data["tasks"][0]["requires"] = {"Camera": 0.5, "Arm": 1}
    scn = validate_scenario(data)
    assert scn.tasks[0].requires == {"Camera": 0.5, "Arm": 1.0}
    out = scn.to_data()
    assert out["tasks"][0]["requires"] == {"Camera": 0.5, "Arm": 1.0}
    assert out["tasks"][1]["requires"] == ["Camera", "Mobile", "Fast", "Battery >3h", "Land"]
    assert validate_scenario(out) == scn


def test_names_are_stripped(data):
    data["features"][2]["name"] = "  Camera "
    data["tasks"][0]["requires"] = [" Camera"]
    scn = validate_scenario(data)
    assert scn.feature_names[2] == "Camera"
    assert scn.tasks[0].requires == {"Camera": 1.0}


def test_task_without_name_uses_id_as_title(data):
    del data["tasks"][0]["name"]
    assert validate_scenario(data).tasks[0].title == "Door"


def test_robot_without_capabilities_warns(data):
    data["robots"][1]["capabilities"] = []
    with pytest.warns(ScenarioWarning) as record:
        scn = validate_scenario(data, "fleet.yaml")
    assert len(record) == 1
    assert str(record[0].message) == ("fleet.yaml: robots[1]: robot 'Robot #2' has no "
                                      "capabilities and can never fully do a task")
    assert scn.robots[1].capabilities == {}


def test_valid_scenario_does_not_warn(data):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        validate_scenario(data)


# -- validation messages --------------------------------------------------------------
def _set(path, value):
    """A mutation that sets data[path...] = value."""

    def apply(d):
        *head, last = path
        for key in head:
            d = d[key]
        d[last] = value

    return apply


def _delete(path):
    def apply(d):
        *head, last = path
        for key in head:
            d = d[key]
        del d[last]

    return apply


INVALID = [
    ("unknown feature", _set(("tasks", 3, "requires", 1), "Camra"),
     ("tasks", 3, "requires", 1), "unknown feature 'Camra' (did you mean 'Camera'?)",
     "unknown_feature"),
    ("unknown capability", _set(("robots", 1, "capabilities"), ["Camera", "laser"]),
     ("robots", 1, "capabilities", 1), "unknown feature 'laser'", "unknown_feature"),
    ("case-only typo", _set(("tasks", 0, "requires"), ["camera"]),
     ("tasks", 0, "requires", 0), "unknown feature 'camera' (did you mean 'Camera'?)",
     "unknown_feature"),
    ("duplicate task id", _set(("tasks", 4, "id"), "Door"),
     ("tasks", 4, "id"), "duplicate task id 'Door' (first at tasks[0])", "duplicate_name"),
    ("duplicate robot name", _set(("robots", 2, "name"), "Robot #1"),
     ("robots", 2, "name"), "duplicate robot name 'Robot #1' (first at robots[0])",
     "duplicate_name"),
    ("duplicate feature name", _set(("features", 2, "name"), "Infrared"),
     ("features", 2, "name"), "duplicate feature name 'Infrared' (first at features[0])",
     "duplicate_name"),
    ("feature listed twice", _set(("tasks", 0, "requires"), ["Camera", "Arm", "Camera"]),
     ("tasks", 0, "requires", 2), "feature 'Camera' is listed twice (items 0 and 2)",
     "duplicate_feature"),
    ("empty requires list", _set(("tasks", 0, "requires"), []),
     ("tasks", 0, "requires"), "must name at least one feature", "empty"),
    ("empty requires mapping", _set(("tasks", 0, "requires"), {}),
     ("tasks", 0, "requires"), "must name at least one feature", "empty"),
    ("weight 0", _set(("tasks", 0, "requires"), {"Camera": 0}),
     ("tasks", 0, "requires", "Camera"), "weight of 'Camera' must be in (0, 1], got 0.0",
     "out_of_range"),
    ("negative weight", _set(("tasks", 0, "requires"), {"Camera": -0.5}),
     ("tasks", 0, "requires", "Camera"), "weight of 'Camera' must be in (0, 1], got -0.5",
     "out_of_range"),
    ("weight 1.5", _set(("robots", 0, "capabilities"), {"Camera": 1.5}),
     ("robots", 0, "capabilities", "Camera"), "weight of 'Camera' must be in (0, 1], got 1.5",
     "out_of_range"),
    ("weight nan", _set(("tasks", 0, "requires"), {"Camera": float("nan")}),
     ("tasks", 0, "requires", "Camera"), "weight of 'Camera' must be in (0, 1], got nan",
     "out_of_range"),
    ("weight inf", _set(("tasks", 0, "requires"), {"Camera": float("inf")}),
     ("tasks", 0, "requires", "Camera"), "weight of 'Camera' must be in (0, 1], got inf",
     "out_of_range"),
    ("string weight", _set(("tasks", 0, "requires"), {"Camera": "0.5"}),
     ("tasks", 0, "requires", "Camera"),
     "weight of 'Camera' must be a number in (0, 1], got '0.5'", "wrong_type"),
    ("bool weight", _set(("tasks", 0, "requires"), {"Camera": True}),
     ("tasks", 0, "requires", "Camera"),
     "weight of 'Camera' must be a number in (0, 1], got True", "wrong_type"),
    ("requires is a comma string", _set(("tasks", 0, "requires"), "Camera, Arm"),
     ("tasks", 0, "requires"),
     "'Camera, Arm' is one string; give the features as a list, e.g. ['A', 'B']",
     "wrong_type"),
    ("requires is null", _set(("tasks", 0, "requires"), None),
     ("tasks", 0, "requires"),
     "must be a list of feature names or a mapping feature -> weight (got None)", "wrong_type"),
    ("number in requires", _set(("tasks", 0, "requires"), [1]),
     ("tasks", 0, "requires", 0), "a feature name must be a string, got 1", "wrong_type"),
    ("empty task list", _set(("tasks",), []), ("tasks",), "must list at least one task",
     "empty"),
    ("empty robot list", _set(("robots",), []), ("robots",), "must list at least one robot",
     "empty"),
    ("empty feature list", _set(("features",), []), ("features",),
     "must list at least one feature", "empty"),
    ("missing requires", _delete(("tasks", 2, "requires")), ("tasks", 2, "requires"),
     "missing required field", "missing_field"),
    ("missing name", _delete(("name",)), ("name",), "missing required field", "missing_field"),
    ("unknown top-level field", _set(("extra",), 1), ("extra",), "unknown field",
     "unknown_field"),
    ("unknown task field", _set(("tasks", 0, "needs"), ["Camera"]), ("tasks", 0, "needs"),
     "unknown field", "unknown_field"),
    ("group motor", _set(("features", 4, "group"), "motor"), ("features", 4, "group"),
     "input should be 'sensor', 'actuator' or 'descriptor' (got 'motor')", "invalid_choice"),
    ("integer name", _set(("name",), 1), ("name",), "a name must be a string, got 1",
     "wrong_type"),
    ("blank name", _set(("robots", 0, "name"), "  "), ("robots", 0, "name"),
     "a name must not be empty", "invalid_name"),
    ("control character", _set(("tasks", 1, "id"), "Do\x00or"), ("tasks", 1, "id"),
     "a name 'Do\\x00or' holds the control character U+0000", "invalid_name"),
    # invisible and bidirectional characters: two names that look the same on screen
    ("right-to-left override", _set(("robots", 0, "name"), "Robot\u202e1"),
     ("robots", 0, "name"), "a name 'Robot\\u202e1' holds the invisible format character "
     "U+202E RIGHT-TO-LEFT OVERRIDE", "invalid_name"),
    ("zero-width space", _set(("tasks", 1, "id"), "Do\u200bor"), ("tasks", 1, "id"),
     "a name 'Do\\u200bor' holds the invisible format character U+200B ZERO WIDTH SPACE",
     "invalid_name"),
    ("byte-order mark in a feature", _set(("features", 0, "name"), "\ufeffCamera"),
     ("features", 0, "name"), "a feature name '\\ufeffCamera' holds the invisible format "
     "character U+FEFF ZERO WIDTH NO-BREAK SPACE", "invalid_name"),
]


@pytest.mark.parametrize(("mutate", "loc", "message", "code"), [c[1:] for c in INVALID],
                         ids=[c[0] for c in INVALID])
def test_invalid_scenario_message(data, mutate, loc, message, code):
    mutate(data)
    exc = _problem(data, "fleet.yaml")
    assert exc.loc == loc
    assert exc.message == message
    assert exc.code == code
    assert exc.to_dict() == {"code": code, "loc": list(loc), "message": message}
    assert exc.source == "fleet.yaml"
    assert str(exc) == f"fleet.yaml: {format_loc(loc)}: {message}"
    assert "\n" not in str(exc)


@pytest.mark.parametrize(("value", "got"), [(None, "an empty file"), ([1, 2], "a list"),
                                            ("text", "a string"), (3, "a number"),
                                            (True, "a boolean")])
def test_top_level_must_be_a_mapping(value, got):
    exc = _problem(value, "fleet.yaml")
    assert str(exc) == ("fleet.yaml: the top level must be a mapping with name, features, "
                        f"tasks and robots; got {got}")


def test_scenario_error_is_an_input_error(data):
    data["tasks"] = []
    exc = _problem(data)
    assert isinstance(exc, InputError)
    assert isinstance(exc, ValueError)


# -- files --------------------------------------------------------------------------
def test_load_yaml_and_json_files(tmp_path, paper):
    (tmp_path / "a.yaml").write_text(paper.to_yaml(), encoding="utf-8")
    (tmp_path / "b.YML").write_text(paper.to_yaml(), encoding="utf-8")
    (tmp_path / "c.json").write_text(paper.to_json(), encoding="utf-8")
    for name in ("a.yaml", "b.YML", "c.json"):
        assert load_scenario(tmp_path / name) == paper
        assert load_scenario(str(tmp_path / name)) == paper


def _file_problem(path: Path) -> str:
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    text = str(info.value)
    assert "\n" not in text
    return text


def test_file_errors_name_the_file_and_the_field(tmp_path, data):
    data["tasks"][3]["requires"][1] = "Camra"
    for name, text in (("bad.yaml", yaml.safe_dump(data)), ("bad.json", json.dumps(data))):
        path = tmp_path / name
        path.write_text(text, encoding="utf-8")
        assert _file_problem(path) == (f"{path}: tasks[3].requires[1]: unknown feature "
                                       "'Camra' (did you mean 'Camera'?)")


def test_nan_weight_written_as_yaml(tmp_path, data):
    data["tasks"][0]["requires"] = {"Camera": float("nan")}
    path = tmp_path / "nan.yaml"
    path.write_text(yaml.safe_dump(data), encoding="utf-8")
    assert "Camera: .nan" in path.read_text(encoding="utf-8")
    assert _file_problem(path) == (f"{path}: tasks[0].requires.Camera: weight of 'Camera' "
                                   "must be in (0, 1], got nan")


def test_malformed_yaml_gives_the_line(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("name: x\nfeatures:\n  - {name: A, group: sensor\ntasks: []\n",
                    encoding="utf-8")
    # The wording comes from PyYAML (pure Python or libyaml); the place is ours.
    problem = _file_problem(path)
    assert problem.startswith(f"{path}: line 4, column 6: malformed YAML: ")
    assert "expected ',' or '}'" in problem


def test_malformed_json_gives_line_and_column(tmp_path):
    path = tmp_path / "bad.json"
    path.write_text('{"name": "x",\n "features": [}\n', encoding="utf-8")
    assert _file_problem(path) == f"{path}: line 2, column 15: malformed JSON: Expecting value"


def test_empty_files(tmp_path):
    (tmp_path / "e.yaml").write_text("", encoding="utf-8")
    (tmp_path / "e.json").write_text("", encoding="utf-8")
    assert _file_problem(tmp_path / "e.yaml") == (
        f"{tmp_path / 'e.yaml'}: the top level must be a mapping with name, features, tasks "
        "and robots; got an empty file")
    assert _file_problem(tmp_path / "e.json") == (
        f"{tmp_path / 'e.json'}: line 1, column 1: malformed JSON: Expecting value")


def test_unsupported_extension(tmp_path, paper):
    path = tmp_path / "s.txt"
    path.write_text(paper.to_yaml(), encoding="utf-8")
    assert _file_problem(path) == (f"{path}: unsupported file type '.txt': use .yaml, .yml "
                                   "or .json, or a built-in scenario: field, paper")


def test_unknown_builtin_name():
    assert _file_problem(Path("nope")) == ("nope: unsupported file type 'nope': use .yaml, "
                                           ".yml or .json, or a built-in scenario: field, paper")


def test_a_builtin_name_misspelt_gets_a_suggestion():
    assert _file_problem(Path("Paperr")).endswith("built-in scenario: field, paper (did you mean "
                                                  "'paper'?)")


def test_a_device_is_not_a_scenario_file():
    assert _file_problem(Path("/dev/null")) == "/dev/null: not a regular file"


@pytest.mark.parametrize(("name", "text", "message"), [
    ("s.yaml", "name: a\nname: b\n",
     "line 2, column 1: malformed YAML: duplicate key 'name' (first on line 1)"),
    ("s.yaml", "robots:\n  - name: R\n    capabilities: {A: 1, A: 0.5}\n",
     "line 3, column 26: malformed YAML: duplicate key 'A' (first on line 3)"),
    ("s.json", '{"name": "a", "tasks": [], "name": "b"}', "malformed JSON: duplicate key 'name'"),
])
def test_a_key_given_twice_is_an_error(tmp_path, name, text, message):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    assert _file_problem(path) == f"{path}: {message}"


def test_a_byte_order_mark_is_not_content(tmp_path, paper):
    for name, text in (("s.json", paper.to_json()), ("s.yaml", paper.to_yaml())):
        path = tmp_path / name
        path.write_bytes(b"\xef\xbb\xbf" + text.encode("utf-8"))
        assert load_scenario(path) == paper


def test_yaml_merge_keys_still_work(tmp_path):
    path = tmp_path / "m.yaml"
    path.write_text("a: &x {k: 1}\nb:\n  <<: *x\n  k: 2\n", encoding="utf-8")
    assert read_data(path) == {"a": {"k": 1}, "b": {"k": 2}}


@pytest.mark.parametrize("bad", ["Arm, left", "Speed=fast"])
def test_feature_names_cannot_hold_query_separators(paper, bad):
    data = paper.to_data()
    data["features"][5]["name"] = bad
    with pytest.raises(ScenarioError, match=r"features\[5\]\.name: feature name '"
                       + re.escape(bad) + "' holds ',' or '='"):
        validate_scenario(data, "s.yaml")


def test_missing_file(tmp_path):
    path = tmp_path / "nope.yaml"
    assert _file_problem(path) == f"{path}: no such file"
    # A file name close to a built-in scenario gets a suggestion.
    assert _file_problem(tmp_path / "paper.yml") == (
        f"{tmp_path / 'paper.yml'}: no such file (did you mean 'paper'?)")


def test_undecodable_file(tmp_path):
    path = tmp_path / "bin.yaml"
    path.write_bytes(b"\xff\xfe\x00name")
    assert _file_problem(path).startswith(f"{path}: cannot read file (UnicodeDecodeError: ")


def test_directory_instead_of_file(tmp_path):
    path = tmp_path / "dir.yaml"
    path.mkdir()
    assert _file_problem(path) == f"{path}: is a directory, not a file"


# -- helpers ------------------------------------------------------------------------
def test_format_loc():
    assert format_loc(("tasks", 3, "requires", 1)) == "tasks[3].requires[1]"
    assert format_loc(("tasks", 0, "requires", "Camera")) == "tasks[0].requires.Camera"
    assert format_loc(()) == ""


def test_suggest():
    assert suggest("Camra", FEATURES) == " (did you mean 'Camera'?)"
    assert suggest("fast", FEATURES) == " (did you mean 'Fast'?)"
    assert suggest("Zzzzzz", FEATURES) == ""
