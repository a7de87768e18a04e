"""Tests of the ``socm`` command line: outputs, files, exit codes and error messages.

Most tests call :func:`socm.cli.main` in-process (fast); a few run
``python -m socm`` to check exit codes and stderr end to end. Every test runs
in its own empty working directory, so file names in messages are exact.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
import yaml
from cli_helpers import error_line, listing, run

import socm
from socm import SOCM, ScenarioWarning, load_scenario
from socm.cli import main
from socm.core.scenario import validate_scenario
from socm.plots import FIGURES

PNG = b"\x89PNG\r\n\x1a\n"
TASK_IDS = ["Door", "PU", "PD", "Fire-D", "Stairs", "R-S", "PTR", "PTW", "Float", "Fire-ex"]
ROBOTS = ["Robot #1", "Robot #2", "Robot #3"]
ALLOCATION_KEYS = ["robot", "bmu", "nearest_task", "distance", "covered", "missing",
                   "feasible", "ranking", "method", "policy", "given", "recalled", "coverage",
                   "team", "uncovered", "nobody_has"]


# -- helpers --------------------------------------------------------------------------
@pytest.fixture(scope="module")
def model_file(tmp_path_factory) -> Path:
    """A model trained by the CLI on the paper scenario, seed 0 (outside ``cwd``)."""
    path = tmp_path_factory.mktemp("model") / "m.npz"
    assert main(["train", "paper", "-o", str(path), "--seed", "0"]) == 0
    return path


@pytest.fixture(scope="module")
def library_model(model_file) -> SOCM:
    return SOCM.load(model_file)


def paper_data() -> dict:
    return load_scenario("paper").to_data()


def allocate_json(capsys, model: Path, *query: str) -> dict:
    code, out, err = run(capsys, "allocate", str(model), *query, "--json")
    assert (code, err) == (0, "")
    obj = json.loads(out)  # the whole of stdout is one JSON object
    assert isinstance(obj, dict)
    assert list(obj) == ALLOCATION_KEYS
    return obj


# -- scenario and validate ------------------------------------------------------------
def test_scenario_prints_the_builtin_yaml(cwd, capsys):
    code, out, err = run(capsys, "scenario", "paper")
    assert (code, err) == (0, "")
    data = yaml.safe_load(out)
    scn = validate_scenario(data)
    assert scn == load_scenario("paper")
    assert scn.name == "paper"
    assert [t["id"] for t in data["tasks"]] == TASK_IDS
    assert len(data["features"]) == 13
    assert [r["name"] for r in data["robots"]] == ROBOTS
    assert listing(cwd) == []


def test_scenario_yaml_round_trips_through_validate(cwd, capsys):
    _, text, _ = run(capsys, "scenario", "paper")
    (cwd / "mine.yaml").write_text(text, encoding="utf-8")
    code, out, err = run(capsys, "validate", "mine.yaml")
    assert (code, err) == (0, "")
    assert "mine.yaml: scenario 'paper' is valid" in out
    assert re.search(r"features\s*│\s*13\s*│\s*4 sensors, 3 actuators, 6 descriptors", out)
    assert re.search(r"tasks\s*│\s*10\s*│\s*Door \(7\), PU \(5\)", out)
    assert re.search(r"robots\s*│\s*3\s*│\s*Robot #1 \(5\), Robot #2 \(5\), Robot #3 \(4\)",
                     out)
    assert re.search(r"weights\s*│\s*│\s*binary", out)
    # `socm scenario FILE` prints the file back unchanged.
    code, again, err = run(capsys, "scenario", "mine.yaml")
    assert (code, err, again) == (0, "", text)


def test_validate_json_with_weights(cwd, capsys):
    data = paper_data()
    data["tasks"][0]["requires"] = {"Camera": 0.5, "Arm": 1.0}
    (cwd / "w.json").write_text(json.dumps(data), encoding="utf-8")
    code, out, err = run(capsys, "validate", "w.json")
    assert (code, err) == (0, "")
    assert "w.json: scenario 'paper' is valid" in out
    assert re.search(r"Door \(2\)", out)
    assert re.search(r"weights\s*│\s*│\s*weighted", out)


def test_no_arguments_shows_help(capsys):
    code, out, err = run(capsys)
    assert (code, err) == (0, "")
    assert out.startswith("Usage: socm [OPTIONS] COMMAND [ARGS]...")
    for command in ("scenario", "validate", "train", "allocate", "show", "reproduce"):
        assert re.search(rf"^\s+{command}\s", out, re.MULTILINE)


def test_version(capsys):
    code, out, err = run(capsys, "--version")
    assert (code, err) == (0, "")
    assert out == f"socm {socm.__version__}\n"


# -- train, allocate, show ------------------------------------------------------------
def test_train_writes_the_model_and_a_summary(cwd, capsys):
    code, out, err = run(capsys, "train", "paper", "-o", "m.npz", "--seed", "0")
    assert (code, err) == (0, "")
    assert listing(cwd) == ["m.npz"]  # no temporary file left beside it
    assert "trained 'paper' -> m.npz" in out
    assert re.search(r"lattice\s*│\s*8 x 8\s*│", out)
    assert re.search(r"iterations\s*│\s*2000\s*│", out)
    assert re.search(r"sigma0 / eta0\s*│\s*5.0 / 0.1\s*│", out)
    assert re.search(r"seed\s*│\s*0\s*│", out)
    assert re.search(r"domains\s*│\s*unit\s*│", out)
    qe = float(re.search(r"quantization error\s*│\s*([0-9.]+)\s*│", out).group(1))
    model = SOCM.load("m.npz")
    assert qe == pytest.approx(model.map_.quantization_error(model._task_inputs), abs=5e-5)
    assert model.get_params() == {"rows": None, "cols": None, "iterations": 2000,
                                  "sigma0": 5.0, "eta0": 0.1, "random_state": 0,
                                  "domains": "unit", "qe_interval": None,
                                  "algorithm": "online"}


def test_train_options_reach_the_model(cwd, capsys):
    code, out, err = run(capsys, "train", "paper", "-o", "s.npz", "--seed", "3", "--rows", "5",
                         "--cols", "6", "--iterations", "300", "--sigma0", "2.5", "--eta0",
                         "0.5", "--domains", "task")
    assert (code, err) == (0, "")
    assert re.search(r"lattice\s*│\s*5 x 6\s*│", out)
    model = SOCM.load("s.npz")
    assert model.lattice_shape == (5, 6)
    assert model.get_params() == {"rows": 5, "cols": 6, "iterations": 300, "sigma0": 2.5,
                                  "eta0": 0.5, "random_state": 3, "domains": "task",
                                  "qe_interval": None, "algorithm": "online"}


def test_train_is_deterministic_per_seed(cwd, capsys):
    for name, seed in (("a.npz", "0"), ("b.npz", "0"), ("c.npz", "1")):
        assert main(["train", "paper", "-o", name, "--seed", seed]) == 0
    capsys.readouterr()
    a, b, c = ((cwd / n).read_bytes() for n in ("a.npz", "b.npz", "c.npz"))
    assert a == b
    assert a != c


def test_train_overwrites_an_existing_model(cwd, capsys, model_file):
    shutil.copy(model_file, cwd / "m.npz")
    code, _, err = run(capsys, "train", "paper", "-o", "m.npz", "--seed", "1")
    assert (code, err) == (0, "")
    assert SOCM.load("m.npz").random_state == 1
    assert listing(cwd) == ["m.npz"]


def test_allocate_learned_task(capsys, model_file, library_model):
    obj = allocate_json(capsys, model_file, "--task", "Door")
    assert obj["robot"] == "Robot #2"
    assert obj["nearest_task"] == "Door"
    assert obj["missing"] == ["Infrared", "Pan-tilt"]
    assert obj["covered"] == ["Ultrasonic", "Camera", "Arm", "Mobile", "Land"]
    assert obj["feasible"] is False
    assert len(obj["bmu"]) == 2 and all(0 <= i < 8 for i in obj["bmu"])
    assert [r["robot"] for r in obj["ranking"]][0] == "Robot #2"
    assert sorted(r["robot"] for r in obj["ranking"]) == ROBOTS
    distances = [r["distance"] for r in obj["ranking"]]
    assert distances == sorted(distances)
    assert obj == library_model.allocate(task="Door").to_dict()


def test_allocate_novel_requirements(capsys, model_file, library_model):
    obj = allocate_json(capsys, model_file, "--requires", "Fast,Battery >3h,Aquatic")
    assert obj["robot"] == "Robot #3"
    assert obj["covered"] == ["Fast", "Aquatic"]
    assert obj["missing"] == ["Battery >3h"]
    assert obj["feasible"] is False
    assert obj == library_model.allocate(requires=["Fast", "Battery >3h", "Aquatic"]).to_dict()


def test_allocate_requires_tolerates_spaces(capsys, model_file):
    spaced = allocate_json(capsys, model_file, "--requires", " Fast , Battery >3h,Aquatic ")
    plain = allocate_json(capsys, model_file, "--requires", "Fast,Battery >3h,Aquatic")
    assert spaced == plain


def test_allocate_symbol_only(capsys, model_file, library_model):
    obj = allocate_json(capsys, model_file, "--symbol", "Stairs")
    assert obj["nearest_task"] == "Stairs"
    assert obj["robot"] == "Robot #2"
    assert obj["missing"] == ["Infrared", "Pan-tilt"]
    assert obj == library_model.allocate(symbol="Stairs").to_dict()


def test_allocate_weighted_requirements(capsys, model_file, library_model):
    obj = allocate_json(capsys, model_file, "--requires", "Fast=0.5,Aquatic")
    assert obj["robot"] == "Robot #3"
    assert obj["covered"] == ["Fast", "Aquatic"]
    assert obj["missing"] == []
    assert obj["feasible"] is True
    assert obj == library_model.allocate(requires={"Fast": 0.5, "Aquatic": 1.0}).to_dict()
    unweighted = allocate_json(capsys, model_file, "--requires", "Fast,Aquatic")
    assert obj["distance"] != unweighted["distance"]  # the weight changed the query


def test_allocate_table(capsys, model_file):
    code, out, err = run(capsys, "allocate", str(model_file), "--task", "Door")
    assert (code, err) == (0, "")
    assert out.startswith("allocation of task Door\n")
    assert re.search(r"robot\s*│\s*Robot #2\s*│", out)
    assert re.search(r"nearest task\s*│\s*Door\s*│", out)
    assert re.search(r"feasible\s*│\s*no: the robot lacks some requirements\s*│", out)
    assert re.search(r"missing\s*│\s*Infrared, Pan-tilt\s*│", out)
    code, out, err = run(capsys, "allocate", str(model_file), "--requires", "Fast=0.5,Aquatic")
    assert (code, err) == (0, "")
    assert out.startswith("allocation of requires Fast=0.5, Aquatic\n")
    assert re.search(r"feasible\s*│\s*yes\s*│", out)


@pytest.mark.parametrize("query", [["--task", "Door"], []], ids=["query", "no-query"])
def test_show_writes_a_png(cwd, capsys, model_file, query):
    code, out, err = run(capsys, "show", str(model_file), "-o", "fig.png", *query)
    assert (code, err) == (0, "")
    assert out == "wrote fig.png\n"
    assert listing(cwd) == ["fig.png"]
    assert (cwd / "fig.png").read_bytes()[:8] == PNG


# -- bad scenario files ---------------------------------------------------------------
def _mutated(mutate, fmt: str = "yaml"):
    def make() -> str:
        data = paper_data()
        mutate(data)
        return json.dumps(data) if fmt == "json" else yaml.safe_dump(data, sort_keys=False)

    return make


def _setter(value, *path):
    def mutate(d):
        for key in path[:-1]:
            d = d[key]
        d[path[-1]] = value

    return mutate


def _deleter(*path):
    def mutate(d):
        for key in path[:-1]:
            d = d[key]
        del d[path[-1]]

    return mutate


UNKNOWN = "tasks[3].requires[1]: unknown feature 'Camra' (did you mean 'Camera'?)"
# (id, file name, content maker or None for no file, message after "socm: error: FILE: ")
BAD_FILES = [
    ("unknown-feature-yaml", "unk.yaml", _mutated(_setter("Camra", "tasks", 3, "requires", 1)),
     UNKNOWN),
    ("unknown-feature-json", "unk.json",
     _mutated(_setter("Camra", "tasks", 3, "requires", 1), "json"), UNKNOWN),
    ("duplicate-task", "dup.yaml", _mutated(_setter("Door", "tasks", 4, "id")),
     "tasks[4].id: duplicate task id 'Door' (first at tasks[0])"),
    ("duplicate-robot", "dup.json", _mutated(_setter("Robot #1", "robots", 2, "name"), "json"),
     "robots[2].name: duplicate robot name 'Robot #1' (first at robots[0])"),
    ("duplicate-feature", "dup.yml", _mutated(_setter("Infrared", "features", 2, "name")),
     "features[2].name: duplicate feature name 'Infrared' (first at features[0])"),
    ("empty-requires", "e.yaml", _mutated(_setter([], "tasks", 0, "requires")),
     "tasks[0].requires: must name at least one feature"),
    ("weight-0", "w.yaml", _mutated(_setter({"Camera": 0}, "tasks", 0, "requires")),
     "tasks[0].requires.Camera: weight of 'Camera' must be in (0, 1], got 0.0"),
    ("weight-1.5", "w.json", _mutated(_setter({"Camera": 1.5}, "robots", 1, "capabilities"),
                                      "json"),
     "robots[1].capabilities.Camera: weight of 'Camera' must be in (0, 1], got 1.5"),
    ("weight-nan", "w.yaml", _mutated(_setter({"Camera": float("nan")}, "tasks", 0, "requires")),
     "tasks[0].requires.Camera: weight of 'Camera' must be in (0, 1], got nan"),
    ("weight-string", "w.yaml", _mutated(_setter({"Camera": "0.5"}, "tasks", 0, "requires")),
     "tasks[0].requires.Camera: weight of 'Camera' must be a number in (0, 1], got '0.5'"),
    ("requires-string", "r.yaml", _mutated(_setter("Camera, Arm", "tasks", 0, "requires")),
     "tasks[0].requires: 'Camera, Arm' is one string; give the features as a list, e.g. "
     "['A', 'B']"),
    ("no-tasks", "t.yaml", _mutated(_setter([], "tasks")), "tasks: must list at least one task"),
    ("no-robots", "r.json", _mutated(_setter([], "robots"), "json"),
     "robots: must list at least one robot"),
    ("missing-field", "m.yaml", _mutated(_deleter("tasks", 2, "requires")),
     "tasks[2].requires: missing required field"),
    ("unknown-field", "u.yaml", _mutated(_setter(1, "extra")), "extra: unknown field"),
    ("group-motor", "g.yaml", _mutated(_setter("motor", "features", 4, "group")),
     "features[4].group: input should be 'sensor', 'actuator' or 'descriptor' (got 'motor')"),
    ("malformed-yaml", "bad.yaml",
     lambda: "name: x\nfeatures:\n  - {name: A, group: sensor\ntasks: []\n",
     re.compile(r"line 4, column 6: malformed YAML: .*expected ',' or '\}'")),
    ("malformed-json", "bad.json", lambda: '{"name": "x",\n "features": [}\n',
     "line 2, column 15: malformed JSON: Expecting value"),
    ("top-level-list", "list.yaml", lambda: "- name: x\n- name: y\n",
     "the top level must be a mapping with name, features, tasks and robots; got a list"),
    ("top-level-list-json", "list.json", lambda: "[1, 2]",
     "the top level must be a mapping with name, features, tasks and robots; got a list"),
    ("empty-file", "empty.yaml", lambda: "",
     "the top level must be a mapping with name, features, tasks and robots; got an empty "
     "file"),
    ("txt", "s.txt", lambda: load_scenario("paper").to_yaml(),
     "unsupported file type '.txt': use .yaml, .yml or .json, or a built-in scenario: field, "
     "paper"),
    ("nonexistent", "nope.yaml", None, "no such file"),
]


@pytest.mark.parametrize("command", ["validate", "train"])
@pytest.mark.parametrize(("name", "make", "message"), [c[1:] for c in BAD_FILES],
                         ids=[c[0] for c in BAD_FILES])
def test_bad_scenario_file(cwd, capsys, command, name, make, message):
    if make is not None:
        (cwd / name).write_text(make(), encoding="utf-8")
    before = listing(cwd)
    args = ["validate", name] if command == "validate" else ["train", name, "-o", "out.npz"]
    code, out, err = run(capsys, *args)
    assert code == 2
    line = error_line(err)
    if isinstance(message, re.Pattern):  # wording from PyYAML, which varies by build
        assert line.startswith(f"socm: error: {name}: ")
        assert message.fullmatch(line.removeprefix(f"socm: error: {name}: "))
    else:
        assert line == f"socm: error: {name}: {message}"
    assert out == ""
    assert listing(cwd) == before  # in particular no out.npz and no temporary file


def test_nan_weight_file_really_holds_yaml_nan():
    text = dict((c[0], c[2]) for c in BAD_FILES)["weight-nan"]()
    assert "Camera: .nan" in text


@pytest.mark.parametrize("command", ["validate", "train"])
def test_robot_without_capabilities_warns(cwd, capsys, command):
    data = paper_data()
    data["robots"][1]["capabilities"] = []
    (cwd / "fleet.yaml").write_text(yaml.safe_dump(data), encoding="utf-8")
    args = ["validate", "fleet.yaml"] if command == "validate" else [
        "train", "fleet.yaml", "-o", "fleet.npz"]
    code, out, err = run(capsys, *args)
    assert code == 0
    assert error_line(err) == ("socm: warning: fleet.yaml: robots[1]: robot 'Robot #2' has no "
                               "capabilities and can never fully do a task")
    if command == "validate":
        assert "Robot #2 (0)" in out
    else:
        assert "trained 'paper' -> fleet.npz" in out
        assert listing(cwd) == ["fleet.npz", "fleet.yaml"]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ScenarioWarning)
            assert SOCM.load("fleet.npz").scenario_.robots[1].capabilities == {}


# -- bad model files ------------------------------------------------------------------
def _write_npz_without_socm(path: Path) -> None:
    np.savez(path, a=np.arange(3), b=np.ones(2))


def _write_object_npz(path: Path) -> None:
    np.savez(path, a=np.array([{"x": 1}, None], dtype=object), allow_pickle=True)


def _write_socm_with_object_member(path: Path, model: Path) -> None:
    with np.load(model) as z:
        members = dict(z)
    members["scenario"] = np.array([members["scenario"].item()], dtype=object)
    np.savez(path, **members, allow_pickle=True)


def _write_incomplete(path: Path, model: Path) -> None:
    with np.load(model) as z:
        np.savez(path, format=z["format"], weights=z["weights"])


def _write_other_version(path: Path, model: Path) -> None:
    with np.load(model) as z:
        members = dict(z)
    members["version"] = np.array(7)
    np.savez(path, **members)


BAD_MODELS = [
    ("nonexistent", lambda p, m: None, "no such model file"),
    ("random-bytes", lambda p, m: p.write_bytes(np.random.default_rng(0).bytes(2000)),
     "not a socm model file (not an .npz archive)"),
    ("truncated", lambda p, m: p.write_bytes(m.read_bytes()[:len(m.read_bytes()) // 2]),
     "not a readable socm model file (File is not a zip file)"),
    ("text", lambda p, m: p.write_text("not a model\njust text\n"),
     "not a socm model file (not an .npz archive)"),
    ("empty", lambda p, m: p.write_bytes(b""), "not a socm model file (not an .npz archive)"),
    ("npz-without-socm", lambda p, m: _write_npz_without_socm(p),
     "not a socm model file (it has no socm 'format' member)"),
    ("object-array", lambda p, m: _write_object_npz(p),
     "not a socm model file (it has no socm 'format' member)"),
    ("socm-with-object-member", _write_socm_with_object_member,
     "not a readable socm model file (scenario holds Python objects, which socm never "
     "unpickles)"),
    ("missing-members", _write_incomplete,
     "damaged socm model file (missing version, qe_history, params, scenario)"),
    ("other-version", _write_other_version,
     "model file version 7 is not supported by this socm (reads version 1); retrain with "
     "'socm train'"),
]


@pytest.mark.parametrize(("write", "message"), [c[1:] for c in BAD_MODELS],
                         ids=[c[0] for c in BAD_MODELS])
def test_bad_model_file(cwd, capsys, model_file, write, message):
    write(cwd / "bad.npz", model_file)
    before = listing(cwd)
    code, out, err = run(capsys, "allocate", "bad.npz", "--task", "Door", "--json")
    assert code == 2
    line = error_line(err)
    assert line.startswith(f"socm: error: bad.npz: {message}")
    assert out == ""
    # `show` fails the same way, and writes no figure.
    code, out, err = run(capsys, "show", "bad.npz", "-o", "fig.png")
    assert code == 2
    assert error_line(err) == line
    assert listing(cwd) == before


def test_model_path_is_a_directory(cwd, capsys):
    (cwd / "dir.npz").mkdir()
    code, _, err = run(capsys, "allocate", "dir.npz", "--task", "Door")
    assert code == 2
    assert error_line(err).startswith("socm: error: dir.npz: not a readable socm model file (")


# -- option errors --------------------------------------------------------------------
TRAIN = ["train", "paper", "-o", "out.npz"]
OPTION_ERRORS = [
    ("unknown-option", [*TRAIN, "--sed", "1"], "socm train: error: No such option: --sed",
     "--seed"),
    ("missing-argument", ["train"], "socm train: error: Missing argument 'scenario'.", None),
    ("missing-model", ["allocate"], "socm allocate: error: Missing argument 'MODEL'.", None),
    ("missing-output", ["train", "paper"],
     "socm train: error: Missing option '-o' / '--output'.", None),
    ("missing-option-value", ["train", "paper", "-o"],
     "socm: error: Option '-o' requires an argument.", None),
    ("iterations-0", [*TRAIN, "--iterations", "0"],
     "socm train: error: Invalid value for '--iterations': ", "1"),
    ("iterations-text", [*TRAIN, "--iterations", "many"],
     "socm train: error: Invalid value for '--iterations': ", "integer"),
    ("sigma0-1", [*TRAIN, "--sigma0", "1"],
     "socm train: error: Invalid value for '--sigma0': must be a number > 1, got 1.0",
     None),
    ("sigma0-0.5", [*TRAIN, "--sigma0", "0.5"],
     "socm train: error: Invalid value for '--sigma0': must be a number > 1, got 0.5",
     None),
    ("sigma0-inf", [*TRAIN, "--sigma0", "inf"],
     "socm train: error: Invalid value for '--sigma0': must be a finite number, got inf", None),
    ("sigma0-nan", [*TRAIN, "--sigma0", "nan"],
     "socm train: error: Invalid value for '--sigma0': must be a finite number, got nan", None),
    ("eta0-0", [*TRAIN, "--eta0", "0"],
     "socm train: error: Invalid value for '--eta0': must be a number in (0, 1], got 0.0",
     None),
    ("eta0-nan", [*TRAIN, "--eta0", "nan"],
     "socm train: error: Invalid value for '--eta0': must be a finite number, got nan", None),
    ("iterations-huge", [*TRAIN, "--iterations", "99999999999999999999"],
     "socm train: error: Invalid value for '--iterations': ", "100000000"),
    ("lattice-huge", [*TRAIN, "--rows", "100000", "--cols", "100000"],
     "socm train: error: Invalid value for '--rows': ", "1000"),
    ("ensemble-huge", [*TRAIN, "--ensemble", "100000000"],
     "socm train: error: Invalid value for '--ensemble': ", "10000"),
    ("jobs-without-ensemble", [*TRAIN, "--jobs", "4"],
     "socm: error: --bootstrap, --keep, --scheduler and --jobs go with --ensemble K", None),
    ("eta0-1.5", [*TRAIN, "--eta0", "1.5"], "socm train: error: Invalid value for '--eta0': ",
     "1"),
    ("seed-negative", [*TRAIN, "--seed", "-1"],
     "socm train: error: Invalid value for '--seed': ", "0"),
    ("rows-without-cols", [*TRAIN, "--rows", "4"],
     "socm: error: give both --rows and --cols, or neither", None),
    ("cols-without-rows", [*TRAIN, "--cols", "4"],
     "socm: error: give both --rows and --cols, or neither", None),
    ("domains-foo", [*TRAIN, "--domains", "foo"],
     "socm train: error: Invalid value for '--domains': ", "'foo'"),
    ("output-not-npz", ["train", "paper", "-o", "model.txt"],
     "socm train: error: Invalid value for '-o' / '--output': model files end in .npz, got "
     "'model.txt'", None),
    ("output-missing-directory", ["train", "paper", "-o", "nodir/m.npz"],
     "socm: error: nodir/m.npz: directory 'nodir' does not exist", None),
    ("show-not-png", ["show", "MODEL", "-o", "fig.jpg"],
     "socm show: error: Invalid value for '-o' / '--output': the figure is written as PNG; "
     "use a .png name, got 'fig.jpg'", None),
    ("show-missing-directory", ["show", "MODEL", "-o", "nodir/fig.png"],
     "socm: error: nodir/fig.png: directory 'nodir' does not exist", None),
    ("unknown-command", ["frobnicate"], "socm: error: No such command 'frobnicate'.", None),
    ("extra-argument", ["allocate", "MODEL", "--task", "Door", "extra"],
     "socm allocate: error: Got unexpected extra argument(s) (extra)", None),
    ("show-method-without-query", ["show", "MODEL", "-o", "fig.png", "--method", "domain"],
     "socm: error: --method goes with a query (--task, --symbol, --requires or --cue)", None),
    ("max-team-without-coalition", ["allocate", "MODEL", "--task", "Door", "--max-team", "2"],
     "socm: error: --max-team goes with --policy coalition", None),
    ("max-team-with-refuse", ["allocate", "MODEL", "--task", "Door", "--policy", "refuse",
                              "--max-team", "2"],
     "socm: error: --max-team goes with --policy coalition", None),
    ("reproduce-negative-seeds", ["reproduce", "--seeds", "-1"],
     "socm reproduce: error: Invalid value for '--seeds': ", "0"),
]
QUERY_ERRORS = [
    ("no-query", [], "socm: error: give exactly one of --task, --symbol, --requires or --cue"),
    ("two-queries", ["--task", "Door", "--symbol", "Door"],
     "socm: error: give exactly one of --task, --symbol, --requires or --cue"),
    ("three-queries", ["--task", "Door", "--symbol", "Door", "--requires", "Fast"],
     "socm: error: give exactly one of --task, --symbol, --requires or --cue"),
    ("unknown-task", ["--task", "door"],
     "socm: error: --task: unknown task 'door' (did you mean 'Door'?); known tasks: "
     + ", ".join(TASK_IDS)),
    ("unknown-symbol", ["--symbol", "Stair"],
     "socm: error: --symbol: unknown task 'Stair' (did you mean 'Stairs'?); known tasks: "
     + ", ".join(TASK_IDS)),
    ("unknown-feature", ["--requires", "fast,Aquatic"],
     "socm: error: --requires: unknown feature 'fast' (did you mean 'Fast'?); known features: "
     + ", ".join(load_scenario("paper").feature_names)),
    ("empty-item", ["--requires", "Fast,,Aquatic"],
     "socm: error: --requires: 'Fast,,Aquatic' has an empty feature name (separate features "
     "with commas)"),
    ("empty-requires", ["--requires", ""],
     "socm: error: --requires: '' has an empty feature name (separate features with commas)"),
    ("twice", ["--requires", "Fast,Aquatic,Fast=0.5"],
     "socm: error: --requires: 'Fast' is given twice"),
    ("weight-text", ["--requires", "Fast=abc"],
     "socm: error: --requires: weight of 'Fast' must be a number in (0, 1], got 'abc'"),
    ("weight-2", ["--requires", "Fast=2"],
     "socm: error: --requires: weight of 'Fast' must be in (0, 1], got 2.0"),
    ("weight-0", ["--requires", "Fast=0,Aquatic"],
     "socm: error: --requires: weight of 'Fast' must be in (0, 1], got 0.0"),
    ("weight-nan", ["--requires", "Fast=nan"],
     "socm: error: --requires: weight of 'Fast' must be in (0, 1], got nan"),
    ("emoji-code-is-not-rendered", ["--task", ":fire:"],
     "socm: error: --task: unknown task ':fire:'; known tasks: " + ", ".join(TASK_IDS)),
]


@pytest.mark.parametrize(("args", "start", "contains"), [c[1:] for c in OPTION_ERRORS],
                         ids=[c[0] for c in OPTION_ERRORS])
def test_option_error(cwd, capsys, model_file, args, start, contains):
    args = [str(model_file) if a == "MODEL" else a for a in args]
    code, out, err = run(capsys, *args)
    assert code == 2
    line = error_line(err)
    if contains is None:
        assert line == start
    else:
        assert line.startswith(start)
        assert contains in line[len(start):]
    assert out == ""
    assert listing(cwd) == []


# `show` without a query draws the map alone, so "no-query" is an error for allocate only.
QUERY_CASES = [pytest.param(command, query, message, id=f"{command}-{case}")
               for command in ("allocate", "show") for case, query, message in QUERY_ERRORS
               if query or command == "allocate"]


@pytest.mark.parametrize(("command", "query", "message"), QUERY_CASES)
def test_query_error(cwd, capsys, model_file, command, query, message):
    extra = ["--json"] if command == "allocate" else ["-o", "fig.png"]
    code, out, err = run(capsys, command, str(model_file), *query, *extra)
    assert code == 2
    assert error_line(err) == message
    assert out == ""
    assert listing(cwd) == []


@pytest.mark.parametrize("command", ["train", "show"])
def test_output_is_a_directory(cwd, capsys, model_file, command):
    name = "out.npz" if command == "train" else "out.png"
    (cwd / name).mkdir()
    args = ["train", "paper", "-o", name] if command == "train" else [
        "show", str(model_file), "-o", name]
    code, out, err = run(capsys, *args)
    assert code == 2
    assert error_line(err) == f"socm: error: {name}: is a directory"
    assert listing(cwd) == [name]
    assert listing(cwd / name) == []


def test_internal_error_is_one_line_and_exit_1(cwd, capsys, monkeypatch):
    def boom(*args, **kwargs):
        raise RuntimeError("boom")

    monkeypatch.setattr("socm.cli.scenarios.load_scenario", boom)
    code, out, err = run(capsys, "validate", "paper")
    assert code == 1
    assert error_line(err) == ("socm: internal error: RuntimeError: boom (set SOCM_DEBUG=1 "
                               "for the traceback)")
    assert out == ""


# -- reproduce ------------------------------------------------------------------------
PAPER_FIGURES = [w.file for w in FIGURES.reproduce]


@pytest.fixture(scope="module")
def reproduction(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("repro") / "out"
    assert main(["reproduce", "--out", str(out), "--seeds", "5"]) == 0
    return out


def _without_seconds(report: dict) -> dict:
    report = json.loads(json.dumps(report))
    del report["train_seconds"]
    for test in report["tests"]:
        del test["allocation_seconds"]
    return report


@pytest.mark.slow
def test_reproduce_writes_figures_and_reports(reproduction):
    assert listing(reproduction) == sorted([*PAPER_FIGURES, "report.md", "report.json"])
    assert len(PAPER_FIGURES) == 8
    assert sorted(name.split("_")[0] for name in PAPER_FIGURES) == [
        "fig2a", "fig2b", "fig3", "fig4", "fig5", "fig6", "fig7", "fig8"]
    for name in PAPER_FIGURES:
        assert (reproduction / name).read_bytes()[:8] == PNG
    # The staging directory beside it is gone.
    assert listing(reproduction.parent) == ["out"]


@pytest.mark.slow
def test_reproduce_report_json(reproduction, paper):
    report = json.loads((reproduction / "report.json").read_text(encoding="utf-8"))
    for key in ("seed", "lattice", "iterations", "train_seconds", "final_qe", "tests",
                "seeds", "stability"):
        assert key in report
    assert report["seed"] == 0
    assert report["lattice"] == [8, 8]
    assert report["iterations"] == 2000
    assert isinstance(report["train_seconds"], float) and report["train_seconds"] > 0
    assert report["final_qe"] == float(paper.map_.qe_history_[-1])
    assert report["paper"] == {"lattice": [8, 8], "iterations": 2000, "train_seconds": 21.204,
                               "allocation_seconds": 0.009}
    tests = {t["name"]: t for t in report["tests"]}
    assert [t["name"] for t in report["tests"]] == ["learned", "symbol_only", "novel"]
    for t in report["tests"]:
        for key in ("query", "robot", "bmu", "nearest_task", "allocation_seconds"):
            assert key in t
        assert t["allocation_seconds"] > 0
    assert tests["learned"]["query"] == {"task": "Door"}
    assert tests["symbol_only"]["query"] == {"symbol": "Stairs"}
    assert tests["novel"]["query"] == {"requires": ["Fast", "Battery >3h", "Aquatic"]}
    assert tests["learned"]["robot"] == "Robot #2"
    assert tests["novel"]["robot"] == "Robot #3"
    assert tests["learned"]["nearest_task"] == "Door"
    assert tests["learned"]["bmu"] == list(paper.allocate(task="Door").bmu)
    assert report["seeds"] == 5
    assert sorted(report["stability"]) == ["associative", "task", "unit"]
    # The associative method gives the paper's robot for all three tests on every map.
    assert {name: counts["robot"] for name, counts in report["stability"]["associative"].items()
            } == {"learned": {"Robot #2": 5}, "symbol_only": {"Robot #2": 5},
                  "novel": {"Robot #3": 5}}
    for mode in ("unit", "task", "associative"):
        per_test = report["stability"][mode]
        assert sorted(per_test) == ["learned", "novel", "symbol_only"]
        for counts in per_test.values():
            assert sum(counts["robot"].values()) == 5
            assert sum(counts["nearest_task"].values()) == 5
            assert set(counts["robot"]) <= set(ROBOTS)
            assert set(counts["nearest_task"]) <= set(TASK_IDS)


@pytest.mark.slow
def test_reproduce_report_markdown(reproduction):
    md = (reproduction / "report.md").read_text(encoding="utf-8")
    assert md.startswith("# Reproduction of the SOCM task-allocation paper\n")
    assert "21.204" in md
    assert "0.009" in md
    assert "## Stability over 5 seeds (0 .. 4)" in md


@pytest.mark.slow
def test_reproduce_is_deterministic(cwd, capsys, reproduction):
    code, out, err = run(capsys, "reproduce", "--out", "again", "--seeds", "5")
    assert (code, err) == (0, "")
    assert "wrote 10 files to again/" in out
    assert listing(cwd) == ["again"]
    first = json.loads((reproduction / "report.json").read_text(encoding="utf-8"))
    second = json.loads((cwd / "again" / "report.json").read_text(encoding="utf-8"))
    assert _without_seconds(first) == _without_seconds(second)
    for name in PAPER_FIGURES:
        assert (cwd / "again" / name).read_bytes() == (reproduction / name).read_bytes(), name


def test_reproduce_into_a_file_fails(cwd, capsys):
    (cwd / "taken").write_text("keep me", encoding="utf-8")
    code, out, err = run(capsys, "reproduce", "--out", "taken", "--seeds", "0")
    assert code == 2
    assert error_line(err) == "socm: error: taken: exists and is not a directory"
    assert out == ""
    assert listing(cwd) == ["taken"]
    assert (cwd / "taken").read_text(encoding="utf-8") == "keep me"


# -- the real console script ----------------------------------------------------------
# PYTHONPATH=src means this checkout's src in the child too, whichever directory it
# runs in (resolved on import, before any test changes directory)
_PYTHONPATH = os.pathsep.join(os.path.abspath(p) if p else p
                              for p in os.environ.get("PYTHONPATH", "").split(os.pathsep))


def _socm(cwd: Path, *args: str) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k != "SOCM_DEBUG"}
    if _PYTHONPATH:
        env["PYTHONPATH"] = _PYTHONPATH
    return subprocess.run([sys.executable, "-m", "socm", *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=120, check=False)


@pytest.mark.slow
def test_console_script_success(cwd, model_file):
    proc = _socm(cwd, "allocate", str(model_file), "--task", "Door", "--json")
    assert proc.returncode == 0
    assert proc.stderr == ""
    assert json.loads(proc.stdout)["robot"] == "Robot #2"


def test_console_script_version(cwd):
    proc = _socm(cwd, "--version")
    assert (proc.returncode, proc.stderr) == (0, "")
    assert proc.stdout.strip() == f"socm {socm.__version__}"


def test_console_script_bad_scenario(cwd):
    data = paper_data()
    data["tasks"][3]["requires"][1] = "Camra"
    (cwd / "unk.yaml").write_text(yaml.safe_dump(data), encoding="utf-8")
    proc = _socm(cwd, "train", "unk.yaml", "-o", "out.npz")
    assert proc.returncode == 2
    assert proc.stdout == ""
    assert "Traceback" not in proc.stderr
    assert proc.stderr.count("\n") == 1 and proc.stderr.endswith("\n")
    assert proc.stderr == f"socm: error: unk.yaml: {UNKNOWN}\n"
    assert listing(cwd) == ["unk.yaml"]


@pytest.mark.slow
def test_console_script_bad_model_and_option(cwd):
    (cwd / "junk.npz").write_text("junk\n", encoding="utf-8")
    for args in (["allocate", "junk.npz", "--task", "Door"], ["train", "paper", "--sed", "1"]):
        proc = _socm(cwd, *args)
        assert proc.returncode == 2
        assert proc.stdout == ""
        assert "Traceback" not in proc.stderr
        assert proc.stderr.count("\n") == 1 and proc.stderr.endswith("\n")
        assert proc.stderr.startswith("socm: error: junk.npz: " if args[0] == "allocate"
                                      else "socm train: error: No such option: --sed")
    assert listing(cwd) == ["junk.npz"]
