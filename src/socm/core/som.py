"""The Kohonen map of the paper (section II.A-C, equations 1 and 3-10).

:class:`SelfOrganizingMap` is a general SOM with the paper's schedules, trained
online (the paper's rule) or as Kohonen's batch map, written to the
scikit-learn estimator contract (parameters stored untouched by
the constructor, ``fit`` returns ``self``, fitted attributes end in ``_``)
without importing scikit-learn.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable
from numbers import Integral, Real
from typing import TYPE_CHECKING, Any, cast

import numpy as np
from numpy.typing import ArrayLike

from ._arrays import F64, I64
from ._lazy import lazy_module
from .errors import ParameterError
from .nearest import best_units, distances
from .params import MAX_ITERATIONS, MAX_SIDE, Constraint, Interval, Options, ParamsMixin
from .sparse import Matrix, SparseRows, kernel_rows

if TYPE_CHECKING:
    from ._kernels import batch as _batch_kernels
    from ._kernels import nearest as _nearest_kernels
    from ._kernels import training as _training_kernels
else:
    _training_kernels = lazy_module("socm.core._kernels.training")
    _batch_kernels = lazy_module("socm.core._kernels.batch")
    _nearest_kernels = lazy_module("socm.core._kernels.nearest")

__all__ = [
    "NotFittedError",
    "RandomState",
    "SelfOrganizingMap",
    "lattice_shape",
    "sigma",
    "tau1",
]


#: Training rules: the paper's online updates, or Kohonen's batch map.
ALGORITHMS = ("online", "batch")
#: What ``random_state`` may be: a seed, a generator, or None (fresh entropy).
RandomState = int | np.random.Generator | np.random.SeedSequence | None
RANDOM_STATE: list[Constraint] = [None, Interval(Integral, 0, None), np.random.Generator,
                                  np.random.SeedSequence]
#: Weight entries updated at once by the batch map (a block of dimensions x all units).
_BLOCK_ENTRIES = 1 << 22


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


def sigma(n: ArrayLike, iterations: int, sigma0: float) -> F64 | np.float64:
    """Neighbourhood radius ``sigma(n) = sigma0 exp(-n / tau1)`` (eq. 6), for each
    iteration ``n`` (one number for one iteration)."""
    radius: F64 = sigma0 * np.exp(-np.asarray(n, dtype=float) / tau1(iterations, sigma0))
    return radius


class NotFittedError(ValueError, AttributeError):
    """A method that needs a fitted map was called before ``fit``.

    When scikit-learn is loaded, the error raised is also an instance of
    ``sklearn.exceptions.NotFittedError`` (see :func:`_not_fitted`).
    """


_SKLEARN_NOT_FITTED: dict[type, type[NotFittedError]] = {}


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
        both = cast(type[NotFittedError],  # (type() makes a subclass of both bases)
                    type("NotFittedError", (NotFittedError, base),
                         {"__module__": __name__, "__qualname__": "NotFittedError"}))
        _SKLEARN_NOT_FITTED[base] = both
    return both(message)


def _as_matrix(X: ArrayLike | SparseRows, name: str = "X") -> Matrix:
    """Validate a 2-D finite float matrix at the boundary (scikit-learn's wording).

    :class:`~socm.core.sparse.SparseRows` (what :class:`~socm.SOCM` passes) is
    taken as it is.
    """
    if isinstance(X, SparseRows):
        return X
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


class SelfOrganizingMap(ParamsMixin):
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
        A view of the dimension-major (n_features, units) array training fills.
    qe_history_ : ndarray
        Quantization error (eq. 10) after iterations ``qe_interval``,
        ``2 qe_interval``, ..., and ``N``.
    n_features_in_ : int
    """

    weights_: F64
    qe_history_: F64
    n_features_in_: int
    _wT: F64
    _wT_of: F64

    def __init__(self, rows: int | None = None, cols: int | None = None, iterations: int = 2000,
                 sigma0: float = 5.0, eta0: float = 0.1, qe_interval: int = 50,
                 random_state: RandomState = None, algorithm: str = "online") -> None:
        self.rows = rows
        self.cols = cols
        self.iterations = iterations
        self.sigma0 = sigma0
        self.eta0 = eta0
        self.qe_interval = qe_interval
        self.random_state = random_state
        self.algorithm = algorithm

    _parameter_constraints = {
        "rows": [None, Interval(Integral, 1, MAX_SIDE)],
        "cols": [None, Interval(Integral, 1, MAX_SIDE)],
        "iterations": [Interval(Integral, 1, MAX_ITERATIONS)],
        "sigma0": [Interval(Real, 1, None, closed="neither")],  # tau1 = N / log(sigma0)
        "eta0": [Interval(Real, 0, 1, closed="right")],
        "qe_interval": [Interval(Integral, 0, None)],
        "random_state": RANDOM_STATE,
        "algorithm": [Options(ALGORITHMS)],
    }

    def __sklearn_tags__(self) -> Any:  # scikit-learn's Tags (scikit-learn has no types)
        # Only scikit-learn's own tooling calls this, so the import stays optional.
        from sklearn.utils import Tags, TargetTags, TransformerTags

        return Tags(estimator_type=None, target_tags=TargetTags(required=False),
                    transformer_tags=TransformerTags())

    def __sklearn_is_fitted__(self) -> bool:
        return hasattr(self, "weights_")

    # -- training ----------------------------------------------------------------------
    def _check_params(self, n_samples: int, n_features: int) -> tuple[int, int]:
        self._validate_params()
        if (self.rows is None) != (self.cols is None):
            raise ParameterError("give both rows and cols, or neither (to size the lattice by "
                                 "eq. 1)", ("rows",), code="invalid_input")
        if self.rows is None or self.cols is None:
            return lattice_shape(n_samples * n_features)
        return int(self.rows), int(self.cols)

    def initial_state(self, n_samples: int, n_features: int) -> tuple[F64, I64]:
        """The weights and input order that ``fit`` draws from ``random_state``.

        Weights are uniform in [0, 1) (section II.A), drawn unit by unit (the
        C order of shape (rows, cols, n_features)); the order holds one
        uniformly random input index per iteration. The weights come back as a
        (rows, cols, n_features) view of a dimension-major array, the layout
        training works in, drawn a block of units at a time so no second copy
        is ever held.
        """
        rows, cols = self._check_params(n_samples, n_features)
        rng = np.random.default_rng(self.random_state)
        units = rows * cols
        WT = np.empty((n_features, units))
        step = max(1, _BLOCK_ENTRIES // n_features)
        for start in range(0, units, step):  # the same stream as one draw of all units
            stop = min(units, start + step)
            WT[:, start:stop] = rng.random((stop - start, n_features)).T
        order = rng.integers(0, n_samples, size=self.iterations)
        return _as_lattice(WT, rows, cols), order

    def fit(self, X: ArrayLike | SparseRows, y: object = None,
            initial_weights: ArrayLike | None = None, order: ArrayLike | None = None,
            progress: Callable[[int, int], None] | None = None) -> SelfOrganizingMap:
        """Train for ``iterations`` online steps, or batch epochs (see ``algorithm``).

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
        y : ignored
        initial_weights : array of shape (rows, cols, n_features), optional
            Start from these weights instead of drawing them (they are copied,
            never trained in place).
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
        WT = _dimension_major(weights)
        if initial_weights is not None:
            initial_weights = np.asarray(initial_weights, dtype=np.float64)
            if initial_weights.shape != weights.shape:
                raise ValueError(f"initial_weights must have shape {weights.shape}, "
                                 f"got {initial_weights.shape}")
            WT = np.array(initial_weights.reshape(-1, n_features).T, order="C")
        if order is not None:
            order = np.asarray(order)
            if (order.shape != drawn.shape or not np.issubdtype(order.dtype, np.integer)
                    or order.min() < 0 or order.max() >= n_samples):
                raise ValueError(f"order must hold {self.iterations} integer indices in "
                                 f"[0, {n_samples})")
            drawn = order
        rows, cols = weights.shape[:2]
        if self.algorithm == "batch":
            qe = self._fit_batch(X, WT, rows, cols, progress)
        else:
            qe = self._fit_online(X, WT, rows, cols, drawn, progress)
        self.weights_ = _as_lattice(WT, rows, cols)
        self._wT, self._wT_of = WT, self.weights_
        self.qe_history_ = qe
        self.n_features_in_ = n_features
        return self

    def _fit_online(self, X: Matrix, WT: F64, rows: int, cols: int, order: I64,
                    progress: Callable[[int, int], None] | None) -> F64:
        """The paper's rule, eqs. 3-9, in place on ``WT``; returns the QE history.

        Sparse inputs (large ones) are trained from their dense rows, and their QE
        is recorded between chunks of training, from the sparse kernel's BMUs and
        exact distances to them: the compiled loop's own recording compares every
        input with every unit in every dimension, which at 10,000 tasks costs
        more than the training.
        """
        sparse = X if isinstance(X, SparseRows) else None
        # every update touches every dimension: dense rows
        dense = X.toarray() if isinstance(X, SparseRows) else X
        N = self.iterations
        interval = self.qe_interval
        qe = np.empty(math.ceil(N / interval) if interval else 0)
        order = np.ascontiguousarray(order, dtype=np.int64)
        t1 = tau1(N, float(self.sigma0))
        reports = set(range(max(1, N // 100), N, max(1, N // 100))) if progress else set()
        records = set(range(interval, N, interval)) if sparse is not None and interval else set()
        start = 0
        for stop in sorted(reports | records | {N}):
            _training_kernels.train_online(WT, rows, cols, dense, order, start, stop, N,
                                           float(self.sigma0), float(self.eta0), t1,
                                           0 if sparse is not None else interval, qe)
            if sparse is not None and interval and (stop in records or stop == N):
                bmu = best_units(sparse, WT, _squared_norms(WT))
                qe[math.ceil(stop / interval) - 1] = _batch_kernels.mean_distance_to(
                    *kernel_rows(sparse), WT, bmu)
            if progress is not None and (stop in reports or stop == N):
                progress(stop, N)
            start = stop
        return qe

    def _fit_batch(self, X: Matrix, WT: F64, rows: int, cols: int,
                   progress: Callable[[int, int], None] | None) -> F64:
        """Kohonen's batch map, ``iterations`` epochs, in place on ``WT`` (see the class
        docstring); returns the QE history.

        The Gaussian of a squared lattice distance is a product of a row and a
        column factor, so the neighbourhood sums over all units are two small
        products, ``Hr (S as rows x cols x dims) Hc``, not a units x units
        matrix. They are taken a block of dimensions at a time, so no copy of
        the codebook is held. The BMUs found for the next epoch also give the
        quantization error of the weights just set.
        """
        dim, units = WT.shape
        N, interval = self.iterations, self.qe_interval
        Q = kernel_rows(X)
        grid = (np.arange(rows), np.arange(cols))
        step = max(1, _BLOCK_ENTRIES // units)
        qe: list[float] = []
        bmu = _batch_bmus(X, WT)
        for e in range(N):
            two_s2 = 2.0 * float(sigma(e, N, float(self.sigma0))) ** 2  # eq. 6
            Hr, Hc = (np.exp(-np.subtract.outer(k, k) ** 2 / two_s2) for k in grid)  # eq. 4
            counts = np.bincount(bmu, minlength=units).astype(np.float64)
            den = Hr @ counts.reshape(rows, cols) @ Hc
            updated = den >= np.finfo(np.float64).tiny  # the others keep their weights
            for k0 in range(0, dim, step):
                k1 = min(dim, k0 + step)
                sums = _batch_kernels.unit_sums(*Q, bmu, units, k0, k1)
                num = Hc @ (Hr @ sums.reshape(rows, cols * (k1 - k0))).reshape(rows, cols,
                                                                                k1 - k0)
                block = _as_lattice(WT[k0:k1], rows, cols)
                block[updated] = num[updated] / den[updated][:, None]
            record = interval > 0 and ((e + 1) % interval == 0 or e + 1 == N)
            if e + 1 < N or record:
                bmu = _batch_bmus(X, WT)
            if record:
                qe.append(_batch_kernels.mean_distance_to(*Q, WT, bmu))
            if progress is not None:
                progress(e + 1, N)
        return np.array(qe, dtype=np.float64)

    # -- using a fitted map ------------------------------------------------------------
    def _fitted_matrix(self, X: ArrayLike | SparseRows) -> Matrix:
        if not hasattr(self, "weights_"):
            raise _not_fitted(f"this {type(self).__name__} is not fitted yet; call fit first")
        X = _as_matrix(X)
        if X.shape[1] != self.n_features_in_:
            raise ValueError(f"X has {X.shape[1]} features, but {type(self).__name__} is "
                             f"expecting {self.n_features_in_} features as input")
        return X

    @property
    def codebook_(self) -> F64:
        """The weights as a (units, n_features) matrix, units in row-major order."""
        return self.weights_.reshape(-1, self.weights_.shape[-1])

    def _codebook_T(self) -> F64:
        """The dimension-major codebook (dim, units), as the kernels read it: the array
        training filled, or a copy when ``weights_`` was set by hand."""
        if getattr(self, "_wT_of", None) is not self.weights_:
            self._wT, self._wT_of = _dimension_major(self.weights_), self.weights_
        return self._wT

    def _squared_norms(self) -> F64:
        """``||w_u||^2`` of every unit."""
        return _squared_norms(self._codebook_T())

    def transform(self, X: ArrayLike | SparseRows) -> F64:
        """Euclidean distance of each sample to every unit, shape (n_samples, units)."""
        X = self._fitted_matrix(X)
        return distances(X, self._codebook_T())

    def fit_transform(self, X: ArrayLike | SparseRows, y: object = None, **fit_params: Any
                      ) -> F64:
        return self.fit(X, **fit_params).transform(X)

    def predict(self, X: ArrayLike | SparseRows) -> I64:
        """Flat (row-major) index of each sample's best-matching unit (eq. 3)."""
        X = self._fitted_matrix(X)
        return best_units(X, self._codebook_T(), self._squared_norms())

    def quantization_error(self, X: ArrayLike | SparseRows) -> float:
        """Mean distance of the samples to their BMU weights (eq. 10)."""
        X = self._fitted_matrix(X)
        WT = self._codebook_T()
        if isinstance(X, SparseRows):  # BMUs from the sparse kernel, then exact distances
            bmu = best_units(X, WT, self._squared_norms())
            return float(_batch_kernels.mean_distance_to(*kernel_rows(X), WT, bmu))
        return float(_training_kernels.mean_quantization_error(WT, X))

    def topographic_error(self, X: ArrayLike | SparseRows) -> float:
        """Share of samples whose two best units are not lattice neighbours (8-neighbourhood)."""
        X = self._fitted_matrix(X)
        if self.codebook_.shape[0] < 2:
            return float("nan")
        best2 = best_units(X, self._codebook_T(), self._squared_norms(), k=2)
        r, c = np.divmod(best2, self.weights_.shape[1])
        apart = np.maximum(np.abs(r[:, 0] - r[:, 1]), np.abs(c[:, 0] - c[:, 1])) > 1
        return float(apart.mean())


def _as_lattice(WT: F64, rows: int, cols: int) -> F64:
    """A dimension-major block ``WT`` (dims, units) seen as (rows, cols, dims), no copy."""
    return WT.T.reshape(rows, cols, WT.shape[0])


def _dimension_major(weights: F64) -> F64:
    """(rows, cols, dim) weights as a C-ordered (dim, units) array: the array itself
    when ``weights`` is already a view of one, a copy otherwise."""
    return np.ascontiguousarray(weights.reshape(-1, weights.shape[-1]).T)


def _batch_bmus(X: Matrix, WT: F64) -> I64:
    """All inputs' BMUs for the batch map: blocked BLAS products for dense inputs, the
    sparse kernel for sparse ones (each the faster there)."""
    wsq = _squared_norms(WT)
    if isinstance(X, SparseRows):
        return best_units(X, WT, wsq)
    return _nearest_kernels.blas_nearest_units(X, WT, wsq)


def _squared_norms(WT: F64) -> F64:
    """``||w_u||^2`` of every unit, summed as NumPy sums a unit-major row (so near-ties
    between units break as they always have), a block of units at a time."""
    dim, units = WT.shape
    out = np.empty(units)
    step = max(1, _BLOCK_ENTRIES // max(dim, 1))
    for start in range(0, units, step):
        block = np.ascontiguousarray(WT[:, start:start + step].T)
        out[start:start + step] = np.einsum("ud,ud->u", block, block)
    return out
