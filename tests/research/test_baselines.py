"""Tests of socm.baselines on hand-made cases whose answers are worked out by hand."""

from __future__ import annotations

import itertools
import math
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from socm.research.baselines import (
    cosine,
    coverage,
    direct,
    greedy,
    hungarian,
    oracle_sets,
    sequential,
)

# 3 tasks x 4 features, 3 robots (A, B, C).
R_BIN = np.array([[1, 1, 0, 0],
                  [0, 1, 1, 1],
                  [1, 0, 0, 1]])
C_BIN = np.array([[1, 0, 1, 0],   # A
                  [1, 1, 1, 1],   # B: everything
                  [0, 1, 0, 1]])  # C
R_W = np.array([[0.5, 1.0, 0.0, 0.0],    # total 1.5
                [0.0, 0.2, 0.4, 0.4],    # total 1.0
                [1.0, 0.0, 0.0, 0.25]])  # total 1.25
C_W = np.array([[1.0, 0.0, 0.5, 0.0],
                [0.5, 0.5, 0.5, 0.5],
                [0.0, 1.0, 0.0, 0.8]])


def total(cov: np.ndarray, assignment: np.ndarray) -> float:
    tasks = np.flatnonzero(assignment >= 0)
    return float(cov[tasks, assignment[tasks]].sum())


def assert_single_task_robots(cov: np.ndarray, assignment: np.ndarray) -> None:
    """Each robot used at most once, only on pairs with coverage > 0; -1 otherwise."""
    used = assignment[assignment >= 0]
    assert len(used) == len(set(used.tolist()))
    assert ((assignment >= -1) & (assignment < cov.shape[1])).all()
    assert (cov[np.flatnonzero(assignment >= 0), used] > 0).all()


# -- coverage and the oracle ----------------------------------------------------------
def test_coverage_binary_is_the_share_of_required_features():
    expected = [[1 / 2, 1, 1 / 2],   # T0 needs f0, f1: A has f0, C has f1
                [1 / 3, 1, 2 / 3],   # T1 needs f1, f2, f3: A has f2, C has f1 and f3
                [1 / 2, 1, 1 / 2]]   # T2 needs f0, f3: A has f0, C has f3
    np.testing.assert_allclose(coverage(R_BIN, C_BIN), expected, rtol=0, atol=1e-15)


def test_coverage_weighted_is_the_share_of_requirement_weight():
    # Weights are amounts: of each need a robot provides min(need, capability).
    expected = [[0.5 / 1.5, (0.5 + 0.5) / 1.5, 1.0 / 1.5],
                [0.4, 0.2 + 0.4 + 0.4, 0.2 + 0.4],
                [1.0 / 1.25, (0.5 + 0.25) / 1.25, 0.25 / 1.25]]
    cov = coverage(R_W, C_W)
    np.testing.assert_allclose(cov, expected, rtol=0, atol=1e-15)
    # A robot that has what is asked, at the weights asked, covers it fully.
    assert coverage(C_W, C_W).diagonal().tolist() == [1.0, 1.0, 1.0]
    assert coverage(np.array([[0.6, 0.3]]), np.array([[0.9, 0.3], [0.5, 1.0]])).round(
        12).tolist() == [[1.0, round(0.8 / 0.9, 12)]]


def test_coverage_of_a_row_without_requirements_is_0():
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no division by zero warning
        cov = coverage(np.array([[0, 0, 0, 0], [1, 0, 0, 0]]), C_BIN)
    np.testing.assert_array_equal(cov, [[0, 0, 0], [1, 1, 0]])


def test_oracle_sets_are_the_best_robots_with_ties():
    cov = np.array([[0.5, 1.0, 0.5],
                    [0.5, 0.25, 0.5],   # a tie: robots 0 and 2
                    [0.1 + 0.2, 0.3, 0.29],  # 0.30000000000000004 and 0.3 tie too
                    [0.0, 0.0, 0.0]])   # nobody covers it: everyone ties at 0
    np.testing.assert_array_equal(oracle_sets(cov), [[False, True, False],
                                                     [True, False, True],
                                                     [True, True, False],
                                                     [True, True, True]])


def test_oracle_sets_on_coverage():
    # One requirement split between two single-feature robots: both cover half.
    cov = coverage(np.array([[1, 1, 0]]), np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1]]))
    np.testing.assert_array_equal(oracle_sets(cov), [[True, True, False]])
    np.testing.assert_array_equal(oracle_sets(coverage(R_BIN, C_BIN)), [[False, True, False]] * 3)


# -- direct ---------------------------------------------------------------------------
def test_direct_picks_cosine_nearest_not_best_coverage():
    r = np.array([[1, 1, 0, 0, 0, 0]])
    C = np.array([[1, 1, 1, 1, 1, 1],   # covers everything, plus four extras
                  [1, 0, 0, 0, 0, 0]])  # covers half, nothing extra
    np.testing.assert_allclose(coverage(r, C), [[1.0, 0.5]])
    np.testing.assert_allclose(cosine(r, C), [[2 / math.sqrt(12), 1 / math.sqrt(2)]])
    np.testing.assert_array_equal(oracle_sets(coverage(r, C)), [[True, False]])
    np.testing.assert_array_equal(direct(r, C), [1])


def test_direct_ties_go_to_the_first_robot():
    r = np.array([[1, 1, 0], [0, 0, 1]])
    C = np.array([[0, 0, 1],
                  [1, 0, 0],    # cosine 1/sqrt(2) to row 0 ...
                  [0, 1, 0]])   # ... and the same here
    np.testing.assert_allclose(cosine(r, C), [[0, 1 / math.sqrt(2), 1 / math.sqrt(2)],
                                              [1, 0, 0]])
    np.testing.assert_array_equal(direct(r, C), [1, 0])


def test_cosine_of_zero_rows_is_0():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        cos = cosine(np.array([[0, 0], [1, 0]]), np.array([[1, 1], [0, 0]]))
    np.testing.assert_allclose(cos, [[0, 0], [1 / math.sqrt(2), 0]])
    np.testing.assert_array_equal(direct(np.array([[0, 0]]), np.array([[1, 1], [0, 1]])), [0])


# -- greedy, hungarian, sequential ----------------------------------------------------
def test_greedy_is_suboptimal_where_hungarian_is_optimal():
    cov = np.array([[0.9, 0.8],
                    [0.85, 0.1]])
    g, h = greedy(cov), hungarian(cov)
    np.testing.assert_array_equal(g, [0, 1])  # task 0 takes robot 0, task 1 is left robot 1
    np.testing.assert_array_equal(h, [1, 0])
    assert total(cov, g) == pytest.approx(1.0)
    assert total(cov, h) == pytest.approx(1.65)


def test_forbidden_pairs_are_never_assigned():
    cov = np.array([[0.5, 0.0],
                    [0.6, 0.0],
                    [0.0, 0.0]])  # robot 1 covers nothing; task 2 is covered by nobody
    g, h = greedy(cov), hungarian(cov)
    np.testing.assert_array_equal(g, [0, -1, -1])
    np.testing.assert_array_equal(h, [-1, 0, -1])
    assert (total(cov, g), total(cov, h)) == (pytest.approx(0.5), pytest.approx(0.6))


def test_hungarian_maximises_coverage_not_tasks_served():
    # Serving both tasks (0->1, 1->0) totals 0.02; serving task 0 alone gives 1.0.
    cov = np.array([[1.0, 0.01],
                    [0.01, 0.0]])
    np.testing.assert_array_equal(hungarian(cov), [0, -1])
    np.testing.assert_array_equal(greedy(cov), [0, -1])
    # Greedy serves both tasks (0.1 + 0.01); the optimum serves task 1 alone (1.0).
    cov = np.array([[0.1, 0.0],
                    [1.0, 0.01]])
    np.testing.assert_array_equal(greedy(cov), [0, 1])
    np.testing.assert_array_equal(hungarian(cov), [-1, 0])
    assert total(cov, hungarian(cov)) == pytest.approx(1.0)


def test_more_tasks_than_robots():
    cov = np.array([[0.9, 0.5],
                    [0.8, 0.7],
                    [0.3, 0.95]])
    g, h = greedy(cov), hungarian(cov)
    np.testing.assert_array_equal(g, [0, 1, -1])
    np.testing.assert_array_equal(h, [0, -1, 1])  # 0.9 + 0.95 beats 0.9 + 0.7 and 0.8 + 0.95
    assert total(cov, g) == pytest.approx(1.6)
    assert total(cov, h) == pytest.approx(1.85)


def test_more_robots_than_tasks():
    cov = np.array([[0.6, 0.9, 0.2, 0.0],
                    [0.5, 0.95, 0.1, 0.4]])
    g, h = greedy(cov), hungarian(cov)
    np.testing.assert_array_equal(g, [1, 0])
    np.testing.assert_array_equal(h, [0, 1])
    assert total(cov, g) == pytest.approx(1.4)
    assert total(cov, h) == pytest.approx(1.55)


def test_greedy_ties_go_to_the_first_robot():
    cov = np.array([[0.5, 0.5, 0.5], [0.5, 0.5, 0.5]])
    np.testing.assert_array_equal(greedy(cov), [0, 1])


def test_empty_batches():
    assert hungarian(np.zeros((0, 3))).shape == (0,)
    np.testing.assert_array_equal(hungarian(np.zeros((2, 0))), [-1, -1])
    np.testing.assert_array_equal(greedy(np.zeros((2, 0))), [-1, -1])


def test_sequential_follows_preferences():
    prefs = [[2, 0, 1],
             [2, 1, 0],
             [2, 1, 0],
             [0, 1, 2]]
    # 2 free: taken; then 1; then 0; the fourth task finds every robot taken.
    np.testing.assert_array_equal(sequential(np.array(prefs)), [2, 1, 0, -1])


def test_sequential_with_an_allowed_mask():
    prefs = np.array([[2, 0, 1],
                      [2, 1, 0],
                      [2, 1, 0],
                      [0, 1, 2]])
    allowed = np.array([[True, True, True],
                        [False, False, True],   # only robot 2, already taken: -1
                        [True, True, False],
                        [True, True, True]])
    np.testing.assert_array_equal(sequential(prefs, allowed), [2, -1, 1, 0])
    allowed = np.array([[False, True, True],
                        [True, False, True],    # 2 taken, 1 not allowed: 0
                        [True, True, False],
                        [True, True, True]])
    np.testing.assert_array_equal(sequential(prefs, allowed), [2, 0, 1, -1])


# -- properties -----------------------------------------------------------------------
coverages = st.tuples(st.integers(1, 5), st.integers(1, 5)).flatmap(
    lambda shape: arrays(np.float64, shape,
                         elements=st.sampled_from([0.0, 0.1, 0.25, 0.3, 0.5, 0.7, 1.0])
                         | st.floats(0, 1, allow_subnormal=False)))


def _best_total(cov: np.ndarray) -> float:
    """Brute force over every assignment of a robot (or none) to each task."""
    n, m = cov.shape
    best = 0.0
    for choice in itertools.product(range(-1, m), repeat=n):
        used = [j for j in choice if j >= 0]
        if len(used) == len(set(used)):
            best = max(best, sum(cov[i, j] for i, j in enumerate(choice) if j >= 0))
    return best


@settings(deadline=None)
@given(coverages)
def test_hungarian_total_is_at_least_greedy_total(cov):
    g, h = greedy(cov), hungarian(cov)
    assert_single_task_robots(cov, g)
    assert_single_task_robots(cov, h)
    assert total(cov, h) >= total(cov, g) - 1e-9


@settings(deadline=None, max_examples=50)
@given(coverages)
def test_hungarian_total_is_the_brute_force_optimum(cov):
    assert total(cov, hungarian(cov)) == pytest.approx(_best_total(cov), abs=1e-9)
