"""The paper's equations (section II.A-C, eqs. 1 and 3-10) against values worked by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from socm.som import SelfOrganizingMap, lattice_shape, learning_rate, neighborhood, sigma, tau1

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


def test_learning_rate_schedule():
    assert learning_rate(0, N, ETA0) == 0.1
    assert learning_rate(N - 1, N, ETA0) == pytest.approx(0.1 * math.exp(-(N - 1) / N),
                                                          rel=1e-15)
    assert learning_rate(N - 1, N, ETA0) == pytest.approx(0.0368063, abs=1e-7)
    assert learning_rate(N, N, ETA0) == pytest.approx(0.1 / math.e, rel=1e-15)
    assert_allclose(learning_rate(np.arange(3), 2, 0.5),
                    [0.5, 0.5 * math.exp(-0.5), 0.5 * math.exp(-1.0)], rtol=1e-15)


# -- eqs. 4-5: Gaussian neighbourhood ------------------------------------------------------
def test_neighborhood_centre_of_3x3():
    s = 2.0
    side, diag = math.exp(-1 / (2 * s * s)), math.exp(-2 / (2 * s * s))
    expected = np.array([[diag, side, diag],
                         [side, 1.0, side],
                         [diag, side, diag]])
    h = neighborhood(3, 3, (1, 1), s)
    assert h.shape == (3, 3)
    assert h[1, 1] == 1.0
    assert_allclose(h, expected, rtol=1e-15)


def test_neighborhood_corner_of_2x4():
    s = 1.5
    d2 = np.array([[0, 1, 4, 9],
                   [1, 2, 5, 10]])  # squared lattice distances to (0, 0), eq. 5
    expected = np.array([[math.exp(-d / (2 * s * s)) for d in row] for row in d2])
    h = neighborhood(2, 4, (0, 0), s)
    assert_allclose(h, expected, rtol=1e-15)
    assert h[0, 0] == 1.0
    assert h[0, 1] == pytest.approx(math.exp(-1 / 4.5), rel=1e-15)
    assert h[1, 3] == pytest.approx(math.exp(-10 / 4.5), rel=1e-15)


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
    h = neighborhood(2, 3, (0, 1), SIGMA0)
    expected = W + ETA0 * h[..., None] * (X[0] - W)
    assert_allclose(som.weights_, expected, rtol=1e-14, atol=0)
    # Centred on unit 4 instead, the weights would differ.
    h3 = neighborhood(2, 3, (1, 1), SIGMA0)
    assert not np.allclose(som.weights_, W + ETA0 * h3[..., None] * (X[0] - W))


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
    from socm.encoding import task_inputs
    from socm.scenario import load_scenario

    X = task_inputs(load_scenario("paper"))
    som = SelfOrganizingMap(8, 8, random_state=0).fit(X)
    assert som.qe_history_.shape == (40,)
    assert som.qe_history_[-1] < som.qe_history_[0]
    assert som.qe_history_[-1] < 0.1
