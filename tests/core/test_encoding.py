"""Input vectors (section II.B, eq. 2) against the paper's Tables I and II."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from numpy.testing import assert_allclose, assert_array_equal

import socm
from socm.core.encoding import (
    attribute_code,
    capability_matrix,
    normalize_rows,
    requirement_matrix,
    robot_inputs,
    symbol_code,
    task_index,
    task_inputs,
)

FEATURES = ["Infrared", "Ultrasonic", "Camera", "CO2 detector", "Pan-tilt", "Arm", "Deploy O2",
            "Mobile", "Fast", "Battery >3h", "Land", "Aquatic", "Small"]
TASKS = ["Door", "PU", "PD", "Fire-D", "Stairs", "R-S", "PTR", "PTW", "Float", "Fire-ex"]
ROBOTS = ["Robot #1", "Robot #2", "Robot #3"]

# Table I, typed in from the paper: one row per feature, one column per task.
TABLE_I = np.array([
    [1, 0, 0, 0, 1, 0, 1, 0, 0, 1],  # Infrared
    [1, 0, 1, 0, 1, 0, 0, 1, 1, 0],  # Ultrasonic
    [1, 1, 1, 1, 1, 1, 1, 1, 0, 1],  # Camera
    [0, 0, 0, 1, 0, 0, 0, 0, 0, 1],  # CO2 detector
    [1, 0, 0, 0, 1, 1, 1, 1, 0, 1],  # Pan-tilt
    [1, 0, 1, 0, 0, 0, 0, 0, 0, 1],  # Arm
    [0, 0, 1, 0, 0, 0, 1, 1, 1, 0],  # Deploy O2
    [1, 1, 0, 0, 1, 1, 1, 1, 1, 1],  # Mobile
    [0, 1, 1, 0, 0, 1, 1, 1, 1, 1],  # Fast
    [0, 1, 1, 1, 0, 0, 1, 1, 1, 0],  # Battery >3h
    [1, 1, 0, 1, 1, 1, 1, 0, 0, 1],  # Land
    [0, 0, 1, 0, 0, 0, 0, 1, 1, 0],  # Aquatic
    [0, 0, 0, 0, 0, 0, 1, 1, 0, 0],  # Small
], dtype=float).T  # -> tasks x features

# Table II: one row per feature, one column per robot.
TABLE_II = np.array([
    [1, 0, 0],  # Infrared
    [0, 1, 1],  # Ultrasonic
    [1, 1, 0],  # Camera
    [0, 0, 0],  # CO2 detector
    [1, 0, 0],  # Pan-tilt
    [0, 1, 0],  # Arm
    [0, 0, 1],  # Deploy O2
    [0, 1, 0],  # Mobile
    [0, 0, 1],  # Fast
    [1, 0, 0],  # Battery >3h
    [1, 1, 0],  # Land
    [0, 0, 1],  # Aquatic
    [0, 0, 0],  # Small
], dtype=float).T  # -> robots x features


@pytest.fixture(scope="module")
def scenario():
    return socm.load_scenario("paper")


def tiny_scenario(requires, capabilities=None):
    return socm.Scenario.model_validate({
        "name": "tiny",
        "features": [{"name": n, "group": "sensor"} for n in ("A", "B", "C")],
        "tasks": [{"id": f"T{i}", "requires": r} for i, r in enumerate(requires)],
        "robots": [{"name": "R", "capabilities": capabilities or ["A"]}],
    })


def test_paper_scenario_is_tables_i_and_ii(scenario):
    assert scenario.feature_names == FEATURES
    assert scenario.task_ids == TASKS
    assert scenario.robot_names == ROBOTS
    assert_array_equal(requirement_matrix(scenario), TABLE_I)
    assert_array_equal(capability_matrix(scenario), TABLE_II)
    # Obs of eq. 1: 10 tasks x 13 features; Table I holds 66 ones.
    assert TABLE_I.size == 130
    assert TABLE_I.sum() == 66


def test_task_inputs_shape_and_unit_length(scenario):
    X = task_inputs(scenario)
    assert X.shape == (10, 23)
    assert_allclose(np.linalg.norm(X, axis=1), np.ones(10), rtol=1e-15)


def test_task_inputs_symbol_part_is_scaled_identity(scenario):
    X = task_inputs(scenario)
    counts = TABLE_I.sum(axis=1)  # features required by each task
    assert_array_equal(counts, [7, 5, 7, 4, 6, 5, 9, 9, 6, 8])
    scale = 1 / np.sqrt(1 + counts)
    assert_allclose(X[:, :10], np.diag(scale), rtol=1e-15, atol=0)
    assert np.count_nonzero(X[:, :10]) == 10


def test_task_inputs_attribute_part_is_table_i(scenario):
    X = task_inputs(scenario)
    scale = 1 / np.sqrt(1 + TABLE_I.sum(axis=1))
    assert_allclose(X[:, 10:], TABLE_I * scale[:, None], rtol=1e-15, atol=0)
    assert_array_equal(X[:, 10:] > 0, TABLE_I > 0)


def test_door_row_exactly(scenario):
    door = task_inputs(scenario)[0]
    v = 1 / math.sqrt(8)  # symbol + 7 required features
    expected = np.zeros(23)
    expected[0] = v
    for name in ("Infrared", "Ultrasonic", "Camera", "Pan-tilt", "Arm", "Mobile", "Land"):
        expected[10 + FEATURES.index(name)] = v
    assert_allclose(door, expected, rtol=1e-15, atol=0)
    assert np.flatnonzero(door).tolist() == [0, 10, 11, 12, 14, 15, 17, 20]


def test_robot_inputs(scenario):
    R = robot_inputs(scenario)
    assert R.shape == (3, 23)
    assert_array_equal(R[:, :10], np.zeros((3, 10)))  # zero symbol code (section II.D)
    assert_allclose(np.linalg.norm(R, axis=1), np.ones(3), rtol=1e-15)
    counts = TABLE_II.sum(axis=1)
    assert_array_equal(counts, [5, 5, 4])
    assert_allclose(R[:, 10:], TABLE_II / np.sqrt(counts)[:, None], rtol=1e-15, atol=0)
    # Robot #3: Ultrasonic, Deploy O2, Fast, Aquatic at 1/2 each.
    assert_array_equal(np.flatnonzero(R[2]), [11, 16, 18, 21])
    assert_allclose(R[2, [11, 16, 18, 21]], [0.5] * 4, rtol=1e-15)


def test_symbol_code(scenario):
    x = symbol_code(scenario, "Stairs")
    expected = np.zeros(23)
    expected[4] = 1.0
    assert_array_equal(x, expected)
    assert_array_equal(symbol_code(scenario, "Fire-ex"), np.eye(23)[9])


def test_task_index(scenario):
    assert [task_index(scenario, t) for t in TASKS] == list(range(10))


def test_attribute_code_and_requirement_weights(scenario):
    w = requirement_weights(scenario, ["Fast", "Battery >3h", "Aquatic"])
    assert w == {"Fast": 1.0, "Battery >3h": 1.0, "Aquatic": 1.0}
    code = attribute_code(scenario, w)
    assert_array_equal(np.flatnonzero(code), [8, 9, 11])
    assert_array_equal(code[[8, 9, 11]], [1.0, 1.0, 1.0])
    assert requirement_weights(scenario, {" Camera ": 0.25}) == {"Camera": 0.25}


def test_normalize_rows_by_hand():
    X = np.array([[3.0, 4.0], [0.0, 0.0], [0.0, -2.0]])
    assert_array_equal(normalize_rows(X), [[0.6, 0.8], [0.0, 0.0], [0.0, -1.0]])


def test_normalize_rows_leaves_zero_rows_zero():
    out = normalize_rows(np.zeros((4, 5)))
    assert_array_equal(out, np.zeros((4, 5)))
    assert not np.isnan(out).any()
    assert_array_equal(normalize_rows(np.zeros(3)), np.zeros(3))


def test_normalize_rows_tiny_and_huge_rows():
    # The sum of squares under- or overflows here; the rows still become unit vectors.
    X = np.array([[1e-170, 0.0], [1e200, 1e200], [5e-324, 0.0], [-1e-160, 1e-160]])
    s = 1 / math.sqrt(2)
    assert_allclose(normalize_rows(X), [[1, 0], [s, s], [1, 0], [-s, s]], rtol=1e-15)


finite_rows = hnp.arrays(
    np.float64, st.tuples(st.integers(1, 6), st.integers(1, 30)),
    elements=st.floats(-1e300, 1e300, allow_nan=False, allow_infinity=False),
)


@settings(deadline=None)
@given(finite_rows)
def test_normalize_rows_gives_unit_rows(X):
    out = normalize_rows(X)
    assert out.shape == X.shape
    nonzero = (X != 0).any(axis=1)
    assert_allclose(np.linalg.norm(out[nonzero], axis=1), 1.0, rtol=1e-12)
    assert_array_equal(out[~nonzero], 0.0)
    # Same direction: signs are kept (an entry tiny next to the others may become 0).
    assert np.all((np.sign(out) == np.sign(X)) | (out == 0))
    # Scale-free: the largest entry of a row stays a largest one (entries an ulp
    # apart may round to the same value).
    rows = np.flatnonzero(nonzero)
    peak = np.argmax(np.abs(X[rows]), axis=1)
    assert_array_equal(np.abs(out[rows, peak]), np.abs(out[rows]).max(axis=1))


def test_weighted_requirements_give_weighted_attribute_code():
    scn = tiny_scenario([{"A": 0.5, "C": 1.0}, ["B"]], capabilities={"A": 0.25, "B": 1.0})
    assert scn.tasks[0].requires == {"A": 0.5, "C": 1.0}
    X = task_inputs(scn)
    assert X.shape == (2, 5)
    norm = math.sqrt(1 + 0.25 + 1)
    assert_allclose(X[0], np.array([1, 0, 0.5, 0, 1]) / norm, rtol=1e-15)
    assert_allclose(X[1], np.array([0, 1, 0, 1, 0]) / math.sqrt(2), rtol=1e-15)
    assert_array_equal(requirement_matrix(scn), [[0.5, 0, 1], [0, 1, 0]])
    R = robot_inputs(scn)
    assert_allclose(R[0], np.array([0, 0, 0.25, 1, 0]) / math.sqrt(1.0625), rtol=1e-15)
    weights = requirement_weights(scn, {"A": 0.5, "B": 0.75})
    assert_array_equal(attribute_code(scn, weights), [0.5, 0.75, 0.0])


@pytest.mark.parametrize("bad", [0, 0.0, 1.5, -0.2, float("nan"), "1", True, np.bool_(True)])
def test_query_weights_outside_unit_interval_are_rejected(scenario, bad):
    with pytest.raises(socm.InputError, match="weight of 'Camera' must be (a number )?in "
                                              "\\(0, 1\\]"):
        requirement_weights(scenario, {"Camera": bad})


def test_empty_requirements_are_rejected(scenario):
    with pytest.raises(socm.InputError, match="must name at least one feature"):
        requirement_weights(scenario, [])


def test_unknown_feature_suggests_the_closest(scenario):
    with pytest.raises(socm.InputError,
                       match="unknown feature 'Camra' \\(did you mean 'Camera'\\?\\)"):
        requirement_weights(scenario, ["Camra"])
    with pytest.raises(socm.InputError, match="did you mean 'Battery >3h'"):
        requirement_weights(scenario, {"Batery >3h": 1.0})
    # Case only: still suggested.
    with pytest.raises(socm.InputError, match="did you mean 'Fast'"):
        requirement_weights(scenario, ["fast"])


def test_unknown_task_suggests_the_closest(scenario):
    with pytest.raises(socm.InputError, match="unknown task 'Dor' \\(did you mean 'Door'\\?\\)"):
        task_index(scenario, "Dor")
    with pytest.raises(socm.InputError, match="did you mean 'Stairs'"):
        symbol_code(scenario, "Stiars")
    with pytest.raises(socm.InputError) as info:
        task_index(scenario, "Zzzzzz")
    assert "did you mean" not in str(info.value)
    assert "known tasks: Door, PU, PD" in str(info.value)


def test_queries_with_unknown_names_raise_input_error(paper):
    with pytest.raises(socm.InputError,
                       match="unknown feature 'Aquatik' \\(did you mean 'Aquatic'"):
        paper.allocate(requires=["Fast", "Aquatik"])
    with pytest.raises(socm.InputError, match="unknown task 'Fire_D' \\(did you mean 'Fire-D'"):
        paper.allocate(task="Fire_D")
    with pytest.raises(socm.InputError, match="unknown task 'floatt' \\(did you mean 'Float'"):
        paper.allocate(symbol="floatt")
    with pytest.raises(socm.InputError, match="did you mean 'Door'"):
        paper.allocate_many(task=["PU", "Doors"])
    with pytest.raises(socm.InputError, match="did you mean 'Small'"):
        paper.allocate_many(requires=[["Smal"]])


def requirement_weights(scenario, requires) -> dict:
    """A requirements query's weights, checked against ``scenario`` (as models check)."""
    return socm.Query.of(requires=requires).check(scenario.task_ids,
                                                  scenario.feature_names).weights
