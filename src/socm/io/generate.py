"""Random heterogeneous scenarios, for evaluation at any size, and random MRTA instances
of the Sadcher benchmark's kind (:func:`generate_instance`).

Requirements and capabilities are Bernoulli(``density``) per feature. Robots
share a common base pattern: each of a robot's features is copied from the
base with probability ``overlap`` and drawn on its own otherwise, so
``overlap=0`` gives independent robots and ``overlap=1`` identical ones. Every
task requires at least one feature and every robot has at least one (an empty
row gets one feature at random; the base pattern too, so ``overlap=1`` gives
identical robots even at ``density=0``). With ``weighted``, each present entry
gets a weight drawn uniformly from 0.10, 0.11, ..., 1.00; a feature copied from
the base copies its weight too.
"""

from __future__ import annotations

from numbers import Integral, Real

import numpy as np

from ..core._arrays import F64, Bools
from ..core.errors import InputError
from ..core.scenario import Scenario
from ..core.som import RandomState
from .mrta import MRTAInstance

__all__ = ["generate_instance", "generate_matrices", "generate_scenario",
           "random_requirements"]

_GROUPS = ("sensor", "actuator", "descriptor")


def _check_size(name: str, value: int, low: int = 1) -> None:
    if not isinstance(value, Integral) or isinstance(value, bool) or value < low:
        raise InputError(f"{name} must be an integer >= {low}, got {value!r}")


def _check_share(name: str, value: float) -> None:
    # `not 0 <= value <= 1` also rejects nan.
    if not isinstance(value, Real) or isinstance(value, bool) or not 0 <= value <= 1:
        raise InputError(f"{name} must be a number in [0, 1], got {value!r}")


def _at_least_one(M: Bools, rng: np.random.Generator) -> Bools:
    empty = np.flatnonzero(~M.any(axis=1))
    M[empty, rng.integers(0, M.shape[1], size=len(empty))] = True
    return M


def _weights(M: Bools, rng: np.random.Generator, weighted: bool) -> F64:
    if not weighted:
        return M.astype(np.float64)
    # k / 100 is the float nearest to the two-decimal number, as a file would hold it.
    return np.where(M, rng.integers(10, 101, size=M.shape) / 100, 0.0)


def random_requirements(n: int, features: int, density: float = 0.3,
                        weighted: bool = False, seed: RandomState = None) -> F64:
    """``n`` random requirement rows (n x features), each with at least one feature."""
    _check_size("n", n, 0)
    _check_size("features", features)
    _check_share("density", density)
    rng = np.random.default_rng(seed)
    return _weights(_at_least_one(rng.random((n, features)) < density, rng), rng, weighted)


def generate_matrices(tasks: int, features: int, robots: int, density: float = 0.3,
                      overlap: float = 0.3, weighted: bool = False, seed: RandomState = 0
                      ) -> tuple[F64, F64]:
    """Requirement (tasks x features) and capability (robots x features) weights."""
    for name, value in (("tasks", tasks), ("features", features), ("robots", robots)):
        _check_size(name, value)
    _check_share("density", density)
    _check_share("overlap", overlap)
    # Independent streams, so the tasks do not change with the number of robots.
    rng, task_rng = np.random.default_rng(seed).spawn(2)
    base = _at_least_one(rng.random((1, features)) < density, rng)
    own = rng.random((robots, features)) < density
    shared = rng.random((robots, features)) < overlap
    caps = _at_least_one(np.where(shared, base, own), rng)
    reqs = _at_least_one(task_rng.random((tasks, features)) < density, task_rng)
    R = _weights(reqs, task_rng, weighted)
    # A feature copied from the base also copies its weight.
    C = np.where(shared & base, _weights(base, rng, weighted), _weights(caps, rng, weighted))
    return R, C


def _entries(names: list[str], row: F64, weighted: bool) -> dict[str, float] | list[str]:
    nz = np.flatnonzero(row)
    if weighted:
        return {names[j]: float(row[j]) for j in nz}
    return [names[j] for j in nz]


def generate_scenario(tasks: int, features: int, robots: int, density: float = 0.3,
                      overlap: float = 0.3, weighted: bool = False, seed: int | None = 0,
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
    name : str, optional
        The scenario's name (default: ``generated-t{tasks}-f{features}-r{robots}-s{seed}``).
    """
    if name is not None and (not isinstance(name, str) or not name.strip()):
        raise InputError(f"name must be a non-empty string, got {name!r}")
    R, C = generate_matrices(tasks, features, robots, density, overlap, weighted, seed)
    fw, tw, rw = len(str(features - 1)), len(str(tasks - 1)), len(str(robots - 1))
    fnames = [f"f{j:0{fw}d}" for j in range(features)]
    data = {
        "name": name if name is not None else f"generated-t{tasks}-f{features}-r{robots}-s{seed}",
        "features": [{"name": n, "group": _GROUPS[j * 3 // features]}
                     for j, n in enumerate(fnames)],
        "tasks": [{"id": f"T{i:0{tw}d}", "requires": _entries(fnames, R[i], weighted)}
                  for i in range(tasks)],
        "robots": [{"name": f"R{i:0{rw}d}", "capabilities": _entries(fnames, C[i], weighted)}
                   for i in range(robots)],
    }
    return Scenario.model_validate(data)


def generate_instance(n_tasks: int, n_robots: int, n_skills: int, seed: int = 0,
                      precedence: int = 0) -> MRTAInstance:
    """A random instance as the benchmark draws them: binary skills with every robot
    holding and every task requiring at least one, and every skill held by some
    robot; execution times uniform integers in [50, 100); the depots and tasks at
    integer points of a 100 x 100 grid; travel times the rounded Euclidean
    distances. ``precedence`` pairs ``a -> b`` with ``a < b`` (so never a cycle)."""
    for name, value, low in (("n_tasks", n_tasks, 1), ("n_robots", n_robots, 1),
                             ("n_skills", n_skills, 1), ("precedence", precedence, 0)):
        if not isinstance(value, int) or value < low:
            raise InputError(f"{name} must be an integer >= {low}, got {value!r}", (name,),
                             code="out_of_range")
    rng = np.random.default_rng(seed)
    Q = rng.integers(0, 2, (n_robots, n_skills)).astype(bool)
    for k in np.flatnonzero(~Q.any(axis=1)):
        Q[k, rng.integers(n_skills)] = True
    for s in np.flatnonzero(~Q.any(axis=0)):
        Q[rng.integers(n_robots), s] = True
    tasks = rng.integers(0, 2, (n_tasks, n_skills)).astype(bool)
    for t in np.flatnonzero(~tasks.any(axis=1)):
        tasks[t, rng.integers(n_skills)] = True
    R = np.vstack([np.zeros(n_skills, bool), tasks, np.zeros(n_skills, bool)])
    T_e = np.concatenate([[0.0], rng.integers(50, 100, n_tasks).astype(float), [0.0]])
    locations = rng.integers(0, 100, (n_tasks + 2, 2)).astype(float)
    T_t = np.round(np.linalg.norm(locations[:, None] - locations[None], axis=2))
    pairs: set[tuple[int, int]] = set()
    while len(pairs) < min(precedence, n_tasks * (n_tasks - 1) // 2):
        a, b = sorted(rng.choice(np.arange(1, n_tasks + 1), 2, replace=False).tolist())
        pairs.add((a, b))
    return MRTAInstance(Q, R, T_e, T_t, locations, tuple(sorted(pairs)),
                        tuple(f"robot_{k}" for k in range(n_robots)),
                        tuple(f"skill_{s}" for s in range(n_skills)))
