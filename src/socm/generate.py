"""Random heterogeneous scenarios, for evaluation at any size.

Requirements and capabilities are Bernoulli(``density``) per feature. Robots
share a common base pattern: each of a robot's features is copied from the
base with probability ``overlap`` and drawn on its own otherwise, so
``overlap=0`` gives independent robots and ``overlap=1`` identical ones. Every
task requires at least one feature and every robot has at least one. With
``weighted``, each present entry gets a weight in [0.1, 1] (two decimals).
"""

from __future__ import annotations

import numpy as np

from .errors import InputError
from .scenario import Scenario

__all__ = ["generate_matrices", "generate_scenario", "random_requirements"]

_GROUPS = ("sensor", "actuator", "descriptor")


def _check(name: str, value, low, high=None) -> None:
    ok = isinstance(value, int | float) and not isinstance(value, bool) and value >= low
    if not ok or (high is not None and value > high):
        bound = f"in [{low}, {high}]" if high is not None else f">= {low}"
        raise InputError(f"{name} must be {bound}, got {value!r}")


def _at_least_one(M: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    empty = np.flatnonzero(~M.any(axis=1))
    M[empty, rng.integers(0, M.shape[1], size=len(empty))] = True
    return M


def _weights(M: np.ndarray, rng: np.random.Generator, weighted: bool) -> np.ndarray:
    if not weighted:
        return M.astype(np.float64)
    return np.where(M, np.round(rng.uniform(0.1, 1.0, size=M.shape), 2), 0.0)


def random_requirements(n: int, features: int, density: float = 0.3,
                        weighted: bool = False, seed=None) -> np.ndarray:
    """``n`` random requirement rows (n x features), each with at least one feature."""
    rng = np.random.default_rng(seed)
    return _weights(_at_least_one(rng.random((n, features)) < density, rng), rng, weighted)


def generate_matrices(tasks: int, features: int, robots: int, density: float = 0.3,
                      overlap: float = 0.3, weighted: bool = False, seed=0
                      ) -> tuple[np.ndarray, np.ndarray]:
    """Requirement (tasks x features) and capability (robots x features) weights."""
    for name, value, low in (("tasks", tasks, 1), ("features", features, 1),
                             ("robots", robots, 1)):
        _check(name, value, low)
    _check("density", density, 0.0, 1.0)
    _check("overlap", overlap, 0.0, 1.0)
    rng = np.random.default_rng(seed)
    base = rng.random(features) < density
    own = rng.random((robots, features)) < density
    shared = rng.random((robots, features)) < overlap
    caps = _at_least_one(np.where(shared, base, own), rng)
    reqs = _at_least_one(rng.random((tasks, features)) < density, rng)
    return _weights(reqs, rng, weighted), _weights(caps, rng, weighted)


def _entries(names: list[str], row: np.ndarray, weighted: bool):
    nz = np.flatnonzero(row)
    if weighted:
        return {names[j]: float(row[j]) for j in nz}
    return [names[j] for j in nz]


def generate_scenario(tasks: int, features: int, robots: int, density: float = 0.3,
                      overlap: float = 0.3, weighted: bool = False, seed=0,
                      name: str | None = None) -> Scenario:
    """A valid random scenario; the same arguments give the same scenario.

    Parameters
    ----------
    tasks, features, robots : int
        Sizes (up to 10,000 tasks, 500 features and 1,000 robots in seconds).
    density : float
        Probability that a task requires, or a robot has, a given feature.
    overlap : float
        Probability that a robot's feature is copied from the shared base pattern.
    weighted : bool
        Weights in [0.1, 1] instead of 1.
    seed : int or None
    """
    R, C = generate_matrices(tasks, features, robots, density, overlap, weighted, seed)
    fw, tw, rw = len(str(features - 1)), len(str(tasks - 1)), len(str(robots - 1))
    fnames = [f"f{j:0{fw}d}" for j in range(features)]
    data = {
        "name": name or f"generated-t{tasks}-f{features}-r{robots}-s{seed}",
        "features": [{"name": n, "group": _GROUPS[j * 3 // features]}
                     for j, n in enumerate(fnames)],
        "tasks": [{"id": f"T{i:0{tw}d}", "requires": _entries(fnames, R[i], weighted)}
                  for i in range(tasks)],
        "robots": [{"name": f"R{i:0{rw}d}", "capabilities": _entries(fnames, C[i], weighted)}
                   for i in range(robots)],
    }
    return Scenario.model_validate(data)
