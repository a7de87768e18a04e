"""SelfOrganizingMap: MiniSom cross-check, scikit-learn contract, determinism, validation."""

from __future__ import annotations

import math
import subprocess
import sys
import warnings

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

import socm
from socm.core.encoding import task_inputs
from socm.core.som import SelfOrganizingMap, tau1

minisom = pytest.importorskip("minisom")


@pytest.fixture(scope="module")
def paper_X():
    return task_inputs(socm.load_scenario("paper"))


def run_minisom(X, W0, order, iterations, sigma0=5.0, eta0=0.1):
    """The same run in MiniSom 2.3.6, with the paper's schedules (eqs. 6, 7, 9)."""
    rows, cols, dim = W0.shape
    t1 = tau1(iterations, sigma0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "sigma might be too high" on small lattices
        m = minisom.MiniSom(rows, cols, dim, sigma=sigma0, learning_rate=eta0,
                            decay_function=lambda lr, t, N: lr * math.exp(-t / N))
    m._sigma_decay_function = lambda s, t, N: s * math.exp(-t / t1)
    m._weights = W0.copy()
    for n, i in enumerate(order):
        m.update(X[i], m.winner(X[i]), n, iterations)
    return m


# -- (a) the same training as MiniSom ------------------------------------------------------
@pytest.mark.parametrize(
    ("rows", "cols", "dataset", "seed"),
    [(8, 8, "paper", 3), (8, 8, "paper", 11), (5, 7, "random", 3), (7, 5, "random", 8)],
)
def test_training_matches_minisom(paper_X, rows, cols, dataset, seed):
    X = paper_X if dataset == "paper" else np.random.default_rng(seed).random((40, 6))
    N = 2000
    som = SelfOrganizingMap(rows, cols, iterations=N, random_state=seed)
    W0, order = som.initial_state(*X.shape)
    assert W0.shape == (rows, cols, X.shape[1])
    assert order.shape == (N,)
    som.fit(X, initial_weights=W0, order=order)
    m = run_minisom(X, W0, order, N)
    assert_allclose(som.weights_, m.get_weights(), rtol=0, atol=1e-9)
    # fit draws the very same initial state from random_state.
    plain = SelfOrganizingMap(rows, cols, iterations=N, random_state=seed).fit(X)
    assert_array_equal(plain.weights_, som.weights_)
    # The map measures agree with MiniSom's, on the training data and on new points.
    new = np.random.default_rng(100 + seed).random((300, X.shape[1]))
    new /= np.linalg.norm(new, axis=1, keepdims=True) if dataset == "paper" else 1.0
    for data in (X, new):
        assert som.quantization_error(data) == pytest.approx(m.quantization_error(data),
                                                             rel=1e-12)
        assert som.topographic_error(data) == m.topographic_error(data)
    assert_array_equal(som.predict(X), [np.ravel_multi_index(m.winner(x), (rows, cols))
                                        for x in X])


def test_topographic_error_agrees_with_minisom_when_nonzero():
    # A map trained for only 20 steps is still folded: TE > 0.
    rng = np.random.default_rng(0)
    X = rng.random((60, 3))
    som = SelfOrganizingMap(6, 4, iterations=20, random_state=2)
    W0, order = som.initial_state(*X.shape)
    som.fit(X, initial_weights=W0, order=order)
    m = run_minisom(X, W0, order, 20)
    assert_allclose(som.weights_, m.get_weights(), rtol=0, atol=1e-12)
    te = som.topographic_error(X)
    assert te > 0
    assert te == m.topographic_error(X)
    assert som.quantization_error(X) == pytest.approx(m.quantization_error(X), rel=1e-12)


# -- (b) the scikit-learn estimator contract ----------------------------------------------
def test_check_estimator_passes():
    from sklearn.utils.estimator_checks import check_estimator

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "does not inherit from BaseEstimator", SkipTest
        results = check_estimator(SelfOrganizingMap(rows=4, cols=3, iterations=200),
                                  on_fail=None)
    failed = [(r["check_name"], repr(r["exception"])) for r in results
              if r["status"] == "failed"]
    assert failed == []
    passed = [r["check_name"] for r in results if r["status"] == "passed"]
    assert len(passed) >= 40
    for name in ("check_estimators_unfitted", "check_fit2d_predict1d",
                 "check_transformer_data_not_an_array", "check_fit_idempotent",
                 "check_n_features_in", "check_parameters_default_constructible"):
        assert name in passed


@pytest.mark.slow
def test_importing_socm_does_not_import_sklearn():
    code = ("import sys, socm, socm.som, socm.model, socm.modelfile; "
            "socm.SelfOrganizingMap(2, 2, iterations=5).fit([[0.0, 1.0], [1.0, 0.0]]); "
            "print('sklearn' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == "False"


def test_not_fitted_error_is_also_sklearns():
    from sklearn.exceptions import NotFittedError as SkNotFitted

    som = SelfOrganizingMap(2, 2)
    for method in (som.predict, som.transform, som.quantization_error, som.topographic_error):
        with pytest.raises(socm.NotFittedError, match="not fitted yet; call fit first") as info:
            method(np.ones((1, 2)))
        assert isinstance(info.value, SkNotFitted)
        assert isinstance(info.value, ValueError)
        assert isinstance(info.value, AttributeError)


def test_sklearn_clone_and_params():
    from sklearn.base import clone

    som = SelfOrganizingMap(rows=3, cols=2, iterations=10, sigma0=2.5, random_state=4)
    assert som.get_params() == {"rows": 3, "cols": 2, "iterations": 10, "sigma0": 2.5,
                                "eta0": 0.1, "qe_interval": 50, "random_state": 4,
                                "algorithm": "online"}
    twin = clone(som)
    assert twin is not som and twin.get_params() == som.get_params()
    assert som.set_params(eta0=0.5) is som and som.eta0 == 0.5
    with pytest.raises(ValueError, match="invalid parameter 'radius' for SelfOrganizingMap"):
        som.set_params(radius=3)
    assert repr(SelfOrganizingMap(2, 2)) == (
        "SelfOrganizingMap(rows=2, cols=2, iterations=2000, sigma0=5.0, eta0=0.1, "
        "qe_interval=50, random_state=None, algorithm='online')")


# -- (c) determinism, chunking, predict, validation ----------------------------------------
def test_same_seed_same_weights_and_different_seeds_differ(paper_X):
    a = SelfOrganizingMap(8, 8, random_state=5).fit(paper_X)
    b = SelfOrganizingMap(8, 8, random_state=5).fit(paper_X)
    c = SelfOrganizingMap(8, 8, random_state=6).fit(paper_X)
    assert np.array_equal(a.weights_, b.weights_)
    assert np.array_equal(a.qe_history_, b.qe_history_)
    assert not np.array_equal(a.weights_, c.weights_)
    assert np.abs(a.weights_ - c.weights_).max() > 0.1
    # Refitting the same estimator gives the same weights again.
    first = a.weights_.copy()
    assert np.array_equal(a.fit(paper_X).weights_, first)


@pytest.mark.parametrize("iterations", [2000, 150, 250, 1])
def test_fitting_in_chunks_is_bit_identical(paper_X, iterations):
    calls = []
    chunked = SelfOrganizingMap(8, 8, iterations=iterations, qe_interval=7, random_state=9)
    chunked.fit(paper_X, progress=lambda done, total: calls.append((done, total)))
    whole = SelfOrganizingMap(8, 8, iterations=iterations, qe_interval=7,
                              random_state=9).fit(paper_X)
    assert np.array_equal(chunked.weights_, whole.weights_)
    assert np.array_equal(chunked.qe_history_, whole.qe_history_)
    assert calls[-1] == (iterations, iterations)
    assert len(calls) == math.ceil(iterations / max(1, iterations // 100))
    done = [d for d, _ in calls]
    assert done == sorted(done) and len(set(done)) == len(done)
    assert {t for _, t in calls} == {iterations}


def test_predict_is_argmin_of_transform(paper_X):
    som = SelfOrganizingMap(8, 8, random_state=1).fit(paper_X)
    Q = np.random.default_rng(3).random((500, 23))
    for data in (paper_X, Q):
        d = som.transform(data)
        assert d.shape == (len(data), 64)
        assert_array_equal(som.predict(data), np.argmin(d, axis=1))
        assert_allclose(d, np.linalg.norm(data[:, None, :] - som.codebook_[None], axis=2),
                        rtol=1e-14)
    assert_array_equal(som.fit_transform(paper_X), som.transform(paper_X))
    assert som.codebook_.shape == (64, 23)
    assert_array_equal(som.codebook_[9], som.weights_[1, 1])


def test_unset_lattice_is_sized_by_equation_1():
    X = np.random.default_rng(0).random((10, 13))  # Obs = 130 -> 8 x 8
    som = SelfOrganizingMap(iterations=10, random_state=0).fit(X)
    assert som.weights_.shape == (8, 8, 13)
    assert som.n_features_in_ == 13


def test_initial_weights_are_uniform_in_unit_interval():
    W, order = SelfOrganizingMap(8, 8, iterations=500, random_state=0).initial_state(10, 23)
    assert W.shape == (8, 8, 23)
    assert W.min() >= 0 and W.max() < 1
    assert order.shape == (500,) and order.min() >= 0 and order.max() <= 9
    assert set(order.tolist()) == set(range(10))


X4 = np.random.default_rng(0).random((5, 4))


@pytest.mark.parametrize(
    ("params", "message"),
    [
        ({"sigma0": 1.0}, "sigma0: must be a number > 1, got 1.0"),
        ({"sigma0": 0.5}, "sigma0: must be a number > 1, got 0.5"),
        ({"sigma0": float("inf")}, "sigma0: must be a finite number, got inf"),
        ({"sigma0": "5"}, "sigma0: must be a number > 1, got '5'"),
        ({"eta0": 0}, "eta0: must be a number in (0, 1], got 0"),
        ({"eta0": 1.5}, "eta0: must be a number in (0, 1], got 1.5"),
        ({"eta0": -0.1}, "eta0: must be a number in (0, 1], got -0.1"),
        ({"rows": 3, "cols": None}, "give both rows and cols, or neither"),
        ({"rows": None, "cols": 3}, "give both rows and cols, or neither"),
        ({"rows": 0}, "rows: must be None or an integer in [1, 1000], got 0"),
        ({"rows": 1001}, "rows: must be None or an integer in [1, 1000], got 1001"),
        ({"cols": 2.5}, "cols: must be None or an integer in [1, 1000], got 2.5"),
        ({"rows": True}, "rows: must be None or an integer in [1, 1000], got True"),
        ({"iterations": 0}, "iterations: must be an integer in [1, 100000000], got 0"),
        ({"qe_interval": -1}, "qe_interval: must be an integer >= 0, got -1"),
    ],
)
def test_parameter_validation(params, message):
    kwargs = {"rows": 2, "cols": 3, "iterations": 10, **params}
    som = SelfOrganizingMap(**kwargs)
    assert som.get_params() == {**som.get_params(), **params}  # stored untouched
    with pytest.raises(ValueError) as info:
        som.fit(X4)
    assert message in str(info.value)
    assert not hasattr(som, "weights_")


def test_eta0_of_one_is_allowed():
    som = SelfOrganizingMap(2, 3, iterations=3, eta0=1).fit(X4)
    assert som.weights_.shape == (2, 3, 4)


def test_wrong_initial_weights_shape():
    som = SelfOrganizingMap(2, 3, iterations=10)
    with pytest.raises(ValueError, match=r"initial_weights must have shape \(2, 3, 4\), "
                                         r"got \(3, 2, 4\)"):
        som.fit(X4, initial_weights=np.zeros((3, 2, 4)))
    with pytest.raises(ValueError, match=r"got \(6, 4\)"):
        som.fit(X4, initial_weights=np.zeros((6, 4)))


@pytest.mark.parametrize(
    "order",
    [list(range(5)) * 2 + [0],  # too long
     [0] * 9,  # too short
     [0] * 9 + [5],  # index past the last sample
     [0] * 9 + [-1],  # negative index
     [0.0] * 10,  # not integers
     [[0] * 10]],  # wrong shape
)
def test_bad_order(order):
    som = SelfOrganizingMap(2, 3, iterations=10)
    with pytest.raises(ValueError, match=r"order must hold 10 integer indices in \[0, 5\)"):
        som.fit(X4, order=order)


def test_good_order_is_used():
    W = np.random.default_rng(1).random((2, 3, 4))
    a = SelfOrganizingMap(2, 3, iterations=10).fit(X4, initial_weights=W, order=[4] * 10)
    b = SelfOrganizingMap(2, 3, iterations=10).fit(X4, initial_weights=W,
                                                  order=np.full(10, 4, dtype=np.int32))
    c = SelfOrganizingMap(2, 3, iterations=10).fit(X4, initial_weights=W, order=[3] * 10)
    assert np.array_equal(a.weights_, b.weights_)
    assert not np.array_equal(a.weights_, c.weights_)


def test_input_validation_messages():
    som = SelfOrganizingMap(2, 3, iterations=10, random_state=0).fit(X4)
    with pytest.raises(ValueError, match="Reshape your data"):
        som.predict(X4[0])
    with pytest.raises(ValueError, match="X has 3 features, but SelfOrganizingMap is "
                                         "expecting 4 features as input"):
        som.transform(X4[:, :3])
    bad = X4.copy()
    bad[1, 2] = np.nan
    with pytest.raises(ValueError, match="Input X contains NaN or infinity"):
        som.predict(bad)
    with pytest.raises(ValueError, match="Input X contains NaN or infinity"):
        SelfOrganizingMap(2, 3, iterations=10).fit(np.where(bad == bad, bad, np.inf))
    with pytest.raises(ValueError, match=r"Found array with 0 sample\(s\)"):
        SelfOrganizingMap(2, 3, iterations=10).fit(np.zeros((0, 4)))
    with pytest.raises(ValueError, match="Complex data not supported"):
        SelfOrganizingMap(2, 3, iterations=10).fit(X4 + 1j)
    # Lists work like arrays.
    assert_array_equal(som.predict(X4.tolist()), som.predict(X4))
