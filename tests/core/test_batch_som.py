"""The batch map (``algorithm="batch"``): the rule by hand and against a plain
NumPy implementation, QE, determinism, validation, the model file and the CLI."""

from __future__ import annotations

import json
import math
import re
import warnings

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from socm import SOCM
from socm.cli import main
from socm.core.som import SelfOrganizingMap


def reference_batch(X, W0, iterations, sigma0):
    """Kohonen's batch map, straight from the formulas: full distance matrix,
    units x units neighbourhood matrix. Returns the weights and the QE after
    every epoch."""
    rows, cols, dim = W0.shape
    pos = np.array([(r, c) for r in range(rows) for c in range(cols)], dtype=float)
    lattice_d2 = ((pos[:, None, :] - pos[None, :, :]) ** 2).sum(axis=2)
    W = W0.reshape(rows * cols, dim).copy()
    t1 = iterations / math.log(sigma0)
    qe = []
    for e in range(iterations):
        s = sigma0 * math.exp(-e / t1)
        bmu = np.argmin(((X[:, None, :] - W[None, :, :]) ** 2).sum(axis=2), axis=1)
        H = np.exp(-lattice_d2 / (2 * s * s))[:, bmu]  # h(u, bmu_i), units x samples
        W = (H @ X) / H.sum(axis=1, keepdims=True)
        qe.append(np.sqrt(((X[:, None, :] - W[None, :, :]) ** 2).sum(axis=2)).min(axis=1)
                  .mean())
    return W.reshape(rows, cols, dim), np.array(qe)


def blobs(seed, n=600, centers=6, dim=4, spread=0.03):
    rng = np.random.default_rng(seed)
    C = rng.random((centers, dim))
    return C[rng.integers(0, centers, n)] + spread * rng.standard_normal((n, dim))


# -- the rule ---------------------------------------------------------------------------
def test_one_batch_step_by_hand():
    # 1 x 3 lattice, units at columns 0, 1, 2; sigma(0) = sigma0 = 2, so
    # h(d) = exp(-d^2 / 8): h(0) = 1, h(1) = a, h(2) = b.
    W0 = np.array([[[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]]])
    X = np.array([[0.0, 0.1],   # BMU 0
                  [0.5, 0.0],   # tie between units 0 and 1 (0.25 each): the lowest, 0
                  [1.1, 0.0],   # BMU 1
                  [2.0, 0.3]])  # BMU 2
    som = SelfOrganizingMap(1, 3, iterations=1, sigma0=2.0, algorithm="batch")
    som.fit(X, initial_weights=W0)
    a, b = math.exp(-1 / 8), math.exp(-4 / 8)
    expected = np.array([
        [(0.5 + 1.1 * a + 2.0 * b) / (2 + a + b), (0.1 + 0.3 * b) / (2 + a + b)],
        [(0.5 * a + 1.1 + 2.0 * a) / (3 * a + 1), (0.1 * a + 0.3 * a) / (3 * a + 1)],
        [(0.5 * b + 1.1 * a + 2.0) / (2 * b + a + 1), (0.1 * b + 0.3) / (2 * b + a + 1)],
    ])
    assert_allclose(som.weights_[0], expected, rtol=1e-14, atol=0)
    assert_allclose(som.weights_[0], [[0.7692137, 0.0808131], [0.9064430, 0.0967785],
                                      [1.0576483, 0.1165066]], atol=5e-8)
    assert_array_equal(W0[0, 1], [1.0, 0.0])  # the given weights are not modified
    # One record (after the last epoch): the QE of the final weights.
    assert som.qe_history_.shape == (1,)
    assert som.qe_history_[0] == pytest.approx(som.quantization_error(X), rel=1e-14)


def test_a_unit_whose_denominator_underflows_keeps_its_weights():
    # All inputs map to unit 0 of a 1 x 60 lattice; at sigma = 1.01 the Gaussian
    # of a lattice distance >= 40 is exactly 0.0 in double precision.
    W0 = np.arange(60.0).reshape(1, 60, 1)
    X = np.array([[0.0], [0.1]])
    som = SelfOrganizingMap(1, 60, iterations=1, sigma0=1.01, algorithm="batch")
    som.fit(X, initial_weights=W0)
    assert math.exp(-40**2 / (2 * 1.01**2)) == 0.0
    assert_allclose(som.weights_[0, :30, 0], 0.05, rtol=1e-13)  # h cancels: the mean
    assert_array_equal(som.weights_[0, 40:, 0], np.arange(40.0, 60.0))
    assert np.isfinite(som.weights_).all()


@pytest.mark.parametrize(("rows", "cols", "sigma0", "seed"),
                         [(4, 5, 3.0, 0), (5, 4, 2.0, 1), (1, 7, 4.0, 2), (6, 1, 1.5, 3)])
def test_matches_a_plain_numpy_batch_map(rows, cols, sigma0, seed):
    X = np.random.default_rng(seed).random((200, 3))
    som = SelfOrganizingMap(rows, cols, iterations=3, sigma0=sigma0, qe_interval=1,
                            random_state=seed, algorithm="batch").fit(X)
    W0 = som.initial_state(*X.shape)[0]
    W, qe = reference_batch(X, W0, 3, sigma0)
    assert not np.allclose(W, W0, atol=0.01)
    assert_allclose(som.weights_, W, rtol=0, atol=1e-12)
    assert_allclose(som.qe_history_, qe, rtol=1e-12)
    assert som.weights_.shape == (rows, cols, 3) and som.n_features_in_ == 3


def test_quantization_error_decreases_on_clustered_data():
    X = blobs(7)
    som = SelfOrganizingMap(6, 6, iterations=12, qe_interval=1, random_state=0,
                            algorithm="batch").fit(X)
    qe = som.qe_history_
    assert qe.shape == (12,)
    assert np.all(np.diff(qe) < 0)
    assert qe[-1] < 0.2 * qe[0]
    assert qe[-1] == pytest.approx(som.quantization_error(X), rel=1e-12)
    # Better than the random initial weights; within twice the noise floor
    # (mean norm of the 4-D blob noise: 0.03 x 1.88); and every blob has its own
    # unit within 0.2 of its centre (the centres are >= 0.59 apart).
    start = SelfOrganizingMap(6, 6, iterations=1, random_state=0).initial_state(*X.shape)[0]
    initial_qe = np.sqrt(((X[:, None] - start.reshape(-1, 4)[None]) ** 2).sum(-1)).min(1).mean()
    assert qe[-1] < 0.5 * initial_qe
    assert qe[-1] < 2 * 0.03 * 1.88
    centers = np.random.default_rng(7).random((6, 4))
    gaps = np.linalg.norm(centers[:, None] - som.codebook_[None], axis=2)
    assert gaps.min(axis=1).max() < 0.2
    assert len(set(gaps.argmin(axis=1).tolist())) == 6


# -- determinism --------------------------------------------------------------------------
def test_same_seed_same_bits_and_the_online_initial_weights():
    X = blobs(3, n=2500, dim=5)
    a = SelfOrganizingMap(7, 6, iterations=8, qe_interval=2, random_state=4,
                          algorithm="batch").fit(X)
    b = SelfOrganizingMap(7, 6, iterations=8, qe_interval=2, random_state=4,
                          algorithm="batch").fit(X)
    c = SelfOrganizingMap(7, 6, iterations=8, qe_interval=2, random_state=5,
                          algorithm="batch").fit(X)
    assert_array_equal(a.weights_, b.weights_)
    assert_array_equal(a.qe_history_, b.qe_history_)
    assert np.abs(a.weights_ - c.weights_).max() > 0.05
    first = a.weights_.copy()
    assert_array_equal(a.fit(X).weights_, first)  # refitting: the same again
    # The initial weights are the online map's for the same seed.
    W0 = SelfOrganizingMap(7, 6, iterations=8, random_state=4).initial_state(*X.shape)[0]
    given = SelfOrganizingMap(7, 6, iterations=8, qe_interval=2,
                              algorithm="batch").fit(X, initial_weights=W0)
    assert_array_equal(given.weights_, first)


def test_progress_is_reported_per_epoch():
    calls = []
    SelfOrganizingMap(3, 3, iterations=4, algorithm="batch", random_state=0).fit(
        blobs(0, n=50), progress=lambda done, total: calls.append((done, total)))
    assert calls == [(1, 4), (2, 4), (3, 4), (4, 4)]


@pytest.mark.parametrize(("iterations", "interval", "length"),
                         [(10, 3, 4), (10, 5, 2), (10, 1, 10), (10, 0, 0), (1, 50, 1),
                          (7, 7, 1), (7, 8, 1)])
def test_qe_history_length(iterations, interval, length):
    X = blobs(1, n=80)
    som = SelfOrganizingMap(3, 4, iterations=iterations, qe_interval=interval, random_state=2,
                            algorithm="batch").fit(X)
    assert som.qe_history_.shape == (length,)
    if length:
        assert som.qe_history_[-1] == pytest.approx(som.quantization_error(X), rel=1e-12)


# -- validation and the estimator contract --------------------------------------------------
def test_order_is_rejected_and_initial_weights_checked():
    X = blobs(0, n=20)
    som = SelfOrganizingMap(2, 3, iterations=5, algorithm="batch")
    with pytest.raises(ValueError, match="order is for algorithm='online'; the batch map "
                                         "uses every input in every epoch"):
        som.fit(X, order=np.zeros(5, dtype=int))
    with pytest.raises(ValueError, match=r"initial_weights must have shape \(2, 3, 4\)"):
        som.fit(X, initial_weights=np.zeros((3, 2, 4)))
    assert not hasattr(som, "weights_")


@pytest.mark.parametrize("value", ["fast", "Batch", None, 1])
def test_unknown_algorithm(value):
    som = SelfOrganizingMap(2, 3, iterations=5, algorithm=value)
    assert som.get_params()["algorithm"] == value  # stored untouched
    expected = (f"algorithm: must be one of online, batch, got {value!r}" if isinstance(value, str)
                else "algorithm: must be one of online, batch, got ")
    with pytest.raises(ValueError, match=re.escape(expected)) as info:
        som.fit(blobs(0, n=20))
    assert info.value.code == ("invalid_choice" if isinstance(value, str) else "wrong_type")
    assert not hasattr(som, "weights_")


@pytest.mark.slow
def test_parameters_and_check_estimator_with_batch():
    from sklearn.base import clone
    from sklearn.utils.estimator_checks import check_estimator

    som = SelfOrganizingMap(4, 3, iterations=5, algorithm="batch")
    assert SelfOrganizingMap().get_params()["algorithm"] == "online"
    assert clone(som).get_params() == som.get_params()
    assert som.get_params()["algorithm"] == "batch"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        results = check_estimator(som, on_fail=None)
    assert [(r["check_name"], repr(r["exception"])) for r in results
            if r["status"] == "failed"] == []
    assert sum(r["status"] == "passed" for r in results) >= 40


# -- the model, its file and the command line ----------------------------------------------
def test_socm_batch_model_saves_and_loads(cwd):
    model = SOCM(iterations=20, random_state=1, algorithm="batch").fit("paper")
    assert model.map_.algorithm == "batch"
    assert model.get_params()["algorithm"] == "batch"
    model.save("b.npz")
    loaded = SOCM.load("b.npz")
    assert loaded.algorithm == "batch" and loaded.map_.algorithm == "batch"
    assert loaded.get_params() == model.get_params()
    assert_array_equal(loaded.map_.weights_, model.map_.weights_)
    assert_array_equal(loaded.domains_, model.domains_)
    online = SOCM(iterations=20, random_state=1).fit("paper")
    assert np.abs(online.map_.weights_ - model.map_.weights_).max() > 0.01


def test_model_file_without_algorithm_loads_as_online(cwd):
    SOCM(iterations=50, random_state=0).fit("paper").save("m.npz")
    with np.load("m.npz", allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files}
    params = json.loads(str(arrays["params"]))
    del params["algorithm"]  # as written before the batch map existed
    arrays["params"] = np.array(json.dumps(params, sort_keys=True))
    np.savez_compressed("old.npz", **arrays)
    old = SOCM.load("old.npz")
    assert old.algorithm == "online" and old.map_.algorithm == "online"
    assert_array_equal(old.map_.weights_, SOCM.load("m.npz").map_.weights_)


def test_cli_trains_a_batch_map_and_allocates(cwd, capsys):
    assert main(["train", "paper", "-o", "m.npz", "--algorithm", "batch",
                 "--iterations", "20"]) == 0
    out, err = capsys.readouterr()
    assert err == ""
    assert re.search(r"algorithm\s*│\s*batch\s*│", out)
    assert re.search(r"iterations\s*│\s*20\s*│", out)
    model = SOCM.load("m.npz")
    assert model.algorithm == "batch"
    assert model.get_params()["iterations"] == 20
    same = SOCM(iterations=20, random_state=0, algorithm="batch").fit("paper")
    assert_array_equal(model.map_.weights_, same.map_.weights_)
    assert main(["allocate", "m.npz", "--task", "Door", "--json"]) == 0
    out, err = capsys.readouterr()
    answer = json.loads(out)
    assert err == ""
    assert answer["robot"] in {"Robot #1", "Robot #2", "Robot #3"}
    assert answer["robot"] == same.allocate(task="Door").robot
    assert answer["nearest_task"] == "Door"


def test_cli_default_is_online_and_bad_algorithm_is_a_usage_error(cwd, capsys):
    assert main(["train", "paper", "-o", "o.npz", "--iterations", "100"]) == 0
    assert re.search(r"algorithm\s*│\s*online\s*│", capsys.readouterr().out)
    assert SOCM.load("o.npz").algorithm == "online"
    assert main(["train", "paper", "-o", "x.npz", "--algorithm", "fast"]) == 2
    out, err = capsys.readouterr()
    assert "'fast' is not one of 'online', 'batch'" in err
    assert not (cwd / "x.npz").exists()
