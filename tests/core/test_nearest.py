"""The nearest-row kernels against brute force, the sparse path, and memory at scale."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose, assert_array_equal

from socm.core.encoding import task_inputs
from socm.core.nearest import best_units, distances, nearest_row_per_unit
from socm.core.som import SelfOrganizingMap
from socm.core.sparse import SparseRows
from socm.io.generate import generate_scenario


def _sparse_data(seed: int, n: int, dim: int, density: float = 0.2) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.where(rng.random((n, dim)) < density, rng.random((n, dim)), 0.0)


def _brute(X, W):
    """Exact squared distances (n, units), the definition of eq. 3."""
    return ((X[:, None, :] - W[None, :, :]) ** 2).sum(axis=2)


@settings(deadline=None, max_examples=40)
@given(st.integers(0, 10**6), st.integers(1, 40), st.integers(1, 30), st.integers(2, 25))
def test_every_kernel_agrees_with_brute_force(seed, n, dim, units):
    X = _sparse_data(seed, n, dim)
    W = np.random.default_rng(seed + 1).random((units, dim))
    WT = np.ascontiguousarray(W.T)
    wsq = (W * W).sum(axis=1)
    d2 = _brute(X, W)
    for rows in (X, SparseRows.from_dense(X)):
        bmu = best_units(rows, WT, wsq)
        assert_allclose(d2[np.arange(n), bmu], d2.min(axis=1), rtol=0, atol=1e-12)
        two = best_units(rows, WT, wsq, k=2)
        assert_array_equal(two[:, 0], bmu)
        second = np.sort(d2, axis=1)[:, 1]
        assert_allclose(d2[np.arange(n), two[:, 1]], second, rtol=0, atol=1e-12)
        assert (two[:, 0] != two[:, 1]).all()
        assert_allclose(distances(rows, WT), np.sqrt(d2), rtol=1e-12, atol=1e-12)
        assert_allclose(distances(rows, WT, wsq), np.sqrt(d2), rtol=0, atol=1e-7)
        nearest = nearest_row_per_unit(rows, WT)
        assert_allclose(d2[nearest, np.arange(units)], d2.min(axis=0), rtol=0, atol=1e-12)


def test_ties_go_to_the_lowest_index_in_both_directions():
    W = np.array([[1.0, 0.0], [1.0, 0.0], [0.0, 1.0]])  # units 0 and 1 are the same
    X = np.array([[1.0, 0.0], [1.0, 0.0], [0.0, 0.0]])  # rows 0 and 1 are the same
    WT = np.ascontiguousarray(W.T)
    wsq = (W * W).sum(axis=1)
    assert_array_equal(best_units(X[:2], WT, wsq), [0, 0])
    assert_array_equal(best_units(X[:2], WT, wsq, k=2), [[0, 1], [0, 1]])
    assert_array_equal(nearest_row_per_unit(X, WT), [0, 0, 2])
    # A zero row has no direction: with normalize it gets -1.
    assert_array_equal(best_units(X, WT, wsq, normalize=True), [0, 0, -1])


def test_many_rows_run_in_parallel_blocks_with_the_same_answer():
    X = _sparse_data(0, 20_000, 12)
    W = np.random.default_rng(1).random((30, 12))
    WT, wsq = np.ascontiguousarray(W.T), (W * W).sum(axis=1)
    serial = np.concatenate([best_units(X[i:i + 5000], WT, wsq) for i in range(0, 20_000, 5000)])
    assert_array_equal(best_units(X, WT, wsq), serial)
    assert_array_equal(best_units(SparseRows.from_dense(X), WT, wsq), serial)


def test_sparse_rows_round_trip():
    X = _sparse_data(3, 50, 9, density=0.3)
    X[7] = 0.0  # an empty row
    S = SparseRows.from_dense(X)
    assert S.shape == X.shape and len(S) == 50
    assert_array_equal(S.toarray(), X)
    assert_array_equal(S.row(7), np.zeros(9))
    assert_array_equal(S.take([7, 2, 2]).toarray(), X[[7, 2, 2]])
    assert_allclose(S.squared_norms(), (X * X).sum(axis=1), rtol=1e-15)


def test_the_batch_map_trains_the_same_from_sparse_and_dense_rows():
    X = task_inputs(generate_scenario(80, 20, 4, seed=1))
    # A start spread over the inputs: from uniform weights, every input's first BMU is the
    # same unit, after which all units are equal and rounding alone breaks the ties.
    rng = np.random.default_rng(0)
    start = (X[rng.integers(0, 80, 81)] + 0.01 * rng.random((81, 100))).reshape(9, 9, 100)
    som = SelfOrganizingMap(9, 9, iterations=6, sigma0=2.0, algorithm="batch")
    dense = som.fit(X, initial_weights=start)
    dense_w, dense_qe = dense.weights_.copy(), dense.qe_history_.copy()
    sparse = som.fit(SparseRows.from_dense(X), initial_weights=start)
    assert_allclose(sparse.weights_, dense_w, rtol=0, atol=1e-12)
    assert_allclose(sparse.qe_history_, dense_qe, rtol=1e-12)
    assert np.abs(dense_w - start).max() > 0.1  # it did train


@pytest.mark.slow
@pytest.mark.parametrize(("tasks", "features", "robots", "limit_mb"), [(1000, 32, 10, 600)])
def test_fitting_a_large_scenario_stays_within_memory(tasks, features, robots, limit_mb):
    """Peak resident memory of a fresh process that fits the scenario (the import and
    compiled code included), measured by the kernel, not estimated.

    VmHWM is the high-water mark of the process's own address space; getrusage's
    ru_maxrss would not do, since Linux carries the parent's peak across fork and exec
    (the pytest process, hundreds of MB late in the suite)."""
    code = textwrap.dedent(f"""
        import re, socm
        from socm.io.generate import generate_scenario
        scn = generate_scenario({tasks}, {features}, {robots}, seed=0)
        model = socm.SOCM(random_state=0).fit(scn)
        assert model.lattice_shape == (30, 30) and len(model.labels_) == 900
        with open("/proc/self/status") as status:
            print(int(re.search(r"VmHWM:\\s*(\\d+) kB", status.read()).group(1)) // 1024)
    """)
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True)
    peak = int(done.stdout.split()[-1])
    assert 50 < peak < limit_mb, f"peak {peak} MB"


def test_online_training_from_sparse_rows_records_the_same_qe():
    X = task_inputs(generate_scenario(60, 20, 4, seed=3))
    som = SelfOrganizingMap(8, 8, iterations=300, qe_interval=70, random_state=2)
    dense = som.fit(X)
    dense_w, dense_qe = dense.weights_.copy(), dense.qe_history_.copy()
    sparse = som.fit(SparseRows.from_dense(X))
    assert np.array_equal(sparse.weights_, dense_w)  # the same updates, from the same rows
    assert sparse.qe_history_.shape == dense_qe.shape == (5,)
    assert_allclose(sparse.qe_history_, dense_qe, rtol=1e-12)
