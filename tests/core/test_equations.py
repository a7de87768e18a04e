"""The paper's equations (section II.A-C, eqs. 1 and 3-10) against values worked by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from socm.core.encoding import task_inputs
from socm.core.som import SelfOrganizingMap, lattice_shape, sigma, tau1
from socm.io import load_scenario

N = 2000
SIGMA0 = 5.0
ETA0 = 0.1


def hand_map(weights) -> SelfOrganizingMap:
    """A 'fitted' map whose weights are set by hand (shape rows x cols x dim)."""
    weights = np.asarray(weights, dtype=float)
    som = SelfOrganizingMap(rows=weights.shape[0], cols=weights.shape[1])
    som.weights_ = weights
    som.n_features_in_ = weights.shape[2]
    return som


# -- eq. 1: M = 5 sqrt(Obs), rounded up to a square lattice ------------------------------
@pytest.mark.parametrize(
    ("observations", "shape"),
    [
        (130, (8, 8)),  # the paper: M = 5 sqrt(130) = 57.0 -> 8 x 8 = 64
        (1, (3, 3)),  # M = 5, sqrt 2.236 -> 3
        (2, (3, 3)),  # M = 7.07, sqrt 2.66 -> 3
        (16, (5, 5)),  # M = 20, sqrt 4.47 -> 5
        (25, (5, 5)),  # M = 25 exactly: a 5 x 5 square, not rounded up further
        (100, (8, 8)),  # M = 50, sqrt 7.07 -> 8
        (256, (9, 9)),  # M = 80, sqrt 8.94 -> 9
        (400, (10, 10)),  # M = 100 exactly
    ],
)
def test_lattice_shape(observations, shape):
    assert lattice_shape(observations) == shape


@pytest.mark.parametrize("observations", [0, -3])
def test_lattice_shape_rejects_no_observations(observations):
    with pytest.raises(ValueError, match=f"observations must be >= 1, got {observations}"):
        lattice_shape(observations)


def test_paper_lattice_has_64_units():
    rows, cols = lattice_shape(10 * 13)
    assert rows * cols == 64
    assert 5 * math.sqrt(130) == pytest.approx(57.0088, abs=1e-4)


# -- eqs. 6, 7, 9: schedules --------------------------------------------------------------
def test_tau1():
    assert tau1(2000, 5) == 2000 / math.log(5)
    assert tau1(2000, 5) == pytest.approx(1242.6698, abs=1e-4)
    assert tau1(100, math.e) == pytest.approx(100.0, rel=1e-15)


def test_sigma_schedule():
    t1 = 2000 / math.log(5)
    assert sigma(0, N, SIGMA0) == 5.0
    last = sigma(N - 1, N, SIGMA0)
    assert last == pytest.approx(5 * math.exp(-(N - 1) / t1), rel=1e-15)
    # 5 exp(-(N-1) ln 5 / N) = 5^(1/N)
    assert last == pytest.approx(5 ** (1 / 2000), rel=1e-14)
    assert last == pytest.approx(1.0008050, abs=1e-7)
    # tau1 = N / log(sigma0) is chosen so that the radius reaches 1 at n = N.
    assert sigma(N, N, SIGMA0) == pytest.approx(1.0, rel=1e-14)
    assert_allclose(sigma(np.array([0, 1000, 2000]), N, SIGMA0),
                    [5.0, math.sqrt(5.0), 1.0], rtol=1e-14)


# -- eqs. 4-5, 8-9 through the compiled training loop ---------------------------------
def test_neighbourhood_of_one_update_is_equations_4_and_5():
    # One iteration from zero weights towards x = 1 with the BMU pinned at (1, 1): each
    # unit moves by eta0 h, h = exp(-d^2 / (2 sigma0^2)), d^2 its squared lattice
    # distance to the BMU (eq. 5).
    W = np.zeros((3, 4, 1))
    W[1, 1] = 0.5  # nearest to x = 1
    som = SelfOrganizingMap(3, 4, iterations=1, qe_interval=0).fit(
        np.array([[1.0]]), initial_weights=W, order=[0])
    d2 = np.array([[2, 1, 2, 5], [1, 0, 1, 4], [2, 1, 2, 5]])
    factor = (som.weights_[..., 0] - W[..., 0]) / (1.0 - W[..., 0])
    assert_allclose(factor, ETA0 * np.exp(-d2 / (2 * SIGMA0**2)), rtol=1e-13)
    assert factor[1, 1] == pytest.approx(ETA0, rel=1e-15)
    assert factor[0, 3] == pytest.approx(0.1 * math.exp(-5 / 50), rel=1e-13)


@pytest.mark.parametrize("algorithm", ["online", "batch"])
@pytest.mark.parametrize("dim", [1, 2, 5])
def test_fit_leaves_the_initial_weights_alone(algorithm, dim):
    W = np.random.default_rng(dim).random((3, 4, dim))
    before = W.copy()
    som = SelfOrganizingMap(3, 4, iterations=3, qe_interval=0, algorithm=algorithm)
    som.fit(np.ones((2, dim)), initial_weights=W)
    assert_array_equal(W, before)
    assert not np.array_equal(som.weights_, W)


def reference_training(X, W, order, sigma0=SIGMA0, eta0=ETA0):
    """Eqs. 3-9 written out one iteration at a time, in plain NumPy."""
    W = np.array(W, dtype=float)
    rows, cols, _ = W.shape
    N = len(order)
    r, c = np.indices((rows, cols))
    for n, i in enumerate(order):
        x = X[i]
        bmu = np.argmin(((W - x) ** 2).sum(axis=2))  # eq. 3
        br, bc = divmod(int(bmu), cols)
        s = sigma0 * math.exp(-n / (N / math.log(sigma0)))  # eqs. 6-7
        eta = eta0 * math.exp(-n / N)  # eq. 9
        h = np.exp(-((r - br) ** 2 + (c - bc) ** 2) / (2 * s * s))  # eqs. 4-5
        W += eta * h[..., None] * (x - W)  # eq. 8
    return W


def test_a_whole_training_run_follows_the_equations():
    # The paper's configuration: 10 task inputs, an 8 x 8 lattice, N = 2000; eta at the
    # last iteration is 0.1 exp(-1999/2000) = 0.0368, sigma 5^(1/2000) = 1.0008.
    X = task_inputs(load_scenario("paper"))
    rng = np.random.default_rng(3)
    W0 = rng.random((8, 8, X.shape[1]))
    order = rng.integers(0, len(X), N)
    som = SelfOrganizingMap(8, 8, iterations=N, qe_interval=0).fit(
        X, initial_weights=W0, order=order)
    assert_allclose(som.weights_, reference_training(X, W0, order), rtol=0, atol=1e-12)


# -- eq. 3: best-matching unit -------------------------------------------------------------
def test_bmu_ties_go_to_lowest_row_major_index():
    # Units 1 and 4 (positions (0, 1) and (1, 1)) are identical and nearest to x.
    W = np.array([[[5.0, 5.0], [1.0, 1.0], [9.0, 0.0]],
                  [[0.0, 9.0], [1.0, 1.0], [7.0, 7.0]]])
    som = hand_map(W)
    x = np.array([[1.2, 0.9], [1.0, 1.0]])
    assert_array_equal(som.predict(x), [1, 1])
    d = som.transform(x)
    assert d[0, 1] == d[0, 4]
    assert_array_equal(np.argmin(d, axis=1), [1, 1])


def test_bmu_tie_in_training_updates_around_the_lowest_index():
    # One training step: the neighbourhood must be centred on unit 1, not unit 4.
    W = np.array([[[5.0, 5.0], [1.0, 1.0], [9.0, 0.0]],
                  [[0.0, 9.0], [1.0, 1.0], [7.0, 7.0]]])
    X = np.array([[1.0, 2.0]])
    som = SelfOrganizingMap(2, 3, iterations=1, qe_interval=0).fit(
        X, initial_weights=W, order=[0])
    assert_allclose(som.weights_, reference_training(X, W, [0]), rtol=1e-14, atol=0)
    # Centred on unit 4 instead, the weights would differ.
    h4 = np.exp(-np.array([[2, 1, 2], [1, 0, 1]]) / (2 * SIGMA0**2))  # d^2 to (1, 1)
    assert not np.allclose(som.weights_, W + ETA0 * h4[..., None] * (X[0] - W))


def test_bmu_is_euclidean_argmin():
    rng = np.random.default_rng(7)
    W = rng.random((3, 4, 5))
    som = hand_map(W)
    X = rng.random((50, 5))
    expected = [int(np.argmin([np.linalg.norm(x - w) for w in W.reshape(-1, 5)])) for x in X]
    assert_array_equal(som.predict(X), expected)


# -- eq. 8: the weight update --------------------------------------------------------------
def _hand_update(W, x, s, eta):
    """W + eta h (x - W) with h centred on the Euclidean BMU of x (eqs. 3-5, 8)."""
    rows, cols, _ = W.shape
    bmu = np.argmin(np.linalg.norm(W - x, axis=2))
    br, bc = divmod(int(bmu), cols)
    h = np.array([[math.exp(-((r - br) ** 2 + (c - bc) ** 2) / (2 * s * s))
                   for c in range(cols)] for r in range(rows)])
    return W + eta * h[..., None] * (x - W)


@pytest.mark.parametrize(("sigma0", "eta0", "i"), [(5.0, 0.1, 0), (5.0, 0.1, 2), (2.0, 0.7, 1)])
def test_one_iteration_is_equation_8(sigma0, eta0, i):
    rng = np.random.default_rng(11)
    X = rng.random((3, 4))
    W = rng.random((3, 4, 4))
    som = SelfOrganizingMap(3, 4, iterations=1, sigma0=sigma0, eta0=eta0, qe_interval=0)
    som.fit(X, initial_weights=W, order=[i])
    assert_allclose(som.weights_, _hand_update(W, X[i], sigma0, eta0), rtol=1e-13, atol=1e-15)
    # The initial weights are not modified in place.
    assert not np.array_equal(som.weights_, W)


def test_two_iterations_use_sigma_1_and_eta_1():
    rng = np.random.default_rng(5)
    X = rng.random((4, 3))
    W = rng.random((4, 5, 3))
    n_iter = 2
    som = SelfOrganizingMap(4, 5, iterations=n_iter, qe_interval=0)
    som.fit(X, initial_weights=W, order=[3, 1])
    t1 = n_iter / math.log(SIGMA0)
    W1 = _hand_update(W, X[3], SIGMA0, ETA0)
    W2 = _hand_update(W1, X[1], SIGMA0 * math.exp(-1 / t1), ETA0 * math.exp(-1 / n_iter))
    assert_allclose(som.weights_, W2, rtol=1e-13, atol=1e-15)


# -- eq. 10: quantization error, and the topographic error ---------------------------------
def test_quantization_error_by_hand():
    som = hand_map([[[0.0, 0.0], [3.0, 4.0]]])  # a 1 x 2 map
    X = np.array([[0.0, 1.0],  # BMU (0, 0) at distance 1
                  [3.0, 0.0],  # BMU (0, 0) at distance 3 (unit (0, 1) is at 4)
                  [3.0, 5.0]])  # BMU (0, 1) at distance 1
    assert som.quantization_error(X) == pytest.approx(5 / 3, rel=1e-15)
    assert som.quantization_error(X[:1]) == 1.0


def test_topographic_error_on_1x3_map():
    som = hand_map([[[0.0], [10.0], [1.0]]])
    X = np.array([[0.1],  # best (0, 0), second (0, 2): not neighbours -> error
                  [9.0]])  # best (0, 1), second (0, 2): neighbours -> fine
    assert som.topographic_error(X) == 0.5
    assert som.topographic_error(X[:1]) == 1.0
    assert som.topographic_error(X[1:]) == 0.0


def test_topographic_error_counts_diagonals_as_neighbours():
    # 2 x 2 map: every pair of units is adjacent in the 8-neighbourhood.
    som = hand_map([[[0.0], [5.0]], [[9.0], [1.0]]])
    assert som.topographic_error(np.array([[0.2], [8.0], [4.0]])) == 0.0
    # 3 x 3 map: unit (0, 0) and (2, 2) are two steps apart.
    W = np.full((3, 3, 1), 100.0)
    W[0, 0, 0], W[2, 2, 0], W[1, 2, 0] = 0.0, 1.0, 50.0
    assert hand_map(W).topographic_error(np.array([[0.1]])) == 1.0


def test_topographic_error_of_single_unit_is_nan():
    assert math.isnan(hand_map([[[0.0, 1.0]]]).topographic_error(np.array([[1.0, 1.0]])))


@pytest.mark.parametrize(("iterations", "interval", "length"),
                         [(205, 50, 5), (200, 50, 4), (30, 50, 1), (7, 1, 7), (100, 0, 0)])
def test_qe_history(iterations, interval, length):
    rng = np.random.default_rng(2)
    X = rng.random((12, 4))
    som = SelfOrganizingMap(3, 3, iterations=iterations, qe_interval=interval, random_state=1)
    som.fit(X)
    assert som.qe_history_.shape == (length,)
    assert length == (math.ceil(iterations / interval) if interval else 0)
    if length:
        assert som.qe_history_[-1] == som.quantization_error(X)
        assert np.all(np.isfinite(som.qe_history_))


def test_qe_history_entries_are_qe_after_those_iterations():
    # With qe_interval = 1 the k-th entry is the QE after k + 1 updates.
    rng = np.random.default_rng(4)
    X = rng.random((6, 3))
    W = rng.random((2, 3, 3))
    order = [0, 5, 2, 2, 4]
    som = SelfOrganizingMap(2, 3, iterations=5, qe_interval=1).fit(
        X, initial_weights=W, order=order)
    t1 = 5 / math.log(SIGMA0)
    Wn = W
    for n, i in enumerate(order):
        Wn = _hand_update(Wn, X[i], SIGMA0 * math.exp(-n / t1), ETA0 * math.exp(-n / 5))
        qe = np.mean(np.min(np.linalg.norm(X[:, None, :] - Wn.reshape(1, -1, 3), axis=2),
                            axis=1))
        assert som.qe_history_[n] == pytest.approx(qe, rel=1e-12)


def test_paper_training_lowers_the_quantization_error():
    from socm.core.encoding import task_inputs
    from socm.io import load_scenario

    X = task_inputs(load_scenario("paper"))
    som = SelfOrganizingMap(8, 8, random_state=0).fit(X)
    assert som.qe_history_.shape == (40,)
    assert som.qe_history_[-1] < som.qe_history_[0]
    assert som.qe_history_[-1] < 0.1
