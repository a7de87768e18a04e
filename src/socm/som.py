"""The Kohonen map of the paper (section II.A-C, equations 1 and 3-10).

:class:`SelfOrganizingMap` is a general SOM with the paper's schedules, trained
online (the paper's rule) or as Kohonen's batch map, written to the
scikit-learn estimator contract (parameters stored untouched by
the constructor, ``fit`` returns ``self``, fitted attributes end in ``_``)
without importing scikit-learn.
"""

from __future__ import annotations

import inspect
import math
import sys
from collections.abc import Callable

import numpy as np

from . import _kernels

__all__ = [
    "NotFittedError",
    "SelfOrganizingMap",
    "lattice_shape",
    "sigma",
    "tau1",
]


#: Training rules: the paper's online updates, or Kohonen's batch map.
ALGORITHMS = ("online", "batch")


def lattice_shape(observations: int) -> tuple[int, int]:
    """Square lattice from the sizing rule ``M = 5 sqrt(Obs)`` (eq. 1), rounded up.

    For the paper, ``Obs`` = 10 tasks x 13 features = 130, ``M`` ~ 57 units,
    rounded up to the square 8 x 8 = 64.
    """
    if observations < 1:
        raise ValueError(f"observations must be >= 1, got {observations}")
    side = math.ceil(math.sqrt(5.0 * math.sqrt(observations)))
    return side, side


def tau1(iterations: int, sigma0: float) -> float:
    """Time constant of the neighbourhood radius, ``tau1 = N / log(sigma0)`` (eq. 7)."""
    return iterations / math.log(sigma0)


def sigma(n, iterations: int, sigma0: float):
    """Neighbourhood radius ``sigma(n) = sigma0 exp(-n / tau1)`` (eq. 6)."""
    return sigma0 * np.exp(-np.asarray(n, dtype=float) / tau1(iterations, sigma0))


class NotFittedError(ValueError, AttributeError):
    """A method that needs a fitted map was called before ``fit``.

    When scikit-learn is loaded, the error raised is also an instance of
    ``sklearn.exceptions.NotFittedError`` (see :func:`_not_fitted`).
    """


_SKLEARN_NOT_FITTED: dict[type, type] = {}


def _not_fitted(message: str) -> NotFittedError:
    """A :class:`NotFittedError`, also scikit-learn's when scikit-learn is loaded.

    scikit-learn is never imported here: if it is not in ``sys.modules``,
    nothing can be catching its exception class.
    """
    sk = sys.modules.get("sklearn.exceptions")
    base = getattr(sk, "NotFittedError", None)
    if base is None or issubclass(NotFittedError, base):
        return NotFittedError(message)
    both = _SKLEARN_NOT_FITTED.get(base)
    if both is None:
        both = type("NotFittedError", (NotFittedError, base),
                    {"__module__": __name__, "__qualname__": "NotFittedError"})
        _SKLEARN_NOT_FITTED[base] = both
    return both(message)


def _as_matrix(X, name: str = "X") -> np.ndarray:
    """Validate a 2-D finite float matrix at the boundary (scikit-learn's wording)."""
    if hasattr(X, "toarray") or type(X).__module__.startswith("scipy.sparse"):
        raise TypeError("sparse input is not supported; pass a dense array (X.toarray())")
    X = np.asarray(X)  # first, so array-likes never meet NumPy functions directly
    if np.iscomplexobj(X):
        raise ValueError("Complex data not supported")
    X = X.astype(np.float64, copy=False)
    if X.ndim != 2:
        raise ValueError(f"Expected 2D array, got {X.ndim}D array instead: {name} must have "
                         "shape (n_samples, n_features). Reshape your data with "
                         "X.reshape(-1, 1) for a single feature or X.reshape(1, -1) for a "
                         "single sample")
    if X.shape[0] < 1:
        raise ValueError(f"Found array with 0 sample(s) (shape={X.shape}) while a minimum of "
                         "1 is required.")
    if X.shape[1] < 1:
        raise ValueError(f"Found array with 0 feature(s) (shape={X.shape}) while a minimum of "
                         "1 is required.")
    if not np.isfinite(X).all():
        raise ValueError(f"Input {name} contains NaN or infinity.")
    return np.ascontiguousarray(X)


class SelfOrganizingMap:
    """Kohonen map with the paper's schedules, trained online or as a batch map.

    Parameters
    ----------
    rows, cols : int or None
        Lattice size. ``None`` sizes a square lattice from ``n_samples x
        n_features`` observations by eq. 1. (:class:`~socm.SOCM` counts tasks x
        features instead, the paper's ``Obs``: 10 x 13 -> 8 x 8.)
    iterations : int
        ``N``: the number of online updates (one random input each), or with
        ``algorithm="batch"`` the number of epochs (full passes over the data).
    sigma0 : float
        Initial neighbourhood radius (> 1, since ``tau1 = N / log(sigma0)``).
    eta0 : float
        Initial learning rate, in (0, 1]. Unused by the batch map (validated all
        the same).
    qe_interval : int
        Record the quantization error every ``qe_interval`` iterations (epochs
        for the batch map) and after the last; 0 records nothing.
    random_state : int, numpy.random.Generator or None
        Seed of the generator that draws the initial weights and the input order.
    algorithm : {"online", "batch"}
        ``"online"`` (default): the paper's rule, eqs. 3-9, one input per
        iteration. ``"batch"``: Kohonen's batch map ("Essentials of the
        self-organizing map", Neural Networks 37, 2013): in epoch ``e`` every
        input's BMU is found with the current weights, then every unit is set
        to the neighbourhood-weighted mean of the inputs,
        ``w_u = sum_i h(u, bmu_i) x_i / sum_i h(u, bmu_i)``, with the Gaussian
        ``h`` of eq. 4 at ``sigma(e)`` (eq. 6, ``N`` = epochs). There is no
        learning rate; a unit whose denominator is 0 (or underflows below the
        smallest normal float) keeps its weights. The initial weights are the
        online ones for the same seed.

    Attributes
    ----------
    weights_ : ndarray of shape (rows, cols, n_features)
    qe_history_ : ndarray
        Quantization error (eq. 10) after iterations ``qe_interval``,
        ``2 qe_interval``, ..., and ``N``.
    n_features_in_ : int
    """

    def __init__(self, rows=None, cols=None, iterations=2000, sigma0=5.0, eta0=0.1,
                 qe_interval=50, random_state=None, algorithm="online"):
        self.rows = rows
        self.cols = cols
        self.iterations = iterations
        self.sigma0 = sigma0
        self.eta0 = eta0
        self.qe_interval = qe_interval
        self.random_state = random_state
        self.algorithm = algorithm

    # -- scikit-learn parameter protocol ------------------------------------------------
    @classmethod
    def _param_names(cls) -> list[str]:
        return [p for p in inspect.signature(cls.__init__).parameters if p != "self"]

    def get_params(self, deep: bool = True) -> dict:
        return {name: getattr(self, name) for name in self._param_names()}

    def set_params(self, **params) -> SelfOrganizingMap:
        valid = self._param_names()
        for name, value in params.items():
            if name not in valid:
                raise ValueError(f"Invalid parameter {name!r} for {type(self).__name__}; "
                                 f"valid parameters: {', '.join(valid)}")
            setattr(self, name, value)
        return self

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.get_params().items())
        return f"{type(self).__name__}({args})"

    def __sklearn_tags__(self):
        # Only scikit-learn's own tooling calls this, so the import stays optional.
        from sklearn.utils import Tags, TargetTags, TransformerTags

        return Tags(estimator_type=None, target_tags=TargetTags(required=False),
                    transformer_tags=TransformerTags())

    def __sklearn_is_fitted__(self) -> bool:
        return hasattr(self, "weights_")

    # -- training ----------------------------------------------------------------------
    def _check_params(self, n_samples: int, n_features: int) -> tuple[int, int]:
        if (self.rows is None) != (self.cols is None):
            raise ValueError("give both rows and cols, or neither (to size the lattice by eq. 1)")
        if self.rows is None:
            rows, cols = lattice_shape(n_samples * n_features)
        else:
            rows, cols = self.rows, self.cols
        for name, value, low in (("rows", rows, 1), ("cols", cols, 1),
                                 ("iterations", self.iterations, 1),
                                 ("qe_interval", self.qe_interval, 0)):
            if not isinstance(value, int | np.integer) or isinstance(value, bool) or value < low:
                raise ValueError(f"{name} must be an integer >= {low}, got {value!r}")
        if not (isinstance(self.sigma0, int | float) and math.isfinite(self.sigma0)
                and self.sigma0 > 1):
            raise ValueError(f"sigma0 must be a number > 1 (tau1 = N / log(sigma0)), "
                             f"got {self.sigma0!r}")
        if not (isinstance(self.eta0, int | float) and 0 < self.eta0 <= 1):
            raise ValueError(f"eta0 must be a number in (0, 1], got {self.eta0!r}")
        if not (isinstance(self.algorithm, str) and self.algorithm in ALGORITHMS):
            raise ValueError(f"algorithm must be 'online' or 'batch', got {self.algorithm!r}")
        return int(rows), int(cols)

    def initial_state(self, n_samples: int, n_features: int) -> tuple[np.ndarray, np.ndarray]:
        """The weights and input order that ``fit`` draws from ``random_state``.

        Weights are uniform in [0, 1) (section II.A); the order holds one
        uniformly random input index per iteration.
        """
        rows, cols = self._check_params(n_samples, n_features)
        rng = np.random.default_rng(self.random_state)
        weights = rng.random((rows, cols, n_features))
        order = rng.integers(0, n_samples, size=self.iterations)
        return weights, order

    def fit(self, X, y=None, initial_weights=None, order=None,
            progress: Callable[[int, int], None] | None = None) -> SelfOrganizingMap:
        """Train for ``iterations`` online steps, or batch epochs (see ``algorithm``).

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
        y : ignored
        initial_weights : array of shape (rows, cols, n_features), optional
            Start from these weights instead of drawing them.
        order : sequence of int, optional
            The input index used at each iteration (length ``iterations``),
            instead of drawing it; with ``initial_weights`` this fixes the run
            completely, for cross-checks against another implementation.
            Online only: the batch map uses every input in every epoch.
        progress : callable(done, total), optional
            Called as training advances (for progress bars).
        """
        X = _as_matrix(X)
        n_samples, n_features = X.shape
        weights, drawn = self.initial_state(n_samples, n_features)
        if order is not None and self.algorithm == "batch":
            raise ValueError("order is for algorithm='online'; the batch map uses every "
                             "input in every epoch")
        if initial_weights is not None:
            initial_weights = np.asarray(initial_weights, dtype=np.float64)
            if initial_weights.shape != weights.shape:
                raise ValueError(f"initial_weights must have shape {weights.shape}, "
                                 f"got {initial_weights.shape}")
            weights = initial_weights
        if order is not None:
            order = np.asarray(order)
            if (order.shape != drawn.shape or not np.issubdtype(order.dtype, np.integer)
                    or order.min() < 0 or order.max() >= n_samples):
                raise ValueError(f"order must hold {self.iterations} integer indices in "
                                 f"[0, {n_samples})")
            drawn = order
        if self.algorithm == "batch":
            return self._fit_batch(X, weights, progress)
        rows, cols = weights.shape[:2]
        N = self.iterations
        # A copy, always: for one feature the transpose is already contiguous, and the
        # caller's initial_weights would be trained in place.
        wT = np.array(weights.reshape(rows * cols, n_features).T, order="C")
        interval = self.qe_interval
        qe = np.empty(math.ceil(N / interval) if interval else 0)
        order = np.ascontiguousarray(drawn, dtype=np.int64)
        t1 = tau1(N, float(self.sigma0))
        chunk = N if progress is None else max(1, N // 100)
        for start in range(0, N, chunk):
            stop = min(N, start + chunk)
            _kernels.train_online(wT, rows, cols, X, order, start, stop, N,
                                  float(self.sigma0), float(self.eta0), t1, interval, qe)
            if progress is not None:
                progress(stop, N)
        self.weights_ = np.ascontiguousarray(wT.T).reshape(rows, cols, n_features)
        self.qe_history_ = qe
        self.n_features_in_ = n_features
        return self

    def _fit_batch(self, X, weights, progress) -> SelfOrganizingMap:
        """Kohonen's batch map, ``iterations`` epochs (see the class docstring).

        The Gaussian of a squared lattice distance is a product of a row and a
        column factor, so the neighbourhood sums over all units are two small
        products, ``Hr (S as rows x cols x dim) Hc``, not a units x units matrix.
        The BMUs found for the next epoch also give the quantization error of
        the weights just set.
        """
        rows, cols, dim = weights.shape
        N, interval = self.iterations, self.qe_interval
        W = np.array(weights, dtype=np.float64).reshape(rows * cols, dim)
        grid = (np.arange(rows), np.arange(cols))
        qe = []
        bmu = _kernels.nearest_units(X, W)
        for e in range(N):
            two_s2 = 2.0 * float(sigma(e, N, float(self.sigma0))) ** 2  # eq. 6
            Hr, Hc = (np.exp(-np.subtract.outer(k, k) ** 2 / two_s2) for k in grid)  # eq. 4
            sums, counts = _kernels.unit_sums(X, bmu, rows * cols)
            num = Hc @ (Hr @ sums.reshape(rows, cols * dim)).reshape(rows, cols, dim)
            den = Hr @ counts.reshape(rows, cols) @ Hc
            updated = den >= np.finfo(np.float64).tiny  # the others keep their weights
            W.reshape(rows, cols, dim)[updated] = num[updated] / den[updated][:, None]
            record = interval > 0 and ((e + 1) % interval == 0 or e + 1 == N)
            if e + 1 < N or record:
                bmu = _kernels.nearest_units(X, W)
            if record:
                qe.append(_kernels.mean_distance_to(X, W, bmu))
            if progress is not None:
                progress(e + 1, N)
        self.weights_ = W.reshape(rows, cols, dim)
        self.qe_history_ = np.array(qe, dtype=np.float64)
        self.n_features_in_ = dim
        return self

    # -- using a fitted map ------------------------------------------------------------
    def _fitted_matrix(self, X) -> np.ndarray:
        if not hasattr(self, "weights_"):
            raise _not_fitted(f"this {type(self).__name__} is not fitted yet; call fit first")
        X = _as_matrix(X)
        if X.shape[1] != self.n_features_in_:
            raise ValueError(f"X has {X.shape[1]} features, but {type(self).__name__} is "
                             f"expecting {self.n_features_in_} features as input")
        return X

    @property
    def codebook_(self) -> np.ndarray:
        """The weights as a (units, n_features) matrix, units in row-major order."""
        return self.weights_.reshape(-1, self.weights_.shape[-1])

    def transform(self, X) -> np.ndarray:
        """Euclidean distance of each sample to every unit, shape (n_samples, units)."""
        X = self._fitted_matrix(X)
        diff = X[:, None, :] - self.codebook_[None, :, :]
        return np.sqrt(np.einsum("nud,nud->nu", diff, diff))

    def fit_transform(self, X, y=None, **fit_params) -> np.ndarray:
        return self.fit(X, **fit_params).transform(X)

    def predict(self, X) -> np.ndarray:
        """Flat (row-major) index of each sample's best-matching unit (eq. 3)."""
        X = self._fitted_matrix(X)
        W = self.codebook_
        return _kernels.best_units(X, np.ascontiguousarray(W.T), np.einsum("ud,ud->u", W, W),
                                   False)

    def quantization_error(self, X) -> float:
        """Mean distance of the samples to their BMU weights (eq. 10)."""
        X = self._fitted_matrix(X)
        return float(_kernels.mean_quantization_error(np.ascontiguousarray(self.codebook_.T), X))

    def topographic_error(self, X) -> float:
        """Share of samples whose two best units are not lattice neighbours (8-neighbourhood)."""
        d = self.transform(X)
        if d.shape[1] < 2:
            return float("nan")
        best2 = np.argsort(d, axis=1, kind="stable")[:, :2]
        r, c = np.divmod(best2, self.weights_.shape[1])
        apart = np.maximum(np.abs(r[:, 0] - r[:, 1]), np.abs(c[:, 0] - c[:, 1])) > 1
        return float(apart.mean())
