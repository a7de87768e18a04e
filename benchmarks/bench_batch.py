"""Batch SOM training speed: socm's batch map against other implementations.

Run:  python benchmarks/bench_batch.py [--quick] [--repeat 5]

The full run takes about 15 minutes on 2 cores (MiniSom's one run about 7),
``--quick`` about 20 seconds.

Data: 200,000 x 32 points from 50 Gaussian blobs (seeded NumPy generator), a
50 x 50 lattice, 5 epochs (``--quick``: 20,000 x 32 on 20 x 20). Every
implementation starts from the same initial weights (socm's ``initial_state``)
and, where the library allows it, follows the same schedule: Kohonen's batch
map with a Gaussian neighbourhood, ``sigma(e) = sigma0 exp(-e / tau1)``,
``tau1 = epochs / ln(sigma0)``, ``sigma0`` = a fifth of the lattice side.

Rows (time = median of ``--repeat`` runs after a warm-up, except where it says
"1 run": those are too slow to repeat):

- socm: ``SelfOrganizingMap(algorithm="batch", qe_interval=0)`` (no QE
  recording, as the others do not record it either);
- plain NumPy: the batch rule written directly (chunked ``X @ W.T`` + argmin,
  ``np.bincount`` sums, a units x units neighbourhood matrix);
- MiniSom 2.3.6 ``train_batch_offline`` (Kohonen's batch map, one sample at a
  time in Python), with learning rate 1 (so its blend with the old weights is
  the pure batch rule) and our sigma schedule: 1 run;
- XPySom, IntraSOM, TorchSOM if importable (else "skipped: <why>"). XPySom is
  a batch map in float32, given our schedule exactly (sigmaN = 1, std_coeff =
  1). IntraSOM is a batch map (SOM Toolbox style) that rounds its codebook to 6
  decimals; it is run one epoch per call so it gets our radius per epoch.

QE is the mean distance of the data to their BMU (eq. 10), the same function
for every row; "max |dW|" is the largest weight difference to socm's map.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import math
import time
import warnings

import numpy as np

from socm.core._kernels.nearest import blas_nearest_units
from socm.core.som import SelfOrganizingMap, sigma, tau1


def make_data(n: int, dim: int, blobs: int = 50, seed: int = 2024) -> np.ndarray:
    rng = np.random.default_rng(seed)
    centers = rng.random((blobs, dim))
    return centers[rng.integers(0, blobs, n)] + 0.05 * rng.standard_normal((n, dim))


def bmus(X: np.ndarray, W: np.ndarray) -> np.ndarray:
    """Every input's BMU as the batch map finds them (blocked BLAS products)."""
    W = np.asarray(W, dtype=np.float64).reshape(-1, X.shape[1])
    return blas_nearest_units(X, np.ascontiguousarray(W.T), np.einsum("ud,ud->u", W, W))


def qe(X: np.ndarray, W: np.ndarray) -> float:
    W = np.asarray(W, dtype=np.float64).reshape(-1, X.shape[1])
    return float(np.linalg.norm(X - W[bmus(X, W)], axis=1).mean())


def timed(fn, repeat: int) -> tuple[float, object]:
    """Median seconds of ``repeat`` runs after a warm-up (``repeat`` = 1: one run, no
    warm-up), and the last result."""
    if repeat > 1:
        fn()
    times, result = [], None
    for _ in range(repeat):
        start = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - start)
    return float(np.median(times)), result


# -- implementations: each returns the trained weights (rows, cols, dim) --------------------
def socm_batch(X, W0, epochs, sigma0):
    rows, cols, _ = W0.shape
    som = SelfOrganizingMap(rows, cols, iterations=epochs, sigma0=sigma0, qe_interval=0,
                            algorithm="batch")
    return som.fit(X, initial_weights=W0).weights_


def numpy_batch(X, W0, epochs, sigma0, chunk=4096):
    """Kohonen's batch map in plain NumPy, straight from the formulas."""
    rows, cols, dim = W0.shape
    units = rows * cols
    W = W0.reshape(units, dim).copy()
    r, c = np.divmod(np.arange(units), cols)
    lattice_d2 = (r[:, None] - r[None, :]) ** 2 + (c[:, None] - c[None, :]) ** 2
    for e in range(epochs):
        s = sigma0 * math.exp(-e / tau1(epochs, sigma0))
        wsq = (W * W).sum(axis=1)
        bmu = np.concatenate([np.argmin(wsq - 2.0 * X[i:i + chunk] @ W.T, axis=1)
                              for i in range(0, len(X), chunk)])
        counts = np.bincount(bmu, minlength=units)
        sums = np.stack([np.bincount(bmu, weights=X[:, k], minlength=units)
                         for k in range(dim)], axis=1)
        H = np.exp(-lattice_d2 / (2.0 * s * s))
        den = H @ counts
        W = np.where(den[:, None] > 0, (H @ sums) / np.maximum(den, 1e-300)[:, None], W)
    return W.reshape(rows, cols, dim)


def minisom_batch(X, W0, epochs, sigma0):
    from minisom import MiniSom

    rows, cols, dim = W0.shape
    t1 = tau1(epochs, sigma0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m = MiniSom(rows, cols, dim, sigma=sigma0, learning_rate=1.0,
                    decay_function=lambda lr, t, n: lr)
    m._sigma_decay_function = lambda s, t, n: s * math.exp(-t / t1)
    m._weights = W0.copy()
    m.train_batch_offline(X, epochs)
    return m.get_weights()


def xpysom_batch(X, W0, epochs, sigma0):
    with contextlib.redirect_stdout(io.StringIO()):  # "CuPy could not be imported"
        from xpysom import XPySom

    rows, cols, dim = W0.shape
    m = XPySom(rows, cols, dim, sigma=sigma0, sigmaN=1.0, learning_rate=1.0,
               learning_rateN=1.0, decay_function="exponential", std_coeff=1.0, xp=np)
    m._weights = W0.copy()
    m.train(X, epochs)
    return np.asarray(m.get_weights(), dtype=np.float64)


def intrasom_batch(X, W0, epochs, sigma0, faster=False):
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        from intrasom import SOMFactory

        rows, cols, dim = W0.shape
        som = SOMFactory.build(X, mapsize=(cols, rows), mapshape="planar", lattice="rect",
                               normalization=None, initialization="random",
                               neighborhood="gaussian", training="batch", faster=faster)
    # What its train() sets before calling _batchtrain (rough phase, no bootstrap).
    som.bootstrap, som.actual_train, som.history_plot = False, "Rough", False

    def train():
        som.codebook.matrix = W0.reshape(rows * cols, dim).copy()
        with contextlib.redirect_stderr(io.StringIO()):  # its progress bar
            for e in range(epochs):
                s = float(sigma(e, epochs, sigma0))
                som._batchtrain(1, s, s, njob=-1, shared_memory=False)
        return som.codebook.matrix.reshape(rows, cols, dim)

    return train


def torchsom_available():
    import torchsom  # noqa: F401  (needs torch, which this benchmark does not install)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="20,000 x 32 on 20 x 20")
    parser.add_argument("--repeat", type=int, default=5, help="runs per median")
    args = parser.parse_args()
    n, side = (20_000, 20) if args.quick else (200_000, 50)
    dim, epochs, sigma0 = 32, 5, side / 5
    X = make_data(n, dim)
    W0 = SelfOrganizingMap(side, side, iterations=epochs, random_state=0).initial_state(n, dim)[0]
    print(f"data {n:,} x {dim} (50 blobs), lattice {side} x {side}, {epochs} epochs, "
          f"sigma0 = {sigma0:g}; QE of the initial weights {qe(X, W0):.4f}")
    repeat = max(1, args.repeat)

    ours, W_ours = timed(lambda: socm_batch(X, W0, epochs, sigma0), repeat)
    bmu_pass, _ = timed(lambda: bmus(X, W0), repeat)
    rows = [("socm batch (float64)", ours, W_ours, f"median of {repeat}")]

    def add(name, fn, runs):
        try:
            seconds, W = timed(fn, runs)
        except ImportError as exc:
            print(f"{name}: skipped: {exc}")
            return
        rows.append((name, seconds, W, "1 run" if runs == 1 else f"median of {runs}"))

    add("plain NumPy batch (float64)", lambda: numpy_batch(X, W0, epochs, sigma0), repeat)
    add("MiniSom 2.3.6 train_batch_offline", lambda: minisom_batch(X, W0, epochs, sigma0), 1)
    add("XPySom batch (float32)", lambda: xpysom_batch(X, W0, epochs, sigma0), repeat)
    for faster in (False, True):
        try:
            train = intrasom_batch(X, W0, epochs, sigma0, faster=faster)
        except ImportError as exc:
            print(f"IntraSOM: skipped: {exc}")
            break
        add(f"IntraSOM batch (faster={faster})", train, max(1, min(repeat, 3)))
    try:
        torchsom_available()
    except ImportError as exc:
        print(f"TorchSOM: skipped: {exc} (torch is not installed by this benchmark)")

    print(f"\n{'implementation':36} {'time':>10} {'runs':>12} {'QE':>8} {'max |dW|':>9} "
          f"{'ratio':>8}")
    for name, seconds, W, runs in rows:
        diff = float(np.abs(np.asarray(W) - W_ours).max())
        print(f"{name:36} {seconds:9.3f}s {runs:>12} {qe(X, W):8.4f} {diff:9.1e} "
              f"{seconds / ours:7.1f}x")
    print(f"\nsocm per epoch: {ours / epochs * 1e3:.1f} ms (of which one BMU search, "
          f"chunked BLAS + argmin: {bmu_pass * 1e3:.1f} ms)")


if __name__ == "__main__":
    main()
