"""The associative method: stated requirements first, recalled ones break ties.

Known answers come from hand-built scenarios and from the paper's Table II,
written out here independently of the scenario file; batch queries are
checked against looping :meth:`SOCM.allocate`.
"""

from __future__ import annotations

import itertools
import json
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from numpy.testing import assert_allclose, assert_array_equal

import socm
from socm.cli import main
from socm.core._kernels.keys import associative_keys, associative_top, row_table
from socm.core.allocation import DECIMALS, RECALL_FLOOR, demand_of, rank_associative
from socm.core.contextual import neighbourhood_recall
from socm.core.encoding import requirement_matrix
from socm.io.generate import generate_scenario, random_requirements

FEATURES = ["Infrared", "Ultrasonic", "Camera", "CO2 detector", "Pan-tilt", "Arm", "Deploy O2",
            "Mobile", "Fast", "Battery >3h", "Land", "Aquatic", "Small"]
# Table II of the paper.
TABLE_II = {
    "Robot #1": {"Infrared", "Camera", "Pan-tilt", "Battery >3h", "Land"},
    "Robot #2": {"Ultrasonic", "Camera", "Arm", "Mobile", "Land"},
    "Robot #3": {"Ultrasonic", "Deploy O2", "Fast", "Aquatic"},
}
ROBOTS = list(TABLE_II)


def scenario(features: str, tasks: dict, robots: dict) -> socm.Scenario:
    """A hand-built scenario: one-letter features, tasks and robots as dicts."""
    return socm.Scenario.model_validate({
        "name": "hand-built",
        "features": [{"name": f, "group": "sensor"} for f in features],
        "tasks": [{"id": k, "requires": v} for k, v in tasks.items()],
        "robots": [{"name": k, "capabilities": v} for k, v in robots.items()],
    })


def oracle(requires: dict[str, float]) -> dict[str, float]:
    """Weighted coverage of each paper robot, from Table II: sum of the weights of
    the required features it has over the sum of all the weights."""
    total = sum(requires.values())
    return {robot: sum(w for f, w in requires.items() if f in caps) / total
            for robot, caps in TABLE_II.items()}


def flat(model, bmu) -> int:
    return bmu[0] * model.lattice_shape[1] + bmu[1]


# -- stated requirements decide ------------------------------------------------------
def paper_queries():
    """Every query of one to three of the paper's features, unweighted and weighted."""
    rng = np.random.default_rng(7)
    for k in (1, 2, 3):
        for combo in itertools.combinations(FEATURES, k):
            yield dict.fromkeys(combo, 1.0)
            yield {f: float(w) for f, w in zip(combo, rng.integers(1, 11, k) / 10, strict=True)}


@pytest.mark.slow
def test_associative_gives_the_best_covering_robot_where_domain_does_not(paper):
    disagree = []
    n = 0
    for requires in paper_queries():
        cov = oracle(requires)
        best = max(cov.values())
        a = paper.allocate(requires=requires)
        assert a.method == "associative"
        assert cov[a.robot] == pytest.approx(best, abs=1e-12), requires
        assert a.coverage == pytest.approx(best, abs=1e-12)
        assert {r["robot"]: r["coverage"] for r in a.ranking} == pytest.approx(cov, abs=1e-12)
        d = paper.allocate(requires=requires, method="domain")
        assert d.method == "domain"
        if cov[d.robot] < best - 1e-12:
            disagree.append((requires, d.robot))
        n += 1
    assert n == 2 * (13 + 78 + 286)
    assert disagree  # the paper's rule does not always send the best-covering robot
    # Only Robot #3 is Fast (Table II); the domain rule sends a robot that is not.
    fast = paper.allocate(requires=["Fast"], method="domain")
    assert fast.robot != "Robot #3"
    assert (fast.covered, fast.missing, fast.coverage) == ([], ["Fast"], 0.0)
    a = paper.allocate(requires=["Fast"])
    assert (a.robot, a.covered, a.missing, a.coverage) == ("Robot #3", ["Fast"], [], 1.0)


def tie_scenario() -> socm.Scenario:
    """R0, R1 and R2 all have A; only R1 has B, which task T0 pairs with A; only R2 has G."""
    return scenario("ABCDEFG", {"T0": ["A", "B"], "T1": ["C", "D"]},
                    {"R0": ["A"], "R1": ["A", "B", "C", "D", "E", "F"], "R2": ["A", "G"]})


def test_recalled_requirement_breaks_a_tie_on_the_stated_ones():
    m = socm.SOCM(random_state=0).fit(tie_scenario())
    a = m.allocate(requires=["A"])
    assert a.nearest_task == "T0"
    assert a.given == {"A": 1.0}
    assert a.requirements == {"A": 1.0}
    # The map recalls what the neighbourhood requires beyond A, each feature
    # weighted by its share there: B from T0 most, C and D from T1.
    share = neighbourhood_recall(m.map_.weights_, 2)[flat(m, a.bmu)]
    assert share[1] > 0.5 > share[2] == share[3] >= RECALL_FLOOR
    assert share[4:].max() < 1e-12  # nothing requires E, F or G
    assert a.recalled == {f: pytest.approx(share[i], abs=1e-12)
                          for i, f in enumerate("ABCD") if i}
    # All three cover the stated A; R1 alone has the recalled B and wins, although
    # R0 is nearer on the map (and owns the BMU's domain).
    assert [(r["robot"], r["coverage"]) for r in a.ranking] == [
        ("R1", 1.0), ("R0", 1.0), ("R2", 1.0)]
    assert a.ranking[0]["distance"] > a.ranking[1]["distance"]
    assert (a.robot, a.covered, a.missing, a.feasible) == ("R1", ["A"], [], True)
    assert m.allocate(requires=["A"], method="domain").robot == "R0"


def test_recalled_requirement_only_breaks_ties():
    m = socm.SOCM(random_state=0).fit(tie_scenario())
    a = m.allocate(requires=["A", "G"])
    assert a.given == {"A": 1.0, "G": 1.0}
    assert list(a.recalled) == ["B", "C", "D"]
    # R2 covers both stated features and wins without the recalled ones; among R1
    # and R0 (half each), the recalled B, C and D put R1 first although R0 is nearer.
    assert [(r["robot"], r["coverage"]) for r in a.ranking] == [
        ("R2", 1.0), ("R1", 0.5), ("R0", 0.5)]
    assert a.ranking[1]["distance"] > a.ranking[2]["distance"]
    assert (a.robot, a.covered, a.missing, a.coverage) == ("R2", ["A", "G"], [], 1.0)
    d = m.allocate(requires=["A", "G"], method="domain")
    assert (d.robot, d.coverage, d.recalled) == ("R0", 0.5, {})


def test_symbol_only_query_recalls_the_learned_requirements(paper):
    for task in paper.scenario_.tasks:
        learned = dict.fromkeys(task.requires, 1.0)
        for method in ("associative", "domain"):
            a = paper.allocate(symbol=task.id, method=method)
            assert a.given == {}
            assert a.recalled == learned
            assert a.requirements == learned
        # With nothing stated, the associative method judges on the learned ones.
        a = paper.allocate(symbol=task.id)
        cov = oracle(learned)
        assert cov[a.robot] == pytest.approx(max(cov.values()), abs=1e-12), task.id
        assert a.coverage == pytest.approx(max(cov.values()), abs=1e-12)
    # Weighted learned requirements are recalled with their weights.
    m = socm.SOCM(random_state=0).fit(weighted_scenario())
    a = m.allocate(symbol="T")
    assert (a.given, a.recalled) == ({}, {"A": 0.2, "B": 0.2, "C": 1.0})
    assert (a.robot, a.coverage) == ("robot2", pytest.approx(5 / 7))


def test_task_query_states_its_requirements(paper):
    a = paper.allocate(task="Door")
    assert a.given == dict.fromkeys(
        ["Infrared", "Ultrasonic", "Camera", "Pan-tilt", "Arm", "Mobile", "Land"], 1.0)
    assert a.requirements == a.given
    assert (a.robot, a.coverage) == ("Robot #2", pytest.approx(5 / 7))  # Table II: 5 of 7


def test_a_long_list_of_known_names_is_cut_short():
    m = socm.SOCM(random_state=0, iterations=50).fit(generate_scenario(50, 30, 3, seed=1))
    with pytest.raises(socm.InputError) as info:
        m.allocate(task="nope")
    assert str(info.value).endswith(", ".join(m.scenario_.task_ids[:20]) + " ... (30 more)")
    with pytest.raises(socm.InputError) as info:
        m.allocate(requires=["nope"])
    assert str(info.value).endswith(" ... (10 more)")


def test_task_query_recalls_nothing_and_agrees_with_its_symbol(paper):
    for task in paper.scenario_.task_ids:
        a, b = paper.allocate(task=task), paper.allocate(symbol=task)
        assert a.recalled == {}
        assert b.given == {} and b.recalled == a.given
        assert [r["robot"] for r in a.ranking] == [r["robot"] for r in b.ranking], task


def test_the_paper_tests_hold_on_every_map():
    novel = ["Fast", "Battery >3h", "Aquatic"]
    for seed in range(20):
        m = socm.SOCM(random_state=seed).fit("paper")
        answers = (m.allocate(task="Door").robot, m.allocate(symbol="Stairs").robot,
                   m.allocate(requires=novel).robot)
        assert answers == ("Robot #2", "Robot #2", "Robot #3"), seed


def demand_scenario() -> socm.Scenario:
    """R0 and R1 both have A and one feature more: R0's B is needed by two other
    tasks, R1's D by none."""
    return scenario("ABCD", {"T0": ["A"], "T1": ["B"], "T2": ["B", "C"]},
                    {"R0": ["A", "B"], "R1": ["A", "D"], "R2": ["C"]})


def test_spare_capability_in_demand_breaks_a_tie_between_equal_fits():
    scn = demand_scenario()
    assert_allclose(demand_of(requirement_matrix(scn)), [1 / 3, 2 / 3, 1 / 3, 0.0])
    for seed in range(5):
        m = socm.SOCM(random_state=seed).fit(scn)
        for query in ({"task": "T0"}, {"symbol": "T0"}):
            a = m.allocate(**query)
            # Both cover A and have one feature to spare; R1's is wanted by no task,
            # so R1 goes and R0 stays free for T1 and T2, whatever the map distance.
            assert [r["robot"] for r in a.ranking[:2]] == ["R1", "R0"], (seed, query)
            assert m.allocate_many(**{k: [v] for k, v in query.items()}).robot.tolist() == [1]


def keys(*rows) -> np.ndarray:
    """One query's associative keys, a row of five per robot."""
    return np.array([rows], dtype=float)


def test_rank_associative_applies_its_keys_in_order():
    # Each key decides only where the ones before it tie; full ties keep robot order.
    assert rank_associative(keys([-0.5, 0, 0, 0, 0], [-1, 0, 0, 0, 0], [-1, -1, 0, 0, 0])
                            ).tolist() == [[2, 1, 0]]
    assert rank_associative(keys([-1, -1, 2, 0, 0], [-1, -1, 1, 0.5, 0.2],
                                 [-1, -1, 1, 0.25, 0.1])).tolist() == [[2, 1, 0]]
    assert rank_associative(keys([0, 0, 0, 0, 0.3], [0, 0, 0, 0, 0.2], [0, 0, 0, 0, 0.2])
                            ).tolist() == [[1, 2, 0]]


def test_associative_keys_on_a_hand_made_query():
    # Features A B C D; the query states A (weight 1) and B (0.5) and recalls C at 0.4.
    C = np.array([[1.0, 0, 1, 1], [1, 1, 0, 0], [0, 1, 1, 0]])
    S = np.array([[1.0, 0.5, 0, 0]])
    recall = np.array([[0.9, 0.9, 0.4, 0.005]])  # D's share is under the floor
    demand = np.array([0.5, 0.5, 0.25, 0.75])
    dist = np.array([[0.3, 0.2, 0.1], [9.0, 9.0, 0.0]])
    # No learned task has exactly these requirements; one that had would recall
    # nothing (row 1 of a table of zeros) and rank by its own BMU's distances (unit 1).
    none = (*row_table(np.zeros((0, 4)), np.ones(4)), np.array([1]), 0)
    k = associative_keys(S, np.array([0]), recall, np.array([0]), dist, C, demand,
                         RECALL_FLOOR, DECIMALS, none)
    # Weights are amounts: B is needed at 0.5, so a robot with B at 1 has 0.5 of it to
    # spare (0.25 at B's demand of 0.5).
    assert_allclose(k[0], [[-2 / 3, -1, 1, 0.75, 0.3],   # has A, C and the spare D
                           [-1, 0, 0.5, 0.25, 0.2],      # has A and B, not C
                           [-1 / 3, -1, 0.5, 0.25, 0.1]], atol=1e-15)
    assert rank_associative(k).tolist() == [[1, 0, 2]]
    top = associative_top(S, np.array([0]), recall, np.array([0]), dist, C, demand,
                          RECALL_FLOOR, DECIMALS, none)
    assert top.tolist() == [1]
    whole = (*row_table(S.copy(), np.ones(4)), np.array([1]), 1)
    zeros = np.vstack([recall, np.zeros((1, 4))])
    k = associative_keys(S, np.array([0]), zeros, np.array([0]), dist, C, demand,
                         RECALL_FLOOR, DECIMALS, whole)
    assert_allclose(k[0][:, [1, 4]], [[0, 9.0], [0, 9.0], [0, 0.0]])  # no recall; unit 1
    assert rank_associative(k).tolist() == [[1, 0, 2]]


def test_one_query_and_a_batch_agree_on_a_rounding_boundary():
    # Two robots with the same spare capability, written as one weight and as two
    # that sum to it: equal to 12 decimals, so the map distance decides, in both paths.
    x, y = 0.15652392941, 0.2883498581265
    scn = scenario("ABCD", {"T": ["A"], "U": ["B", "C", "D"]},
                   {"P": {"A": 1.0, "B": x, "C": y}, "Q": {"A": 1.0, "D": x + y}})
    for seed in range(5):
        m = socm.SOCM(random_state=seed).fit(scn)
        for query in ({"task": "T"}, {"symbol": "T"}):
            one = m.allocate(**query).robot
            many = m.allocate_many(**{k: [v] for k, v in query.items()}).robot
            ranked = m.rank_many(**{k: [v] for k, v in query.items()})
            assert [one] == [scn.robots[r].name for r in many] == [
                scn.robots[r].name for r in ranked[:, 0]], (seed, query)


# -- batch queries -------------------------------------------------------------------
@pytest.fixture(scope="module")
def generated():
    scn = generate_scenario(40, 12, 6, density=0.35, weighted=True, seed=3)
    return socm.SOCM(random_state=0, iterations=500).fit(scn)


@pytest.mark.parametrize("method", ["associative", "domain"])
@pytest.mark.parametrize("which", ["paper", "generated"])
def test_allocate_many_equals_looping_allocate(request, which, method):
    model = request.getfixturevalue(which)
    scn = model.scenario_
    names, robots = scn.feature_names, scn.robot_names
    n_features = len(names)
    # Binary rows tie often on coverage; weighted rows rarely do.
    rows = np.vstack([random_requirements(150, n_features, density=0.3, seed=11),
                      random_requirements(150, n_features, density=0.3, weighted=True,
                                          seed=12)])
    batch = model.allocate_many(requires=rows, method=method)
    ranks = model.rank_many(requires=rows, method=method)
    assert ranks.shape == (300, len(robots))
    assert_array_equal(ranks[:, 0], batch.robot)
    for i, row in enumerate(rows):
        a = model.allocate(requires={names[j]: float(row[j]) for j in np.flatnonzero(row)},
                           method=method)
        assert robots[int(batch.robot[i])] == a.robot, i
        assert int(batch.bmu[i]) == flat(model, a.bmu)
        assert [robots[int(r)] for r in ranks[i]] == [r["robot"] for r in a.ranking]
    for kind in ("task", "symbol"):
        ids = scn.task_ids
        batch = model.allocate_many(**{kind: ids}, method=method)
        ranks = model.rank_many(**{kind: ids}, method=method)
        assert_array_equal(ranks[:, 0], batch.robot)
        looped = [model.allocate(**{kind: t}, method=method) for t in ids]
        assert [robots[int(r)] for r in batch.robot] == [a.robot for a in looped]
        assert batch.bmu.tolist() == [flat(model, a.bmu) for a in looped]


@settings(max_examples=60, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(arrays(np.float64, (20, 12), elements=st.floats(0, 1)))
def test_the_batch_choice_is_the_first_of_the_full_ranking(generated, rows):
    # Full-precision weights: no two paths may round a key differently.
    rows[rows.sum(axis=1) == 0, 0] = 1.0
    top = generated.allocate_many(requires=rows).robot
    assert_array_equal(top, generated.rank_many(requires=rows)[:, 0])


def test_batch_associative_gives_best_coverage_on_generated(generated):
    scn = generated.scenario_
    C = np.array([[r.capabilities.get(f, 0.0) for f in scn.feature_names] for r in scn.robots])
    rows = random_requirements(200, len(scn.features), weighted=True, seed=5)
    robot = generated.allocate_many(requires=rows).robot
    cov = np.minimum(rows[:, None, :], C[None]).sum(axis=2) / rows.sum(axis=1, keepdims=True)
    assert_allclose(cov[np.arange(200), robot], cov.max(axis=1), atol=1e-12)


# -- the neighbourhood's recall ------------------------------------------------------
def test_neighbourhood_recall_on_a_1x2_lattice():
    # One task and two features: unit 0 remembers the task with feature 0, unit 1
    # the task with feature 1, unit 1 more faintly.
    weights = np.array([[[0.6, 0.6, 0.0], [0.2, 0.0, 0.2]]])
    g = math.exp(-1 / 2)  # Gaussian of radius 1 at distance 1
    expected = [[0.6 / (0.6 + 0.2 * g), 0.2 * g / (0.6 + 0.2 * g)],
                [0.6 * g / (0.6 * g + 0.2), 0.2 / (0.6 * g + 0.2)]]
    assert_allclose(neighbourhood_recall(weights, 1, radius=1.0), expected, rtol=1e-12)
    # A small radius: each unit remembers only itself.
    assert_allclose(neighbourhood_recall(weights, 1, radius=0.1), [[1.0, 0.0], [0.0, 1.0]],
                    atol=1e-15)


def test_neighbourhood_recall_clips_and_handles_an_empty_symbol_part():
    # Unit 1 holds no symbol mass of its own.
    weights = np.array([[[0.1, 0.5, 0.05], [0.0, 0.3, 0.0]]])
    # Radius 0.01: the neighbour's weight exp(-5000) underflows to 0, so unit 1 recalls
    # nothing (0 / 0 -> 0), and unit 0's share 0.5 / 0.1 = 5 is clipped to 1.
    assert_allclose(neighbourhood_recall(weights, 1, radius=0.01), [[1.0, 0.5], [0.0, 0.0]],
                    atol=1e-12)
    # Radius 0.1: unit 1 sees unit 0 faintly (g = exp(-50)) and shares are ratios:
    # (0.5 g + 0.3) / (0.1 g) is clipped to 1, and 0.05 g / (0.1 g) = 0.5.
    assert_allclose(neighbourhood_recall(weights, 1, radius=0.1), [[1.0, 0.5], [1.0, 0.5]],
                    atol=1e-12)


def test_neighbourhood_recall_matches_a_direct_sum():
    rng = np.random.default_rng(3)
    weights = rng.random((3, 4, 5))
    n_tasks, radius = 2, 1.5
    expected = np.zeros((12, 3))
    for a, b in itertools.product(range(3), range(4)):
        smooth = sum(math.exp(-((a - r) ** 2 + (b - c) ** 2) / (2 * radius**2)) * weights[r, c]
                     for r, c in itertools.product(range(3), range(4)))
        expected[a * 4 + b] = np.minimum(smooth[n_tasks:] / smooth[:n_tasks].sum(), 1.0)
    assert_allclose(neighbourhood_recall(weights, n_tasks, radius), expected, rtol=1e-12)


# -- weighted inputs -----------------------------------------------------------------
def weighted_scenario(weighted: bool = True) -> socm.Scenario:
    """T requires A, B and C; robot1 has A and B, robot2 has C."""
    return scenario("ABCD", {"T": {"A": 0.2, "B": 0.2, "C": 1.0} if weighted else ["A", "B", "C"],
                             "U": ["D"]},
                    {"robot1": ["A", "B"], "robot2": ["C"], "robot3": ["D"]})


def test_a_weighted_requirement_changes_the_allocation():
    binary = socm.SOCM(random_state=0).fit(weighted_scenario(False))
    weighted = socm.SOCM(random_state=0).fit(weighted_scenario(True))
    # Binary: robot1 has 2 of 3 features, robot2 1 of 3.
    a = binary.allocate(task="T")
    assert (a.robot, a.covered, a.missing) == ("robot1", ["A", "B"], ["C"])
    assert [(r["robot"], r["coverage"]) for r in a.ranking] == [
        ("robot1", pytest.approx(2 / 3)), ("robot2", pytest.approx(1 / 3)), ("robot3", 0.0)]
    # Weighted: robot1 (0.2 + 0.2) / 1.4 = 2/7, robot2 1.0 / 1.4 = 5/7.
    a = weighted.allocate(task="T")
    assert (a.robot, a.covered, a.missing) == ("robot2", ["C"], ["A", "B"])
    assert [(r["robot"], r["coverage"]) for r in a.ranking] == [
        ("robot2", pytest.approx(5 / 7)), ("robot1", pytest.approx(2 / 7)), ("robot3", 0.0)]
    # A requirements query states its weights, whatever the model learned.
    for model in (binary, weighted):
        a = model.allocate(requires=["A", "B", "C"])
        assert (a.robot, a.coverage) == ("robot1", pytest.approx(2 / 3))
        a = model.allocate(requires={"A": 0.2, "B": 0.2, "C": 1.0})
        assert (a.robot, a.coverage) == ("robot2", pytest.approx(5 / 7))
        assert a.given == {"A": 0.2, "B": 0.2, "C": 1.0}


def test_a_weighted_requirement_changes_the_allocation_on_the_cli(tmp_path, capsys):
    path = tmp_path / "binary.npz"
    socm.SOCM(random_state=0).fit(weighted_scenario(False)).save(path)
    runs = {}
    for requires in ("A,B,C", "A=0.2,B=0.2,C"):
        assert main(["allocate", str(path), "--requires", requires, "--json"]) == 0
        out, err = capsys.readouterr()
        assert err == ""
        runs[requires] = json.loads(out)
    assert runs["A,B,C"]["robot"] == "robot1"
    assert runs["A,B,C"]["coverage"] == pytest.approx(2 / 3)
    obj = runs["A=0.2,B=0.2,C"]
    assert (obj["method"], obj["robot"], obj["team"]) == ("associative", "robot2", ["robot2"])
    assert obj["given"] == {"A": 0.2, "B": 0.2, "C": 1.0}
    assert obj["coverage"] == pytest.approx(5 / 7)
    assert [(r["robot"], r["coverage"]) for r in obj["ranking"]] == [
        ("robot2", pytest.approx(5 / 7)), ("robot1", pytest.approx(2 / 7)), ("robot3", 0.0)]
    assert (obj["covered"], obj["missing"]) == (["C"], ["A", "B"])
    # The table shows the weights given.
    assert main(["allocate", str(path), "--requires", "A=0.2,B=0.2,C"]) == 0
    out, err = capsys.readouterr()
    assert err == ""
    assert "│ given          │ A=0.2, B=0.2, C " in out
    assert "│ robot          │ robot2 " in out
    assert "│ coverage       │ 0.7143 (best-ranked robot) " in out
