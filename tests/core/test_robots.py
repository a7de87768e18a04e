"""Robots apart from tasks: a fitted model takes a new or changed fleet without retraining."""

from __future__ import annotations

import json

import numpy as np
import pytest
from cli_helpers import error_line, run
from numpy.testing import assert_array_equal

import socm
from socm.io.generate import generate_scenario

NOVEL = ["Fast", "Battery >3h", "Aquatic"]
FLEET = [{"name": "Scout", "capabilities": ["Camera", "Fast", "Aquatic"]},
         {"name": "Lifter", "capabilities": {"Arm": 1.0, "Land": 0.5, "Mobile": 1.0}}]


@pytest.fixture(scope="module")
def model(paper):
    return paper  # the shared paper model (conftest.py), by the name used here


def _fresh(model, robots):
    """A model built from scratch on the same weights with this fleet."""
    scenario = model.scenario_.model_copy(update={"robots": [socm.Robot.model_validate(r)
                                                             for r in robots]})
    return socm.SOCM.from_weights(scenario, model.map_.weights_, model.map_.qe_history_,
                                  model.get_params())


@pytest.mark.parametrize("domains", ["unit", "task"])
def test_a_new_fleet_gives_what_a_fresh_build_gives(domains):
    model = socm.SOCM(random_state=3, domains=domains).fit("paper")
    swapped = model.with_robots(FLEET)
    fresh = _fresh(model, FLEET)
    assert swapped.scenario_.robot_names == ["Scout", "Lifter"]
    assert_array_equal(swapped.domains_, fresh.domains_)
    assert_array_equal(swapped._robot_distances, fresh._robot_distances)
    for query in ({"task": "Door"}, {"symbol": "Stairs"}, {"requires": NOVEL}):
        assert swapped.allocate(**query) == fresh.allocate(**query)
    R = (np.random.default_rng(0).random((300, 13)) < 0.3).astype(float)
    R[R.sum(axis=1) == 0, 0] = 1.0
    assert_array_equal(swapped.rank_many(requires=R), fresh.rank_many(requires=R))
    # The map is shared, not retrained or copied; the first model keeps its fleet.
    assert swapped.map_ is model.map_
    assert_array_equal(swapped.labels_, model.labels_)
    assert model.scenario_.robot_names == ["Robot #1", "Robot #2", "Robot #3"]
    assert set(swapped.domains_.tolist()) <= {0, 1}


def test_a_larger_generated_fleet_also_matches_a_fresh_build():
    scn = generate_scenario(40, 16, 6, seed=2)
    model = socm.SOCM(random_state=1).fit(scn)
    other = generate_scenario(40, 16, 9, seed=5).robots
    assert_array_equal(model.with_robots(other).domains_, _fresh(model, other).domains_)


def test_add_remove_and_update_robots(model):
    more = model.add_robot({"name": "Diver", "capabilities": NOVEL})
    assert more.scenario_.robot_names[-1] == "Diver"
    assert more.allocate(requires=NOVEL).robot == "Diver"
    assert more.allocate(requires=NOVEL).feasible
    fewer = more.remove_robot("Robot #3")
    assert fewer.scenario_.robot_names == ["Robot #1", "Robot #2", "Diver"]
    # A camera fails: the smaller capability set is seen at once.
    assert model.allocate(task="Door").robot == "Robot #2"
    broken = model.update_robot("Robot #2", ["Ultrasonic", "Mobile", "Land"])
    a = broken.allocate(task="Door")
    assert "Camera" not in broken.scenario_.robots[1].capabilities
    assert a.robot == "Robot #1"
    assert a.ranking[0]["coverage"] > [r for r in a.ranking if r["robot"] == "Robot #2"][0][
        "coverage"]
    assert model.allocate(task="Door").robot == "Robot #2"  # the original is unchanged


@pytest.mark.parametrize(("call", "code", "message"), [
    (lambda m: m.remove_robot("Robot #9"), "unknown_robot", "unknown robot 'Robot #9'"),
    (lambda m: m.update_robot("robot #2", ["Arm"]), "unknown_robot",
     "unknown robot 'robot #2' (did you mean 'Robot #2'?)"),
    (lambda m: m.with_robots([]), "empty", "a fleet needs at least one robot"),
    (lambda m: m.with_robots([{"name": "A", "capabilities": ["Laser"]}]), "unknown_feature",
     "unknown feature 'Laser'"),
    (lambda m: m.with_robots([{"name": "A"}, {"name": "A"}]), "duplicate_name",
     "duplicate robot name 'A' (first at robots[0])"),
    (lambda m: m.add_robot({"name": "Robot #1"}), "duplicate_name",
     "duplicate robot name 'Robot #1' (first at robots[0])"),
    (lambda m: m.update_robot("Robot #1", {"Arm": 2}), "out_of_range",
     "weight of 'Arm' must be in (0, 1], got 2.0"),
    (lambda m: m.with_robots("Robot #1"), "wrong_type", "robots must be a list of robots"),
])
def test_bad_fleets_are_refused(model, call, code, message):
    with pytest.raises(socm.InputError) as info:
        call(model)
    assert info.value.code == code
    assert info.value.message.startswith(message)


def test_an_ensemble_changes_fleet_in_every_member():
    ens = socm.Ensemble(4, random_state=0).fit("paper")
    swapped = ens.with_robots(FLEET)
    assert all(m.scenario_.robot_names == ["Scout", "Lifter"] for m in swapped.members)
    assert swapped.allocate(requires=NOVEL).robot == "Scout"
    assert ens.allocate(requires=NOVEL).robot == "Robot #3"
    assert swapped.update_robot("Scout", ["Arm"]).allocate(requires=NOVEL).robot == "Lifter"
    assert swapped.remove_robot("Lifter").scenario_.robot_names == ["Scout"]


def test_the_model_file_keeps_the_fleet_it_was_last_given(model, tmp_path):
    model.with_robots(FLEET).save(tmp_path / "m.npz")
    loaded = socm.load_model(tmp_path / "m.npz")
    assert loaded.scenario_.robot_names == ["Scout", "Lifter"]
    assert_array_equal(loaded.domains_, model.with_robots(FLEET).domains_)


def test_allocate_against_another_fleet_file(model, cwd, capsys):
    model.save(cwd / "m.npz")
    (cwd / "fleet.yaml").write_text("robots:\n  - {name: Diver, capabilities: [Fast, Aquatic]}"
                                    "\n  - {name: Walker, capabilities: [Land, Arm]}\n")
    code, out, _ = run(capsys, "allocate", "m.npz", "--requires", "Fast,Aquatic", "--robots",
                       "fleet.yaml", "--json")
    assert code == 0
    assert json.loads(out)["robot"] == "Diver"
    (cwd / "bad.yaml").write_text("robots:\n  - {name: Diver, capabilities: [Fins]}\n")
    code, out, err = run(capsys, "allocate", "m.npz", "--task", "Door", "--robots", "bad.yaml")
    assert (code, out) == (2, "")
    assert error_line(err) == ("socm: error: bad.yaml: robots[0].capabilities[0]: unknown "
                               "feature 'Fins'")
    (cwd / "scn.yaml").write_text(model.scenario_.to_yaml())
    code, _, err = run(capsys, "dispatch", "m.npz", "scn.yaml", "--robots", "scn.yaml")
    assert code == 2
    assert error_line(err) == ("socm: error: scn.yaml: name: unknown field (a fleet file holds "
                               "only 'robots')")
