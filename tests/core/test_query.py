"""The one Query type: the same parse, and the same refusals, from Python, files and the CLI."""

from __future__ import annotations

import dataclasses
import json
import unicodedata

import numpy as np
import pytest
from cli_helpers import error_line, run

from socm import InputError, Query
from socm.io.tasks import validate_tasks


@pytest.fixture(scope="module")
def model(paper):
    return paper  # the shared paper model (conftest.py), by the name used here


def test_the_kinds_and_their_forms():
    assert Query.of(task="Door") == Query("task", "Door") == Query.parse("Door")
    assert Query.parse({"symbol": "Stairs"}) == Query("symbol", "Stairs")
    q = Query.of(requires={"Fast": 0.5, "Aquatic": 1})
    assert q == Query("requires", (("Fast", 0.5), ("Aquatic", 1.0)))
    assert q.weights == {"Fast": 0.5, "Aquatic": 1.0} and q.task_id is None
    assert q.to_dict() == {"requires": {"Fast": 0.5, "Aquatic": 1.0}}
    assert Query.parse(q.to_dict()) == q and Query.parse(q) is q
    assert Query.from_text("requires", "Fast=0.5, Aquatic") == q
    assert Query.of(cue=["Fast"]).label() == "cue:Fast"
    assert [Query.parse(x).label() for x in ("Door", {"symbol": "Door"}, {"requires": ["A", "B"]})
            ] == ["Door", "symbol:Door", "A+B"]
    with pytest.raises(dataclasses.FrozenInstanceError):
        q.kind = "task"
    assert hash(q) == hash(Query.parse(q.to_dict()))


def test_a_string_for_a_list_is_one_feature_never_letters(model):
    assert Query.of(requires="Arm").weights == {"Arm": 1.0}
    a = model.allocate(requires="Arm")
    assert a.given == {"Arm": 1.0}
    with pytest.raises(InputError, match=r"'Arm, Fast' is one string; give the features as a "
                                         r"list") as info:
        Query.of(requires="Arm, Fast")
    assert info.value.code == "wrong_type"


def test_numpy_scalars_and_arrays_are_accepted_as_weights_and_names():
    q = Query.of(requires={"A": np.float32(0.5), "B": np.int64(1), "C": np.float64(0.25)})
    assert q.weights == {"A": 0.5, "B": 1.0, "C": 0.25}
    assert all(type(w) is float for w in q.weights.values())
    assert Query.of(requires=np.array(["A", "B"])).weights == {"A": 1.0, "B": 1.0}


@pytest.mark.parametrize(("keywords", "code", "loc", "message"), [
    ({"requires": ["A", "B", "A"]}, "duplicate_feature", ("requires", 2),
     "feature 'A' is listed twice (items 0 and 2)"),
    ({"requires": {"A": True}}, "wrong_type", ("requires", "A"),
     "weight of 'A' must be a number in (0, 1], got True"),
    ({"requires": {"A": np.bool_(True)}}, "wrong_type", ("requires", "A"),
     "weight of 'A' must be a number in (0, 1], got np.True_"),
    ({"requires": {"A": 1.5}}, "out_of_range", ("requires", "A"),
     "weight of 'A' must be in (0, 1], got 1.5"),
    ({"requires": {"A": 1j}}, "wrong_type", ("requires", "A"),
     "weight of 'A' must be a number in (0, 1], got 1j"),
    ({"requires": []}, "empty", ("requires",), "must name at least one feature"),
    ({"requires": 5}, "wrong_type", ("requires",),
     "must be a list of feature names or a mapping feature -> weight (got 5)"),
    ({"requires": ["A", 5]}, "wrong_type", ("requires", 1), "a feature name must be a string, "
                                                             "got 5"),
    ({"task": 5}, "wrong_type", ("task",), "a task id must be a string, got 5"),
    ({"task": "Do\nor"}, "invalid_name", ("task",),
     "a task id 'Do\\nor' holds the control character U+000A"),
    ({"task": "x" * 201}, "invalid_name", ("task",),
     "a task id is 201 characters long; the limit is 200"),
    ({}, "invalid_query", (), "give exactly one of task, symbol, requires or cue"),
    ({"task": "Door", "symbol": "Door"}, "invalid_query", (),
     "give exactly one of task, symbol, requires or cue (got task, symbol)"),
])
def test_refusals_are_located_and_coded(keywords, code, loc, message):
    with pytest.raises(InputError) as info:
        Query.of(**keywords)
    assert (info.value.code, info.value.loc, info.value.message) == (code, loc, message)


def test_names_are_normalised_so_one_name_is_one_feature():
    composed, decomposed = "Caf\u00e9", unicodedata.normalize("NFD", "Caf\u00e9")
    assert composed != decomposed
    assert Query.of(requires=[decomposed]).weights == {composed: 1.0}
    with pytest.raises(InputError, match="listed twice") as info:
        Query.of(requires=[composed, decomposed])
    assert info.value.code == "duplicate_feature"


@pytest.mark.parametrize("char", ["\u200b", "\u200d", "\u202e", "\u2066", "\ufeff",
                                  "\u00ad", "\u061c", "\U000e0001", "\x1b", "\x7f"])
def test_invisible_bidirectional_and_control_characters_are_refused(char):
    """Unicode's format characters (Cf) and controls make two names look alike, or one
    read backwards: refused, the character named, wherever it stands."""
    for name in (f"Arm{char}", f"{char}Arm", f"A{char}rm"):
        with pytest.raises(InputError) as info:
            Query.of(requires=[name])
        assert info.value.code == "invalid_name" and info.value.loc == ("requires", 0)
        assert f"U+{ord(char):04X}" in info.value.message
        assert char not in info.value.message  # quoted escaped, never as itself
        with pytest.raises(InputError):
            Query.of(task=name)
    with pytest.raises(InputError, match="U\\+202E RIGHT-TO-LEFT OVERRIDE"):
        Query.of(task="Door\u202e")
    assert Query.of(task="Caf\u00e9 \u00e0 la carte").task_id == "Caf\u00e9 \u00e0 la carte"


def test_the_same_mistake_is_refused_the_same_way_everywhere(model, cwd, capsys):
    """A boolean weight and a feature given twice, from Python, a tasks file and the CLI."""
    for bad, code in (({"Arm": True}, "wrong_type"), (["Arm", "Arm"], "duplicate_feature")):
        with pytest.raises(InputError) as py:
            model.allocate(requires=bad)
        with pytest.raises(InputError) as file:
            validate_tasks({"tasks": [{"requires": bad}]}, model.scenario_, "t.yaml")
        assert py.value.code == file.value.code == code
        assert py.value.message == file.value.message
        assert file.value.loc == ("tasks", 0, *py.value.loc)
    model.save(cwd / "m.npz")
    (cwd / "t.json").write_text(json.dumps({"tasks": [{"requires": {"Arm": True}}]}))
    code, out, err = run(capsys, "dispatch", "m.npz", "t.json")
    assert (code, out) == (2, "")
    assert error_line(err) == ("socm: error: t.json: tasks[0].requires.Arm: weight of 'Arm' "
                               "must be a number in (0, 1], got True")
    code, _, err = run(capsys, "allocate", "m.npz", "--requires", "Arm,Arm")
    assert code == 2 and error_line(err) == "socm: error: --requires: 'Arm' is given twice"


def test_models_take_a_query_object(model):
    q = Query.of(requires=["Fast", "Battery >3h", "Aquatic"])
    assert model.allocate(q) == model.allocate(requires=["Fast", "Battery >3h", "Aquatic"])
    assert model.allocate({"symbol": "Stairs"}).query == Query("symbol", "Stairs")
    with pytest.raises(InputError, match="give a Query or keywords, not both"):
        model.allocate(q, task="Door")
    assert model.allocate(Query.of(cue=["Fast"])) == model.allocate(cue=["Fast"])
    with pytest.raises(InputError, match="task must be a list of task ids, got the string"):
        model.allocate_many(task="Door")
