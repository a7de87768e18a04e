"""Policies for shortfalls (allocate, refuse, coalition), kWTA teams, and their CLI options.

Known answers are checked against the paper's Table II, written out here.
"""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
from cli_helpers import run

import socm
from socm.core import teams
from socm.core.teams import Team, smallest_team

# Tables I and II of the paper, for the tasks used here.
DOOR = ["Infrared", "Ultrasonic", "Camera", "Pan-tilt", "Arm", "Mobile", "Land"]
FIRE_D = ["Camera", "CO2 detector", "Battery >3h", "Land"]
PTR = ["Infrared", "Camera", "Pan-tilt", "Deploy O2", "Mobile", "Fast", "Battery >3h", "Land",
       "Small"]
TABLE_II = {
    "Robot #1": {"Infrared", "Camera", "Pan-tilt", "Battery >3h", "Land"},
    "Robot #2": {"Ultrasonic", "Camera", "Arm", "Mobile", "Land"},
    "Robot #3": {"Ultrasonic", "Deploy O2", "Fast", "Aquatic"},
}
ALLOCATION_KEYS = ["robot", "bmu", "nearest_task", "distance", "covered", "missing",
                   "feasible", "ranking", "method", "policy", "given", "recalled", "coverage",
                   "team", "uncovered", "nobody_has"]


def lacking(team: list[str], requires: list[str]) -> list[str]:
    """Required features no member has, by Table II."""
    have = set().union(*(TABLE_II[r] for r in team))
    return [f for f in requires if f not in have]


# -- refuse --------------------------------------------------------------------------
@pytest.mark.parametrize("method", ["associative", "domain"])
def test_refuse_sends_nobody_for_an_infeasible_task(paper, method):
    a = paper.allocate(task="Door", method=method, policy="refuse")
    assert (a.robot, a.team, a.policy) == (None, [], "refuse")
    assert a.uncovered == DOOR  # nobody is sent, so nothing is covered
    assert a.nobody_has == []  # ... although every feature is somebody's
    # The best-ranked robot is still reported, with what it lacks.
    assert a.ranking[0]["robot"] == "Robot #2"
    assert (a.feasible, a.missing) == (False, lacking(["Robot #2"], DOOR))
    assert a.missing == ["Infrared", "Pan-tilt"]
    d = a.to_dict()
    assert (d["robot"], d["team"]) == (None, [])
    assert json.loads(json.dumps(d)) == d


def test_refuse_sends_the_robot_for_a_feasible_task(paper):
    # Only Robot #3 is both Fast and Aquatic (Table II).
    for policy in ("allocate", "refuse", "coalition"):
        a = paper.allocate(requires=["Fast", "Aquatic"], policy=policy)
        assert (a.robot, a.team, a.uncovered, a.feasible) == ("Robot #3", ["Robot #3"], [],
                                                              True)
        assert a.policy == policy


def test_allocate_sends_the_best_robot_anyway(paper):
    a = paper.allocate(task="Door")
    assert (a.policy, a.robot, a.team) == ("allocate", "Robot #2", ["Robot #2"])
    assert a.uncovered == a.missing == ["Infrared", "Pan-tilt"]


# -- coalition -----------------------------------------------------------------------
@pytest.mark.parametrize("method", ["associative", "domain"])
def test_coalition_for_door(paper, method):
    a = paper.allocate(task="Door", method=method, policy="coalition")
    assert (a.robot, a.team, a.uncovered, a.nobody_has) == (
        "Robot #2", ["Robot #2", "Robot #1"], [], [])
    assert lacking(["Robot #2"], DOOR) == ["Infrared", "Pan-tilt"]
    assert lacking(["Robot #2", "Robot #1"], DOOR) == []  # together they cover Door
    assert a.missing == ["Infrared", "Pan-tilt"]  # the lead alone still lacks these
    assert a.feasible is False


def test_coalition_cannot_cover_a_feature_nobody_has(paper):
    # Fire detection needs a CO2 detector, which no robot has (Table II); Robot #1
    # has the rest, so it goes alone.
    assert lacking(list(TABLE_II), FIRE_D) == ["CO2 detector"]
    assert lacking(["Robot #1"], FIRE_D) == ["CO2 detector"]
    a = paper.allocate(task="Fire-D", policy="coalition")
    assert (a.robot, a.team) == ("Robot #1", ["Robot #1"])
    assert a.nobody_has == ["CO2 detector"]
    assert a.uncovered == ["CO2 detector"]
    # Person trapped in rubble needs all three robots, and Small, which nobody has.
    a = paper.allocate(task="PTR", policy="coalition")
    assert a.team == ["Robot #1", "Robot #2", "Robot #3"]
    assert lacking(a.team, PTR) == ["Small"]
    assert (a.uncovered, a.nobody_has) == (["Small"], ["Small"])
    # The nobody-has list is reported under every policy.
    for policy in ("allocate", "refuse"):
        assert paper.allocate(task="PTR", policy=policy).nobody_has == ["Small"]


def test_coalition_sends_nobody_when_no_robot_can_help(paper):
    # No robot is Small or has a CO2 detector (Table II).
    query = ["Small", "CO2 detector"]
    assert lacking(list(TABLE_II), query) == query
    a = paper.allocate(requires=query, policy="coalition")
    assert (a.robot, a.team, a.coverage) == (None, [], 0.0)
    assert a.uncovered == a.nobody_has == a.missing == query
    a = paper.allocate(requires=query)  # the paper's policy sends a robot anyway
    assert (a.team, a.uncovered, a.nobody_has) == ([a.robot], query, query)


def test_feature_lists_follow_the_query_order_under_every_policy(paper):
    # Scenario order is Camera, Deploy O2, Aquatic, Small; the query's is kept.
    query = ["Small", "Aquatic", "Camera", "Deploy O2"]
    a = paper.allocate(requires=query, policy="coalition", max_team=1)
    assert a.team == [a.robot]
    assert a.uncovered == lacking(a.team, query)
    assert a.nobody_has == ["Small"]
    a = paper.allocate(requires=query, policy="coalition")
    assert a.team == ["Robot #3", "Robot #1"]
    assert (a.uncovered, a.nobody_has) == (["Small"], ["Small"])
    a = paper.allocate(requires=query)
    assert a.robot == "Robot #3"  # Aquatic and Deploy O2: half of the query
    assert a.uncovered == a.missing == ["Small", "Camera"]


def test_coalition_of_one(paper):
    a = paper.allocate(task="Door", policy="coalition", max_team=1)
    assert (a.robot, a.team) == ("Robot #2", ["Robot #2"])
    assert a.uncovered == lacking(["Robot #2"], DOOR) == ["Infrared", "Pan-tilt"]
    # Two robots are not enough for PTR: Robot #1 (5 features), then Robot #3 (Deploy O2
    # and Fast) rather than Robot #2 (only Mobile is new).
    a = paper.allocate(task="PTR", policy="coalition", max_team=2)
    assert a.team == ["Robot #1", "Robot #3"]
    assert a.uncovered == lacking(a.team, PTR) == ["Mobile", "Small"]


def weighted_scenario() -> socm.Scenario:
    """T requires A and B lightly and C heavily; robot1 has A and B, robot2 has C."""
    return socm.Scenario.model_validate({
        "name": "weighted",
        "features": [{"name": f, "group": "sensor"} for f in "ABCD"],
        "tasks": [{"id": "T", "requires": {"A": 0.2, "B": 0.2, "C": 1.0}},
                  {"id": "U", "requires": ["D"]}],
        "robots": [{"name": "robot1", "capabilities": ["A", "B"]},
                   {"name": "robot2", "capabilities": ["C"]},
                   {"name": "robot3", "capabilities": ["D"]}],
    })


def test_coalition_of_one_weighs_the_requirements():
    # robot2 covers 1.0 / 1.4 of T, robot1 0.4 / 1.4: the team of one is robot2, as
    # the allocate policy sends, not robot1 for having more (lighter) features.
    m = socm.SOCM(random_state=0).fit(weighted_scenario())
    assert m.allocate(task="T").robot == "robot2"
    a = m.allocate(task="T", policy="coalition", max_team=1)
    assert (a.robot, a.team, a.uncovered) == ("robot2", ["robot2"], ["A", "B"])
    a = m.allocate(task="T", policy="coalition")
    assert (a.robot, a.team, a.uncovered) == ("robot2", ["robot2", "robot1"], [])


def test_max_team_must_be_a_positive_integer(paper):
    for bad in (0, -1, 1.5, "2"):
        with pytest.raises(socm.InputError, match="max_team: must be an integer >= 1"):
            paper.allocate(task="Door", policy="coalition", max_team=bad)
    with pytest.raises(socm.InputError, match="policy: must be one of allocate, refuse, "
                                              "coalition, got 'team'"):
        paper.allocate(task="Door", policy="team")
    with pytest.raises(socm.InputError, match="method: must be one of associative, domain"):
        paper.allocate(task="Door", method="nearest")


# -- smallest_team -------------------------------------------------------------------
def caps(*rows: str, features: int = 4) -> np.ndarray:
    """Capability rows from strings of feature digits: caps("01", "2")."""
    out = np.zeros((len(rows), features), dtype=bool)
    for r, row in enumerate(rows):
        out[r, [int(c) for c in row]] = True
    return out


def need(*features: int, n: int = 4) -> np.ndarray:
    out = np.zeros(n, dtype=bool)
    out[list(features)] = True
    return out


def test_smallest_team_prefers_the_best_ranked_pair():
    # Covering pairs of {0, 1, 2}: (0, 1), (0, 2) and (2, 3); no robot alone.
    capable = caps("01", "2", "02", "1")
    assert smallest_team(need(0, 1, 2), capable, [0, 1, 2, 3]) == Team((0, 1), (), ())
    assert smallest_team(need(0, 1, 2), capable, [3, 2, 0, 1]) == Team((3, 2), (), ())
    assert smallest_team(need(0, 1, 2), capable, [2, 1, 0, 3]) == Team((2, 0), (), ())
    # One robot that covers everything beats every pair.
    capable = caps("01", "2", "012")
    assert smallest_team(need(0, 1, 2), capable, [0, 1, 2]) == Team((2,), (), ())


def test_smallest_team_of_three():
    capable = caps("0", "1", "2", "0")
    assert smallest_team(need(0, 1, 2), capable, [0, 1, 2, 3]) == Team((0, 1, 2), (), ())
    assert smallest_team(need(0, 1, 2), capable, [3, 2, 1, 0]) == Team((3, 2, 1), (), ())
    # Two robots at most: the greedy best, in rank order, and what it lacks.
    assert smallest_team(need(0, 1, 2), capable, [3, 2, 1, 0], 2) == Team((3, 2), (1,), ())


def test_smallest_team_when_nobody_has_anything():
    capable = caps("0", "1")
    assert smallest_team(need(2, 3), capable, [0, 1]) == Team((), (2, 3), (2, 3))
    # Features nobody has are impossible; the rest is still covered.
    assert smallest_team(need(0, 1, 3), capable, [1, 0]) == Team((1, 0), (3,), (3,))


def test_smallest_team_greedy_fallback(monkeypatch):
    # {0..5}: robots 0 and 1 cover it together; robot 2 has the most features.
    capable = caps("012", "345", "0134", features=6)
    required = need(0, 1, 2, 3, 4, 5, n=6)
    assert smallest_team(required, capable, [0, 1, 2]) == Team((0, 1), (), ())
    monkeypatch.setattr(teams, "MAX_COMBINATIONS", 2)  # 3 teams of one are already too many
    # Greedy: robot 2 (4 new), then robot 0 (feature 2; tied with robot 1, better
    # ranked), then robot 1 (feature 5): it still covers, and lists the team in rank order.
    greedy = smallest_team(required, capable, [0, 1, 2])
    assert greedy == Team((0, 1, 2), (), ())
    assert greedy.complete
    assert smallest_team(required, capable, [2, 1, 0]) == Team((2, 1, 0), (), ())
    # Never more than max_size; it reports what the team lacks.
    assert smallest_team(required, capable, [0, 1, 2], 2) == Team((0, 2), (5,), ())
    # It stops as soon as everything is covered.
    assert smallest_team(need(0, 3, n=6), capable, [0, 1, 2]) == Team((2,), (), ())


def test_smallest_team_greedy_uses_weights(monkeypatch):
    monkeypatch.setattr(teams, "MAX_COMBINATIONS", 0)
    capable = caps("01", "2", features=3)
    # Unweighted, robot 0 covers more; with weights, robot 1's feature outweighs both.
    assert smallest_team(need(0, 1, 2, n=3), capable, [0, 1], 1) == Team((0,), (2,), ())
    assert smallest_team(np.array([0.2, 0.2, 1.0]), capable, [0, 1], 1) == Team((1,), (0, 1), ())


def test_smallest_team_rejects_max_size_0():
    with pytest.raises(ValueError, match="max_size must be >= 1, got 0"):
        smallest_team(need(0), caps("0"), [0], 0)


# -- the command line ----------------------------------------------------------------
def allocate_json(capsys, paper_file, *args: str) -> dict:
    code, out, err = run(capsys, "allocate", paper_file, *args, "--json")
    assert (code, err) == (0, "")
    obj = json.loads(out)
    assert list(obj) == ALLOCATION_KEYS
    return obj


def test_cli_defaults(capsys, paper_file, paper):
    obj = allocate_json(capsys, paper_file, "--task", "Door")
    assert (obj["method"], obj["policy"], obj["team"]) == ("associative", "allocate",
                                                            ["Robot #2"])
    assert obj == paper.allocate(task="Door").to_dict()


@pytest.mark.parametrize(("args", "kwargs"), [
    (["--method", "domain"], {"method": "domain"}),
    (["--policy", "refuse"], {"policy": "refuse"}),
    (["--policy", "coalition"], {"policy": "coalition"}),
    (["--policy", "coalition", "--max-team", "1"], {"policy": "coalition", "max_team": 1}),
    (["--method", "domain", "--policy", "coalition", "--max-team", "2"],
     {"method": "domain", "policy": "coalition", "max_team": 2}),
], ids=["domain", "refuse", "coalition", "coalition-1", "domain-coalition-2"])
@pytest.mark.parametrize("query", [["--task", "Door"], ["--symbol", "Stairs"],
                                   ["--requires", "Fast,Battery >3h=0.5,Aquatic"],
                                   ["--task", "PTR"]], ids=["task", "symbol", "requires", "PTR"])
def test_cli_options_reach_the_library(capsys, paper_file, paper, args, kwargs, query):
    obj = allocate_json(capsys, paper_file, *query, *args)
    kind, value = query[0][2:], query[1]
    if kind == "requires":
        value = {"Fast": 1.0, "Battery >3h": 0.5, "Aquatic": 1.0}
    assert obj == paper.allocate(**{kind: value}, **kwargs).to_dict()
    assert obj["method"] == kwargs.get("method", "associative")
    assert obj["policy"] == kwargs.get("policy", "allocate")


def test_cli_known_answers(capsys, paper_file):
    obj = allocate_json(capsys, paper_file, "--task", "Door", "--policy", "refuse")
    assert (obj["robot"], obj["team"], obj["uncovered"]) == (None, [], DOOR)
    obj = allocate_json(capsys, paper_file, "--task", "Door", "--policy", "coalition")
    assert (obj["robot"], obj["team"], obj["uncovered"]) == ("Robot #2",
                                                             ["Robot #2", "Robot #1"], [])
    obj = allocate_json(capsys, paper_file, "--task", "Door", "--policy", "coalition",
                        "--max-team", "1")
    assert (obj["team"], obj["uncovered"]) == (["Robot #2"], ["Infrared", "Pan-tilt"])
    obj = allocate_json(capsys, paper_file, "--requires", "Fast", "--method", "domain")
    assert obj["robot"] != "Robot #3"  # the paper's rule; only Robot #3 is Fast
    obj = allocate_json(capsys, paper_file, "--requires", "Fast")
    assert (obj["robot"], obj["coverage"]) == ("Robot #3", 1.0)


def row(out: str, key: str) -> str:
    """A table row's value, its wrapped lines joined."""
    lines = out.splitlines()
    start = [i for i, line in enumerate(lines) if re.match(rf"│ {re.escape(key)} +│", line)]
    assert len(start) == 1, (key, out)
    parts = []
    for line in lines[start[0]:]:
        cells = [c.strip() for c in line.strip("│").split("│")]
        if parts and (len(cells) != 2 or cells[0]):
            break
        parts.append(cells[1])
    return " ".join(parts)


def test_cli_table_shows_method_policy_team_and_requirements(capsys, paper_file, paper):
    code, out, err = run(capsys, "allocate", paper_file, "--task", "Door", "--policy",
                         "coalition")
    assert (code, err) == (0, "")
    assert out.startswith("allocation of task Door\n")
    assert row(out, "robot") == "Robot #2"
    assert row(out, "method") == "associative"
    assert row(out, "policy") == "coalition"
    assert row(out, "team") == "Robot #2, Robot #1"
    assert row(out, "uncovered") == "-"
    assert row(out, "missing") == "Infrared, Pan-tilt"
    assert row(out, "feasible") == "no: the robot lacks some requirements; the team covers them"
    assert row(out, "given") == ", ".join(DOOR)
    assert row(out, "recalled") == "-"
    assert "nobody has" not in out

    code, out, err = run(capsys, "allocate", paper_file, "--task", "Fire-D", "--policy",
                         "refuse", "--method", "domain")
    assert (code, err) == (0, "")
    assert row(out, "robot") == "nobody"
    assert row(out, "team") == "nobody"
    assert row(out, "method") == "domain"
    assert row(out, "policy") == "refuse"
    assert row(out, "uncovered") == ", ".join(FIRE_D)
    assert row(out, "nobody has") == "CO2 detector"

    code, out, err = run(capsys, "allocate", paper_file, "--symbol", "Stairs")
    assert (code, err) == (0, "")
    assert row(out, "given") == "-"
    assert row(out, "recalled") == "Infrared, Ultrasonic, Camera, Pan-tilt, Mobile, Land"

    code, out, err = run(capsys, "allocate", paper_file, "--requires",
                         "Fast,Battery >3h,Aquatic")
    assert (code, err) == (0, "")
    assert row(out, "given") == "Fast, Battery >3h, Aquatic"
    recalled = paper.allocate(requires=["Fast", "Battery >3h", "Aquatic"]).recalled
    assert recalled  # the map recalls what the drowning and floating tasks need
    assert row(out, "recalled") == ", ".join(f"{f}={w:.3g}" for f, w in recalled.items())


def test_show_takes_the_method(tmp_path, capsys, paper_file, monkeypatch):
    from socm import plots as plotting

    titles = []
    draw = plotting.domains_figure

    def spy(model, query_bmu=None, title=None, **kwargs):
        titles.append(title)
        return draw(model, query_bmu=query_bmu, title=title, **kwargs)

    monkeypatch.setattr(plotting, "domains_figure", spy)
    for method in ("domain", "associative"):
        code, out, err = run(capsys, "show", paper_file, "-o", tmp_path / "fig.png",
                             "--requires", "Fast", "--method", method)
        assert (code, err) == (0, "")
        assert out == f"wrote {tmp_path / 'fig.png'}\n"
    domain = socm.SOCM.load(paper_file).allocate(requires=["Fast"], method="domain").robot
    assert titles[0].endswith(f"in {domain}'s domain")
    assert titles[1].endswith(f"in {domain}'s domain" if domain == "Robot #3"
                              else f"in {domain}'s domain; associative choice: Robot #3")


BAD_OPTIONS = [
    ("method", ["--method", "nearest"],
     "socm allocate: error: Invalid value for '--method': ", "'nearest'"),
    ("policy", ["--policy", "team"],
     "socm allocate: error: Invalid value for '--policy': ", "'team'"),
    ("max-team-0", ["--max-team", "0"],
     "socm allocate: error: Invalid value for '--max-team': ", "1"),
    ("max-team-negative", ["--max-team", "-2"],
     "socm allocate: error: Invalid value for '--max-team': ", "1"),
    ("max-team-text", ["--max-team", "two"],
     "socm allocate: error: Invalid value for '--max-team': ", "integer"),
    ("max-team-missing", ["--max-team"],
     "socm: error: Option '--max-team' requires an argument.", ""),
]


@pytest.mark.parametrize(("args", "start", "contains"), [c[1:] for c in BAD_OPTIONS],
                         ids=[c[0] for c in BAD_OPTIONS])
def test_cli_bad_option_values(capsys, paper_file, args, start, contains):
    code, out, err = run(capsys, "allocate", paper_file, "--task", "Door", *args)
    assert (code, out) == (2, "")
    assert "Traceback" not in err
    line = err.strip()
    assert "\n" not in line
    assert line.startswith(start)
    assert contains in line[len(start):]


def test_show_bad_method(tmp_path, capsys, paper_file):
    code, out, err = run(capsys, "show", paper_file, "-o", tmp_path / "fig.png", "--task",
                         "Door", "--method", "nearest")
    assert (code, out) == (2, "")
    line = err.strip()
    assert "\n" not in line
    assert line.startswith("socm show: error: Invalid value for '--method': ")
    assert "'nearest'" in line
    assert not (tmp_path / "fig.png").exists()
