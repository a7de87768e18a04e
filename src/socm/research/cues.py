"""Cue queries for the bench: drawing them, the Bayes ceiling, and two map-free baselines.

A cue is drawn from a learned task with at least two requirements, one of:

- ``partial_1``: one requirement hidden, chosen uniformly;
- ``partial_half``: ``floor(n / 2)`` of its ``n`` requirements hidden, uniformly;
- ``noisy``: one requirement dropped and one feature it does not require added,
  each chosen uniformly.

The truth is the oracle for the whole task. The **Bayes ceiling** is the best
agreement any method can reach knowing the task table and how cues are drawn:
with a uniform prior over the tasks, the exact posterior of each cue, and the
robot most probably among the task's best, its expected agreement. It is
computed exactly, by enumerating every cue a scenario can produce, when they
number at most :data:`MAX_ENUMERATED`; else from the same exact posterior on
the sampled cues.
"""

from __future__ import annotations

import math
from itertools import combinations

import numpy as np

from ..core.allocation import coverage

__all__ = ["CUE_KINDS", "MAX_ENUMERATED", "bayes_ceiling", "bench_cues", "draw_cues", "likelihood",
           "nearest_task", "stated_oracle"]

CUE_KINDS = ("partial_1", "partial_half", "noisy")
#: Cues enumerated at most per scenario and kind for the exact ceiling.
MAX_ENUMERATED = 200_000


def _hidden(kind: str, n: int) -> int:
    return 1 if kind in ("partial_1", "noisy") else n // 2


def draw_cues(R: np.ndarray, kind: str, per_task: int, rng: np.random.Generator
              ) -> tuple[np.ndarray, np.ndarray]:
    """``per_task`` cues of ``kind`` from each task with two or more requirements:
    the task index of each and the cue rows (the stated weights), in task order."""
    tasks, rows = [], []
    n_features = R.shape[1]
    for t in range(len(R)):
        need = np.flatnonzero(R[t] > 0)
        others = np.setdiff1d(np.arange(n_features), need)
        if len(need) < 2 or (kind == "noisy" and not len(others)):
            continue
        for _ in range(per_task):
            row = np.zeros(n_features)
            keep = rng.choice(need, len(need) - _hidden(kind, len(need)), replace=False)
            row[keep] = R[t, keep]
            if kind == "noisy":
                row[rng.choice(others)] = 1.0
            tasks.append(t)
            rows.append(row)
    return np.array(tasks, dtype=np.int64), np.array(rows).reshape(-1, n_features)


def likelihood(kind: str, S: np.ndarray, P: np.ndarray) -> np.ndarray:
    """P(cue | task) under the drawing process (cues x tasks), from presence patterns."""
    stated = (S > 0).astype(np.float64)
    n = P.sum(axis=1)[None, :]
    a = stated @ P.T
    left_out, foreign = n - a, stated.sum(axis=1, keepdims=True) - a
    hidden = np.vectorize(lambda k: _hidden(kind, int(k)))(n)
    if kind == "noisy":
        ok = (foreign == 1) & (left_out == 1) & (n >= 2) & (n < P.shape[1])
        ways = n * (P.shape[1] - n)
    else:
        ok = (foreign == 0) & (left_out == hidden) & (n >= 2)
        ways = np.vectorize(lambda k, h: math.comb(int(k), int(h)))(n, hidden)
    return np.where(ok, 1.0 / np.maximum(ways, 1), 0.0)


def _expected_agreement(kind: str, S: np.ndarray, P: np.ndarray, best: np.ndarray
                        ) -> np.ndarray:
    """For each cue: the chance that the Bayes choice is a best robot of the task meant."""
    like = likelihood(kind, S, P)
    posterior = like / like.sum(axis=1, keepdims=True)
    return (posterior @ best.astype(np.float64)).max(axis=1)


def all_cues(kind: str, R: np.ndarray):
    """Every cue the process can draw: the task of each, the cue rows and their
    probabilities (uniform prior over the tasks that can give one); ``None`` past
    :data:`MAX_ENUMERATED`."""
    F = R.shape[1]
    sizes = [int((row > 0).sum()) for row in R]
    able = [t for t, n in enumerate(sizes) if n >= 2 and (kind != "noisy" or n < F)]
    count = sum(math.comb(sizes[t], _hidden(kind, sizes[t])) * (F - sizes[t]
                                                                  if kind == "noisy" else 1)
                for t in able)
    if count > MAX_ENUMERATED:
        return None
    tasks, rows, weights = [], [], []
    for t in able:
        need = np.flatnonzero(R[t] > 0)
        others = np.setdiff1d(np.arange(F), need)
        hidden = list(combinations(need, _hidden(kind, len(need))))
        extras = others if kind == "noisy" else [None]
        for h in hidden:
            for extra in extras:
                row = R[t].copy()
                row[list(h)] = 0.0
                if extra is not None:
                    row[extra] = 1.0
                tasks.append(t)
                rows.append(row)
                weights.append(1.0 / (len(able) * len(hidden) * len(extras)))
    return np.array(tasks, dtype=np.int64), np.array(rows).reshape(-1, F), np.array(weights)


def bayes_ceiling(kind: str, R: np.ndarray, best: np.ndarray, sampled: np.ndarray
                  ) -> tuple[float, bool]:
    """The ceiling and whether it is exact (see the module docstring); ``sampled``:
    the cues drawn, used when there are too many to enumerate."""
    P = (R > 0).astype(np.float64)
    everything = all_cues(kind, R)
    if everything is None:
        return float(_expected_agreement(kind, sampled, P, best).mean()), False
    _, rows, weights = everything
    return float(weights @ _expected_agreement(kind, rows, P, best)), True


def nearest_task(S: np.ndarray, R: np.ndarray, task_cover: np.ndarray) -> np.ndarray:
    """The map-free lookup: the learned task most similar to each cue by Jaccard
    similarity of their feature sets (ties: the first task), then that task's
    best-coverage robot (ties: the first robot)."""
    stated, P = (S > 0).astype(np.float64), (R > 0).astype(np.float64)
    shared = stated @ P.T
    union = stated.sum(axis=1, keepdims=True) + P.sum(axis=1)[None, :] - shared
    task = np.argmax(shared / union, axis=1)
    return np.argmax(task_cover[task], axis=1)


def stated_oracle(S: np.ndarray, C: np.ndarray) -> np.ndarray:
    """The best-coverage robot of what the cue states, alone (ties: the first)."""
    return np.argmax(coverage(S, C), axis=1)


def bench_cues(R: np.ndarray, per_task: int, draw_seed: int, enumerate_all: bool) -> dict:
    """The cues the bench asks, ``{kind: (tasks, cue rows, weights)}``: ``per_task`` drawn
    from each task (seeded by ``draw_seed``, weighted alike); with ``enumerate_all``,
    every cue the process can draw, weighted by its probability, where they number at
    most :data:`MAX_ENUMERATED`. The draws are made either way, so the seed's stream
    is the same."""
    rng = np.random.default_rng(draw_seed)
    out = {}
    for kind in CUE_KINDS:
        tasks, S = draw_cues(R, kind, per_task, rng)
        everything = all_cues(kind, R) if enumerate_all else None
        out[kind] = (tasks, S, np.full(len(tasks), 1.0 / max(len(tasks), 1))) \
            if everything is None else everything
    return out


#: The methods of the cue table: socm's completion (``socm``), the paper's domain rule
#: on the cue (``socm_domain``), the cue asked as a complete requirement list
#: (``socm_requires``), an ensemble's consensus, cosine to the robots (``direct``),
#: the two map-free baselines, and the ceiling.
CUE_METHODS = ("socm", "socm_domain", "socm_requires", "ensemble", "direct", "nearest_task",
               "stated_oracle", "bayes")


def evaluate_cues(scenario, seeds: int, per_task: int, draw_seed: int,
                  ensemble: tuple[int, int] = (0, 0), enumerate_all: bool = False) -> dict:
    """Every cue method on one scenario: ``{method: {kind: [agreement per run]}}`` and
    ``{"ceiling": {kind: value}, "exact": {kind: bool}}``. The cues are drawn once,
    from ``draw_seed``, before any method sees them; with ``enumerate_all``, every
    cue the process can draw is asked instead, weighted by its probability (where
    they number at most :data:`MAX_ENUMERATED`), so the agreements are exact too."""
    from ..core.encoding import capability_matrix, requirement_matrix
    from ..core.ensemble import Ensemble
    from ..core.model import SOCM
    from .baselines import cosine

    R, C = requirement_matrix(scenario), capability_matrix(scenario)
    cover = coverage(R, C)
    best = cover >= cover.max(axis=1, keepdims=True) - 1e-12
    asked = bench_cues(R, per_task, draw_seed, enumerate_all)
    cues = {kind: (tasks, S) for kind, (tasks, S, _) in asked.items()}
    weights = {kind: w for kind, (_, _, w) in asked.items()}
    out: dict = {m: {k: [] for k in CUE_KINDS} for m in CUE_METHODS}
    out["ceiling"], out["exact"] = {}, {}

    def agree(method: str, kind: str, robots: np.ndarray) -> None:
        tasks = cues[kind][0]
        out[method][kind].append(float(weights[kind] @ best[tasks, robots]))

    for kind, (tasks, S) in cues.items():
        if not len(tasks):
            continue
        ceiling, exact = bayes_ceiling(kind, R, best, S)
        out["ceiling"][kind], out["exact"][kind] = ceiling, exact
        for _ in range(seeds):  # the deterministic rows, once a seed like the others
            out["bayes"][kind].append(ceiling)
            agree("direct", kind, np.argmax(cosine(S, C), axis=1))
            agree("nearest_task", kind, nearest_task(S, R, cover))
            agree("stated_oracle", kind, stated_oracle(S, C))
    for seed in range(seeds):
        model = SOCM(random_state=seed).fit(scenario)
        for kind, (tasks, S) in cues.items():
            if len(tasks):
                agree("socm", kind, model.allocate_many(cue=S).robot)
                agree("socm_domain", kind, model.allocate_many(cue=S, method="domain").robot)
                agree("socm_requires", kind, model.allocate_many(requires=S).robot)
    maps, ensemble_seeds = ensemble
    for seed in range(ensemble_seeds if maps else 0):
        ens = Ensemble(maps, random_state=seed).fit(scenario)
        for kind, (tasks, S) in cues.items():
            if len(tasks):
                agree("ensemble", kind, ens.allocate_many(cue=S).robot)
    return out
