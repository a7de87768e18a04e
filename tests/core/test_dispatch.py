"""Tests of ``socm dispatch`` and :mod:`socm.dispatch`: a list of tasks to the robots,
one task per robot (ND-SR-ST-IA), greedily in order or optimally (Hungarian).

The expected answers are worked out by hand from the coverages: a robot's
coverage of a task is the share of the task's required weight it has.
"""

from __future__ import annotations

import dataclasses
import json
from fractions import Fraction
from pathlib import Path

import pytest
from cli_helpers import run
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import socm
from socm import SOCM, InputError, Scenario, ScenarioError, load_scenario
from socm.core.dispatch import Dispatch, dispatch
from socm.core.encoding import attribute_code, capability_matrix
from socm.io.generate import generate_scenario
from socm.io.tasks import load_tasks, validate_tasks

NOBODY = "no robot has any of its requirements"
WAITING_KEYS = ["task", "robot", "reason"]

# Three robots with disjoint capabilities. Coverages (rows: tasks, columns R1 R2 R3):
#   X [a, b, c]   2/3  1/3  0
#   Y [a]         1    0    0
#   Z [d]         0    0    1
#   W [e]         0    0    0     (nobody has e)
TRIO = {
    "name": "trio",
    "features": [{"name": f, "group": "descriptor"} for f in "abcde"],
    "tasks": [{"id": "X", "requires": ["a", "b", "c"]}, {"id": "Y", "requires": ["a"]},
              {"id": "Z", "requires": ["d"]}, {"id": "W", "requires": ["e"]}],
    "robots": [{"name": "R1", "capabilities": ["a", "b"]}, {"name": "R2", "capabilities": ["c"]},
               {"name": "R3", "capabilities": ["d"]}],
}
FBA = ["Fast", "Battery >3h", "Aquatic"]


def busy(robot: str, task: str) -> str:
    return f"every suitable robot is busy ({robot} with {task})"


@pytest.fixture(scope="module")
def trio() -> SOCM:
    return SOCM(random_state=0).fit(Scenario.model_validate(TRIO))


@pytest.fixture(scope="module")
def model_files(tmp_path_factory, trio, paper_file) -> dict[str, Path]:
    paths = {"trio": tmp_path_factory.mktemp("models") / "trio.npz", "paper": paper_file}
    trio.save(paths["trio"])
    return paths


# -- known answers ----------------------------------------------------------------------
def test_greedy_makes_a_task_wait_that_the_optimal_assignment_serves(trio):
    # Greedy: X takes its best robot R1 (2/3); Y can only use R1, so it waits for R1;
    # Z takes R3. Optimal: X to R2 (1/3) frees R1 for Y (1): 1/3 + 1 + 1 = 7/3 > 5/3.
    greedy = dispatch(trio, ["X", "Y", "Z"])
    assert greedy.assignments == [{"task": "X", "robot": "R1", "coverage": pytest.approx(2 / 3)},
                                  {"task": "Z", "robot": "R3", "coverage": 1.0}]
    assert greedy.waiting == [{"task": "Y", "robot": "R1", "reason": busy("R1", "X")}]
    assert greedy.total_coverage == pytest.approx(5 / 3)

    best = dispatch(trio, ["X", "Y", "Z"], optimal=True)
    assert best.assignments == [{"task": "X", "robot": "R2", "coverage": pytest.approx(1 / 3)},
                                {"task": "Y", "robot": "R1", "coverage": 1.0},
                                {"task": "Z", "robot": "R3", "coverage": 1.0}]
    assert best.waiting == []
    assert best.total_coverage == pytest.approx(7 / 3)


def test_the_order_of_the_tasks_matters_to_greedy_only(trio):
    # Y first takes R1; X then gets its next suitable robot, R2: the optimal assignment.
    greedy = dispatch(trio, ["Y", "X", "Z"])
    assert [(a["task"], a["robot"]) for a in greedy.assignments] == [
        ("Y", "R1"), ("X", "R2"), ("Z", "R3")]
    assert greedy.waiting == []
    assert greedy.total_coverage == pytest.approx(7 / 3)
    best = dispatch(trio, ["Y", "X", "Z"], optimal=True)
    assert best.to_dict() == greedy.to_dict()


@pytest.mark.parametrize("optimal", [False, True])
def test_a_task_nobody_covers_waits_with_robot_null(trio, optimal):
    result = dispatch(trio, ["W", {"requires": ["e"]}, {"requires": ["a", "e"]}],
                      optimal=optimal)
    # [a, e]: R1 has half of it, so R1 is suitable; W and [e]: nobody has e.
    assert result.assignments == [{"task": "a+e", "robot": "R1", "coverage": 0.5}]
    assert result.waiting == [{"task": "W", "robot": None, "reason": NOBODY},
                              {"task": "e", "robot": None, "reason": NOBODY}]
    assert result.total_coverage == 0.5


def test_more_tasks_than_robots(trio):
    # a, b and Y are R1's only (coverage 1 each), c is R2's, d R3's.
    tasks = [{"requires": ["a"]}, {"requires": ["b"]}, {"requires": ["c"]},
             {"requires": ["d"]}, "Y"]
    greedy = dispatch(trio, tasks)
    assert greedy.assignments == [{"task": "a", "robot": "R1", "coverage": 1.0},
                                  {"task": "c", "robot": "R2", "coverage": 1.0},
                                  {"task": "d", "robot": "R3", "coverage": 1.0}]
    assert greedy.waiting == [{"task": "b", "robot": "R1", "reason": busy("R1", "a")},
                              {"task": "Y", "robot": "R1", "reason": busy("R1", "a")}]
    assert greedy.total_coverage == 3.0
    # Optimal: the same total; which of a, b, Y gets R1 is a tie.
    best = dispatch(trio, tasks, optimal=True)
    assert best.total_coverage == 3.0
    assert sorted(a["robot"] for a in best.assignments) == ["R1", "R2", "R3"]
    assert {a["task"] for a in best.assignments} >= {"c", "d"}
    assert len(best.waiting) == 2
    assert all(w["robot"] == "R1" for w in best.waiting)
    r1_task = next(a["task"] for a in best.assignments if a["robot"] == "R1")
    assert [w["reason"] for w in best.waiting] == [busy("R1", r1_task)] * 2


def test_symbol_and_requires_items(trio):
    # symbol:X is judged on X's learned requirements [a, b, c]: R1 2/3, R2 1/3.
    # {c: 1, d: 0.5}: R2 has 1 of 1.5 (2/3), R3 0.5 of 1.5 (1/3).
    result = dispatch(trio, [{"symbol": "X"}, {"requires": {"c": 1.0, "d": 0.5}}])
    assert result.assignments == [
        {"task": "symbol:X", "robot": "R1", "coverage": pytest.approx(2 / 3)},
        {"task": "c+d", "robot": "R2", "coverage": pytest.approx(2 / 3)}]
    assert result.waiting == []
    assert result.total_coverage == pytest.approx(4 / 3)


def test_the_same_task_twice_takes_two_robots(trio):
    # The second X gets R1's runner-up R2 (1/3); a third has only R1 and R2, both busy.
    result = dispatch(trio, ["X", "X", "X"])
    assert [(a["task"], a["robot"]) for a in result.assignments] == [("X", "R1"),
                                                                      ("X#2", "R2")]
    assert result.waiting == [{"task": "X#3", "robot": "R1", "reason": busy("R1", "X")}]
    assert result.total_coverage == pytest.approx(1.0)


def test_paper_scenario(paper):
    # Coverages by Robot #1, #2, #3 (Tables I and II):
    #   Door   [Infrared, Ultrasonic, Camera, Pan-tilt, Arm, Mobile, Land]: 4/7, 5/7, 1/7
    #   Stairs [Infrared, Ultrasonic, Camera, Pan-tilt, Mobile, Land]:      4/6, 4/6, 1/6
    #   [Fast, Battery >3h, Aquatic]:                                       1/3, 0,   2/3
    # Door takes Robot #2. Stairs ties #1 and #2, and #2 is busy: #1. The requirements
    # take #3. Of the six full assignments this one (5/7 + 2/3 + 2/3 = 43/21) is the
    # largest (next: #1, #2, #3 with 4/7 + 2/3 + 2/3 = 40/21), so optimal agrees.
    tasks = ["Door", "Stairs", {"requires": FBA}]
    expected = [{"task": "Door", "robot": "Robot #2", "coverage": pytest.approx(5 / 7)},
                {"task": "Stairs", "robot": "Robot #1", "coverage": pytest.approx(2 / 3)},
                {"task": "Fast+Battery >3h+Aquatic", "robot": "Robot #3",
                 "coverage": pytest.approx(2 / 3)}]
    for optimal in (False, True):
        result = dispatch(paper, tasks, optimal=optimal)
        assert result.assignments == expected
        assert result.waiting == []
        assert result.total_coverage == pytest.approx(float(Fraction(43, 21)))


def test_paper_tasks_that_wait(paper):
    # A fourth task, Float [Ultrasonic, Deploy O2, Mobile, Fast, Battery >3h, Aquatic]:
    # Robot #1 1/6, #2 2/6, #3 4/6, all busy: it waits for #3, its best.
    result = dispatch(paper, ["Door", "Stairs", {"requires": FBA}, "Float"])
    assert result.waiting == [{"task": "Float", "robot": "Robot #3",
                               "reason": busy("Robot #3", "Fast+Battery >3h+Aquatic")}]
    # Optimal: Float (4/6) and the requirements (2/3) compete for #3 at equal coverage,
    # so the total is 43/21 either way.
    best = dispatch(paper, ["Door", "Stairs", {"requires": FBA}, "Float"], optimal=True)
    assert best.total_coverage == pytest.approx(float(Fraction(43, 21)))
    assert [w["robot"] for w in best.waiting] == ["Robot #3"]


@pytest.mark.parametrize("method", ["associative", "domain"])
def test_greedy_follows_the_models_ranking(paper, method):
    scn = paper.scenario_
    tasks = ["Door", "Fire-D", "PU", "PD", "Stairs", "R-S"]
    result = dispatch(paper, tasks, method=method)
    rank = paper.rank_many(task=tasks, method=method)
    C = capability_matrix(scn)
    free = set(range(len(scn.robots)))
    assigned, waiting = [], []
    for i, t in enumerate(tasks):
        covers = attribute_code(scn, scn.tasks[scn.task_ids.index(t)].requires) @ C.T > 0
        suitable = [int(j) for j in rank[i] if covers[j]]
        choice = next((j for j in suitable if j in free), None)
        if choice is None:
            waiting.append((t, scn.robots[suitable[0]].name))
        else:
            free.discard(choice)
            assigned.append((t, scn.robots[choice].name))
    # Fire-D [Camera, CO2 detector, Battery >3h, Land]: Robot #3 has none of it.
    assert covers_fire_d(scn) == [True, True, False]
    assert [(a["task"], a["robot"]) for a in result.assignments] == assigned
    assert [(w["task"], w["robot"]) for w in result.waiting] == waiting
    assert len(assigned) == 3


def covers_fire_d(scn) -> list[bool]:
    row = attribute_code(scn, scn.tasks[scn.task_ids.index("Fire-D")].requires)
    return (row @ capability_matrix(scn).T > 0).tolist()


def test_dispatch_result_and_export(trio):
    result = dispatch(trio, [])
    assert result == Dispatch([], [], 0.0)
    assert result.to_dict() == {"assignments": [], "waiting": [], "total_coverage": 0.0}
    assert socm.Dispatch is Dispatch
    result = dispatch(trio, ["X"])
    with pytest.raises(dataclasses.FrozenInstanceError):
        result.total_coverage = 2.0
    assert list(result.to_dict()) == ["assignments", "waiting", "total_coverage"]


@pytest.mark.parametrize(("queries", "message"), [
    ([{"task": "Q"}], "queries[0].task: unknown task 'Q'; known tasks: X, Y, Z, W"),
    (["X", {"symbol": "Yy"}], "queries[1].symbol: unknown task 'Yy' (did you mean 'Y'?)"),
    ([{"requires": ["a", "zz"]}], "queries[0].requires[1]: unknown feature 'zz'"),
    ([{"task": "X", "symbol": "X"}], "queries[0]: has both task and symbol: give only one"),
    ([{"needs": ["a"]}], "queries[0].needs: unknown field (expected task or symbol or "
                         "requires or cue)"),
    ([3], "queries[0]: must be a task id, {symbol: ID}, {requires: [features]} or "
          "{cue: [features]} (got 3)"),
])
def test_bad_queries_in_the_library(trio, queries, message):
    with pytest.raises(InputError) as info:
        dispatch(trio, queries)
    assert str(info.value).startswith(message)


def test_bad_method_in_the_library(trio):
    with pytest.raises(InputError, match="method: must be one of associative, domain, got 'x'"):
        dispatch(trio, ["X"], method="x")


# -- tasks files ------------------------------------------------------------------------
def test_load_tasks_yaml_and_json(tmp_path):
    text = 'tasks:\n  - Door\n  - {symbol: Stairs}\n  - {requires: [Fast, "Battery >3h"]}\n' \
           "  - {requires: {Arm: 0.5, Fast: 1}}\n  - {task: PU}\n"
    (tmp_path / "t.yaml").write_text(text, encoding="utf-8")
    expected = [socm.Query.parse(q) for q in (
        {"task": "Door"}, {"symbol": "Stairs"}, {"requires": {"Fast": 1.0, "Battery >3h": 1.0}},
        {"requires": {"Arm": 0.5, "Fast": 1.0}}, {"task": "PU"})]
    assert load_tasks(tmp_path / "t.yaml", "paper") == expected
    assert [q.to_dict() for q in expected][2] == {"requires": {"Fast": 1.0, "Battery >3h": 1.0}}
    data = {"tasks": ["Door", {"symbol": "Stairs"}, {"requires": ["Fast", "Battery >3h"]},
                      {"requires": {"Arm": 0.5, "Fast": 1.0}}, {"task": "PU"}]}
    (tmp_path / "t.json").write_text(json.dumps(data), encoding="utf-8")
    assert load_tasks(str(tmp_path / "t.json"), load_scenario("paper")) == expected


TASKS = "; known tasks: Door, PU, PD, Fire-D, Stairs, R-S, PTR, PTW, Float, Fire-ex"
FEATURES = ("; known features: Infrared, Ultrasonic, Camera, CO2 detector, Pan-tilt, Arm, "
            "Deploy O2, Mobile, Fast, Battery >3h, Land, Aquatic, Small")
BAD_TASKS = [
    ("empty list", "tasks: []\n", "tasks: must list at least one task"),
    ("both symbol and requires", "tasks:\n  - Door\n  - {symbol: Door, requires: [Arm]}\n",
     "tasks[1]: has both symbol and requires: give only one"),
    ("unknown task id", "tasks:\n  - Door\n  - Stairs\n  - Stair\n",
     f"tasks[2]: unknown task 'Stair' (did you mean 'Stairs'?){TASKS}"),
    ("unknown symbol", "tasks:\n  - {symbol: door}\n",
     f"tasks[0].symbol: unknown task 'door' (did you mean 'Door'?){TASKS}"),
    ("unknown feature", "tasks:\n  - Door\n  - PU\n  - {requires: [Fast, Aquatc]}\n",
     f"tasks[2].requires[1]: unknown feature 'Aquatc' (did you mean 'Aquatic'?){FEATURES}"),
    ("unknown feature in a mapping", "tasks:\n  - {requires: {Fast: 0.5, camera: 1}}\n",
     f"tasks[0].requires[1]: unknown feature 'camera' (did you mean 'Camera'?){FEATURES}"),
    ("weight above 1", "tasks:\n  - {requires: {Fast: 1.5}}\n",
     "tasks[0].requires.Fast: weight of 'Fast' must be in (0, 1], got 1.5"),
    ("weight 0", "tasks:\n  - {requires: {Fast: 0}}\n",
     "tasks[0].requires.Fast: weight of 'Fast' must be in (0, 1], got 0.0"),
    ("empty requires", "tasks:\n  - {requires: []}\n",
     "tasks[0].requires: must name at least one feature"),
    ("null requires", "tasks:\n  - {requires: null}\n",
     "tasks[0].requires: must be a list of feature names or a mapping feature -> weight"),
    ("requires a comma string", "tasks:\n  - {requires: 'Fast, Arm'}\n",
     "tasks[0].requires: 'Fast, Arm' is one string; give the features as a list, e.g. "
     "['A', 'B']"),
    ("feature listed twice", "tasks:\n  - {requires: [Fast, Arm, Fast]}\n",
     "tasks[0].requires[2]: feature 'Fast' is listed twice (items 0 and 2)"),
    ("number in requires", "tasks:\n  - {requires: [Fast, 3]}\n",
     "tasks[0].requires[1]: a feature name must be a string, got 3"),
    ("number item", "tasks:\n  - Door\n  - 7\n",
     "tasks[1]: must be a task id, {symbol: ID}, {requires: [features]} or {cue: [features]} "
     "(got 7)"),
    ("empty mapping item", "tasks:\n  - {}\n",
     "tasks[0]: an empty mapping; a query is a task id, {symbol: ID}, {requires: [features]} "
     "or {cue: [features]}"),
    ("misspelled item field", "tasks:\n  - {sybmol: Door}\n",
     "tasks[0].sybmol: unknown field (did you mean 'symbol'?)"),
    ("misspelled top-level field", "task:\n  - Door\n",
     "task: unknown field (did you mean 'tasks'?)"),
    ("other top-level field", "jobs:\n  - Door\n", "jobs: unknown field (expected tasks)"),
    ("repeated tasks", "tasks: [Door]\ntasks: [Stairs]\n",
     "line 2, column 1: malformed YAML: duplicate key 'tasks' (first on line 1)"),
    ("missing tasks", "{}\n", "tasks: missing required field"),
    ("tasks not a list", "tasks: Door\n", "tasks: must be a list of tasks"),
    ("top-level list", "- Door\n",
     "the top level must be a mapping with a list under 'tasks'; got a list (put it under "
     "'tasks:')"),
    ("empty file", "", "the top level must be a mapping with a list under 'tasks'; got an "
                       "empty file"),
]


@pytest.mark.parametrize(("text", "message"), [c[1:] for c in BAD_TASKS],
                         ids=[c[0] for c in BAD_TASKS])
def test_bad_tasks_file_is_one_line_and_exit_2(cwd, capsys, model_files, text, message):
    (cwd / "jobs.yaml").write_text(text, encoding="utf-8")
    code, out, err = run(capsys, "dispatch", str(model_files["paper"]), "jobs.yaml")
    assert (code, out) == (2, "")
    assert err == f"socm: error: jobs.yaml: {message}\n"


@pytest.mark.parametrize(("name", "text", "message"), [
    ("jobs.txt", "tasks: [Door]\n", "jobs.txt: unsupported file type '.txt': use .yaml, .yml "
                                    "or .json"),
    ("paper.yml", None, "paper.yml: no such file"),  # no built-in scenario hint for tasks
    ("jobs.json", '{"tasks": [}', "jobs.json: line 1, column 12: malformed JSON: "
                                  "Expecting value"),
    ("jobs.json", '{"tasks": [{"requires": ["Fast", "Aquatc"]}]}',
     "jobs.json: tasks[0].requires[1]: unknown feature 'Aquatc' (did you mean 'Aquatic'?)"
     + FEATURES),
])
def test_bad_tasks_file_reading(cwd, capsys, model_files, name, text, message):
    if text is not None:
        (cwd / name).write_text(text, encoding="utf-8")
    code, out, err = run(capsys, "dispatch", str(model_files["paper"]), name)
    assert (code, out) == (2, "")
    assert err == f"socm: error: {message}\n"


def test_malformed_yaml_tasks_file(cwd, capsys, model_files):
    (cwd / "jobs.yaml").write_text("tasks:\n  - {symbol: Door\n", encoding="utf-8")
    code, out, err = run(capsys, "dispatch", str(model_files["paper"]), "jobs.yaml")
    assert (code, out) == (2, "")
    assert err.startswith("socm: error: jobs.yaml: line 3, column 1: malformed YAML: ")
    assert err.count("\n") == 1


def test_validate_tasks_names_the_source():
    with pytest.raises(ScenarioError) as info:
        validate_tasks({"tasks": ["Dor"]}, "paper", "mine.yaml")
    exc = info.value
    assert (exc.source, exc.loc) == ("mine.yaml", ("tasks", 0))
    assert exc.message == "unknown task 'Dor' (did you mean 'Door'?)" + TASKS
    assert exc.code == "unknown_task"


# -- command line -----------------------------------------------------------------------
def test_cli_json(cwd, capsys, model_files):
    (cwd / "jobs.yaml").write_text("tasks:\n  - X\n  - Y\n  - Z\n  - W\n", encoding="utf-8")
    code, out, err = run(capsys, "dispatch", str(model_files["trio"]), "jobs.yaml", "--json")
    assert (code, err) == (0, "")
    obj = json.loads(out)  # the whole of stdout is one object
    assert list(obj) == ["assignments", "waiting", "total_coverage"]
    assert obj["assignments"] == [{"task": "X", "robot": "R1", "coverage": pytest.approx(2 / 3)},
                                  {"task": "Z", "robot": "R3", "coverage": 1.0}]
    assert obj["waiting"] == [{"task": "Y", "robot": "R1", "reason": busy("R1", "X")},
                              {"task": "W", "robot": None, "reason": NOBODY}]
    assert all(list(w) == WAITING_KEYS for w in obj["waiting"])
    assert obj["total_coverage"] == pytest.approx(5 / 3)
    assert '"robot": null' in out

    code, out, err = run(capsys, "dispatch", str(model_files["trio"]), "jobs.yaml", "--json",
                         "--optimal", "--method", "domain")
    assert (code, err) == (0, "")
    obj = json.loads(out)
    assert [(a["task"], a["robot"]) for a in obj["assignments"]] == [
        ("X", "R2"), ("Y", "R1"), ("Z", "R3")]
    assert obj["waiting"] == [{"task": "W", "robot": None, "reason": NOBODY}]
    assert obj["total_coverage"] == pytest.approx(7 / 3)


def test_cli_table(cwd, capsys, model_files):
    (cwd / "jobs.yaml").write_text("tasks: [X, Y, Z, W]\n", encoding="utf-8")
    code, out, err = run(capsys, "dispatch", str(model_files["trio"]), "jobs.yaml")
    assert (code, err) == (0, "")
    assert "dispatch of jobs.yaml: 2 assigned, 2 waiting (in order, associative ranking)" in out
    lines = [" ".join(line.replace("│", " ").split()) for line in out.splitlines()]
    assert "X R1 0.667" in lines
    assert "Z R3 1.000" in lines
    assert "total 1.667" in lines
    assert "Y R1 every suitable robot is busy (R1 with X)" in lines
    assert f"W - {NOBODY}" in lines


def test_cli_bad_method(cwd, capsys, model_files):
    (cwd / "jobs.yaml").write_text("tasks: [X]\n", encoding="utf-8")
    code, out, err = run(capsys, "dispatch", str(model_files["trio"]), "jobs.yaml",
                         "--method", "nearest")
    assert (code, out) == (2, "")
    assert err.startswith("socm dispatch: error: Invalid value for '--method'")
    assert err.count("\n") == 1


# -- properties -------------------------------------------------------------------------
@st.composite
def scenarios_and_tasks(draw):
    scn = generate_scenario(draw(st.integers(1, 6)), draw(st.integers(2, 6)),
                            draw(st.integers(1, 4)), density=draw(st.sampled_from([0.2, 0.5])),
                            weighted=draw(st.booleans()), seed=draw(st.integers(0, 10_000)))
    ids, names = scn.task_ids, scn.feature_names
    item = st.one_of(
        st.sampled_from(ids),
        st.builds(lambda t: {"symbol": t}, st.sampled_from(ids)),
        st.builds(lambda fs: {"requires": fs},
                  st.lists(st.sampled_from(names), min_size=1, max_size=3, unique=True)))
    return scn, draw(st.lists(item, min_size=1, max_size=8))


_fitted: dict[str, SOCM] = {}  # hypothesis draws the same scenario often


def _fit(scn: Scenario) -> SOCM:
    key = scn.to_json()
    if key not in _fitted:
        _fitted[key] = SOCM(iterations=100, random_state=0).fit(scn)
    return _fitted[key]


@settings(deadline=None, max_examples=40, suppress_health_check=[HealthCheck.too_slow])
@given(scenarios_and_tasks(), st.sampled_from(["associative", "domain"]))
def test_optimal_total_is_at_least_greedy_total(case, method):
    scn, tasks = case
    model = _fit(scn)
    greedy = dispatch(model, tasks, method=method)
    best = dispatch(model, tasks, optimal=True, method=method)
    assert best.total_coverage >= greedy.total_coverage - 1e-9
    for result in (greedy, best):
        # Every task once, in order; a robot at most once; only covering robots.
        assert len(result.assignments) + len(result.waiting) == len(tasks)
        robots = [a["robot"] for a in result.assignments]
        assert len(robots) == len(set(robots)) <= len(scn.robots)
        assert all(a["coverage"] > 0 for a in result.assignments)
        assert result.total_coverage == pytest.approx(sum(a["coverage"] for a in
                                                          result.assignments))
        # A task that waits for a robot waits because that robot is busy.
        assert {w["robot"] for w in result.waiting} - {None} <= set(robots)
        assert all((w["robot"] is None) == (w["reason"] == NOBODY) for w in result.waiting)


def test_coverages_match_the_capability_weights(trio):
    # Weighted requirements: {a: 0.5, c: 1} on R1 (has a): 0.5 / 1.5; on R2 (has c):
    # 1 / 1.5. R2 is best; with R2 taken, R1 serves the second copy.
    result = dispatch(trio, [{"requires": {"a": 0.5, "c": 1.0}}] * 2)
    assert result.assignments == [
        {"task": "a+c", "robot": "R2", "coverage": pytest.approx(2 / 3)},
        {"task": "a+c#2", "robot": "R1", "coverage": pytest.approx(1 / 3)}]
    assert result.total_coverage == pytest.approx(1.0)


def test_repeated_tasks_are_told_apart(paper):
    d = dispatch(paper, ["Door", "Door", {"symbol": "Door"}, "Door"])
    labels = [a["task"] for a in d.assignments] + [w["task"] for w in d.waiting]
    assert sorted(labels) == ["Door", "Door#2", "Door#3", "symbol:Door"]
