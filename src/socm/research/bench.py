"""Evaluation: the SOCM against reference allocators on generated scenarios.

For every generated scenario and every seed, each method answers three kinds
of query: the learned tasks (symbol + attributes), their bare symbols, and
novel requirement-only queries drawn from the same generator. Metrics:

- ``learned`` / ``symbol_only`` / ``novel``: agreement with the oracle (the
  chosen robot is one of those with the largest weighted coverage);
- ``coverage``: mean weighted coverage of the chosen robot (all queries);
- ``infeasible_flagged``: share of queries no robot can fully do that the
  method reports as not fully covered;
- ``feasible_served``: share of queries some robot can fully do that go to
  such a robot;
- ``batch_coverage`` / ``batch_gap``: the scenario's tasks as one batch under
  the single-task-robot constraint, total coverage and its shortfall from the
  Hungarian optimum, ``(optimum - total) / optimum``;
- ``stability``: for each query, the share of seeds that give the most common
  answer, averaged over queries (1 for deterministic methods);
- ``train_seconds`` and ``allocate_seconds`` (per query).

Every averaged figure comes with its min / median / max over the runs (one
run = one scenario with one seed).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from ..core.encoding import capability_matrix, requirement_matrix
from ..core.model import SOCM
from ..io.generate import generate_scenario, random_requirements
from . import baselines
from .timing import fit_in_child, median_seconds

__all__ = ["BENCH_METHODS", "FULL", "QUERY_KINDS", "QUICK", "BenchPlan", "batch_gap",
           "chosen_coverage", "evaluate", "in_best", "plan_cases", "run_bench", "scaling",
           "stability", "stability_summaries"]

BENCH_METHODS = ("socm", "socm_domain", "ensemble", "direct", "oracle", "greedy", "hungarian")
#: The SOCM rows: its default (associative) method and the paper's literal one.
SOCM_METHODS = {"socm": "associative", "socm_domain": "domain"}
QUERY_KINDS = ("learned", "symbol_only", "novel")
#: Epochs of the batch map timed beside online training in the scaling part.
BATCH_EPOCHS = 5
#: Methods that need a query's requirements cannot answer a bare symbol.
_NEEDS_REQUIREMENTS = ("direct", "greedy", "hungarian")


@dataclass(frozen=True)
class BenchPlan:
    """What one ``socm bench`` run evaluates."""

    scenarios: tuple[dict, ...]
    seeds: int
    novel: int
    lattices: tuple[int, ...]
    inputs: tuple[tuple[int, int], ...]
    scaling_iterations: int
    tasks_axis: tuple[int, ...]
    features_axis: tuple[int, ...]
    ensemble_maps: int = 32
    ensemble_seeds: int = 3
    minisom_max_inputs: int = 100_000
    cues_per_task: int = 4

    def describe(self) -> str:
        return (f"{len(self.scenarios)} scenarios x {self.seeds} seeds (ensembles of "
                f"{self.ensemble_maps} maps: x {self.ensemble_seeds} seeds), {self.novel} novel "
                f"queries each; scaling on lattices {', '.join(f'{n}x{n}' for n in self.lattices)}"
                f" and inputs {', '.join(f'{n:,}x{d}' for n, d in self.inputs)}")


def _grid(sizes, densities, overlaps, per: int) -> tuple[dict, ...]:
    specs: list[dict[str, Any]] = []
    for tasks, features, robots in sizes:
        for density in densities:
            for overlap in overlaps:
                for _ in range(per):
                    specs.append(dict(tasks=tasks, features=features, robots=robots,
                                      density=density, overlap=overlap, seed=len(specs)))
    return tuple(specs)


QUICK = BenchPlan(
    scenarios=_grid([(10, 13, 3), (30, 20, 6)], [0.3, 0.5], [0.3], 1),
    seeds=5, novel=100, lattices=(8, 16), inputs=((1_000, 16), (10_000, 32)),
    scaling_iterations=2_000, tasks_axis=(10, 30, 100), features_axis=(8, 16, 32),
)
FULL = BenchPlan(
    scenarios=_grid([(10, 13, 3), (20, 16, 5), (50, 24, 8), (100, 32, 12)], [0.3, 0.5],
                    [0.0, 0.5], 2),
    seeds=20, novel=500, lattices=(8, 16, 32, 50),
    inputs=((1_000, 16), (10_000, 32), (100_000, 64)),
    scaling_iterations=10_000, tasks_axis=(10, 30, 100, 300, 1000),
    features_axis=(8, 16, 32, 64, 128), ensemble_seeds=5,
)


def _summary(values) -> dict:
    v = np.asarray([x for x in values if x is not None], dtype=float)
    if v.size == 0:
        return {"mean": None, "min": None, "median": None, "max": None}
    return {"mean": float(v.mean()), "min": float(v.min()), "median": float(np.median(v)),
            "max": float(v.max())}


def in_best(best: np.ndarray, chosen: np.ndarray) -> np.ndarray:
    """Per query: is the chosen robot (an index; -1 for none) one of the ``best``.

    ``best`` is a boolean (queries x robots) matrix such as ``oracle_sets``.
    """
    ok = chosen >= 0
    out = np.zeros(len(chosen), dtype=bool)
    out[ok] = best[np.flatnonzero(ok), chosen[ok]]
    return out


def chosen_coverage(cov: np.ndarray, chosen: np.ndarray) -> np.ndarray:
    """Per query: the coverage of the chosen robot (0 where none was chosen)."""
    out = np.zeros(len(chosen))
    ok = chosen >= 0
    out[ok] = cov[np.flatnonzero(ok), chosen[ok]]
    return out


@dataclass
class _Runs:
    """Per-method lists of per-run values, and per-query answers across seeds."""

    values: dict = field(default_factory=lambda: {m: {} for m in BENCH_METHODS})
    answers: dict = field(default_factory=lambda: {m: {} for m in BENCH_METHODS})

    def add(self, method: str, metric: str, value) -> None:
        self.values[method].setdefault(metric, []).append(value)

    def answer(self, method: str, key: str, chosen: np.ndarray) -> None:
        self.answers[method].setdefault(key, []).append(np.asarray(chosen))


def _single_query_metrics(runs: _Runs, method: str, chosen: dict, covs: dict, best: dict,
                          able: dict) -> None:
    """Agreement, coverage, flagged / served for one method on one run."""
    for kind in QUERY_KINDS:
        runs.add(method, kind, None if chosen[kind] is None
                 else float(in_best(best[kind], chosen[kind]).mean()))
    answered = [k for k in QUERY_KINDS if chosen[k] is not None]
    c = np.concatenate([chosen_coverage(covs[k], chosen[k]) for k in answered])
    served = np.concatenate([in_best(able[k], chosen[k]) for k in answered])
    possible = np.concatenate([able[k].any(axis=1) for k in answered])
    runs.add(method, "coverage", float(c.mean()))
    # A chosen robot that lacks a requirement is reported (feasible: false).
    runs.add(method, "infeasible_flagged",
             float((~served[~possible]).mean()) if (~possible).any() else None)
    runs.add(method, "feasible_served", float(served[possible].mean()) if possible.any() else None)


def _batch_metrics(runs: _Runs, method: str, assignment, cov: np.ndarray, optimum: float):
    if assignment is None:
        runs.add(method, "batch_coverage", None)
        runs.add(method, "batch_gap", None)
        return
    total = float(chosen_coverage(cov, assignment).sum())
    runs.add(method, "batch_coverage", total)
    runs.add(method, "batch_gap", batch_gap(total, optimum))


def batch_gap(total: float, optimum: float) -> float:
    """Shortfall of a batch's total coverage from the optimum, as a share of it."""
    return (optimum - total) / optimum if optimum > 0 else 0.0


def _evaluate_ensembles(scn, Q, ids, maps: int, seeds: int, covs, best, able, runs: _Runs,
                        index: int) -> None:
    """The consensus of ``maps`` maps (associative method), one ensemble per seed."""
    from ..core.ensemble import Ensemble

    for seed in range(seeds):
        start = time.perf_counter()
        ens = Ensemble(maps, random_state=seed).fit(scn)
        train_seconds = time.perf_counter() - start
        chosen = {"learned": ens.allocate_many(task=ids).robot,
                  "symbol_only": ens.allocate_many(symbol=ids).robot,
                  "novel": ens.allocate_many(requires=Q).robot}
        alloc = median_seconds(partial(ens.allocate_many, requires=Q), repeat=1)
        _single_query_metrics(runs, "ensemble", chosen, covs, best, able)
        _batch_metrics(runs, "ensemble", None, covs["learned"], 0.0)
        runs.add("ensemble", "train_seconds", train_seconds)
        runs.add("ensemble", "allocate_seconds", alloc / len(Q))
        for kind in QUERY_KINDS:
            runs.answer("ensemble", f"{index}:{kind}", chosen[kind])


def _evaluate_scenario(scn, Q: np.ndarray, seeds: int, runs: _Runs, index: int,
                       ensemble: tuple[int, int] = (0, 0)) -> None:
    R, C = requirement_matrix(scn), capability_matrix(scn)
    covs = {"learned": baselines.coverage(R, C), "novel": baselines.coverage(Q, C)}
    covs["symbol_only"] = covs["learned"]
    best = {k: baselines.oracle_sets(c) for k, c in covs.items()}
    able = {"learned": baselines.can_do(R, C), "novel": baselines.can_do(Q, C)}
    able["symbol_only"] = able["learned"]
    optimum = float(chosen_coverage(covs["learned"], baselines.hungarian(covs["learned"])).sum())
    ids = scn.task_ids

    # Deterministic methods: one run per scenario, repeated for each seed so every
    # method is averaged over the same runs.
    cos_l, cos_n = baselines.cosine(R, C), baselines.cosine(Q, C)
    fixed = {
        "direct": ({"learned": np.argmax(cos_l, axis=1), "symbol_only": None,
                    "novel": np.argmax(cos_n, axis=1)},
                   baselines.sequential(np.argsort(-cos_l, axis=1, kind="stable"))),
        "oracle": ({k: np.argmax(covs[k], axis=1) for k in QUERY_KINDS}, None),
    }
    for method in ("greedy", "hungarian"):  # single queries: the best free robot = oracle
        single = {k: np.argmax(covs[k], axis=1) for k in QUERY_KINDS}
        single["symbol_only"] = None
        fixed[method] = (single, getattr(baselines, method)(covs["learned"]))
    times = {
        "direct": median_seconds(lambda: baselines.cosine(Q, C).argmax(axis=1)),
        "oracle": median_seconds(lambda: baselines.coverage(Q, C).argmax(axis=1)),
        "greedy": median_seconds(lambda: baselines.greedy(baselines.coverage(R, C))),
        "hungarian": median_seconds(lambda: baselines.hungarian(baselines.coverage(R, C))),
    }
    per_query = {"direct": len(Q), "oracle": len(Q), "greedy": len(R), "hungarian": len(R)}

    for seed in range(seeds):
        start = time.perf_counter()
        model = SOCM(random_state=seed).fit(scn)
        train_seconds = time.perf_counter() - start
        for name, method in SOCM_METHODS.items():
            chosen = {"learned": model.allocate_many(task=ids, method=method).robot,
                      "symbol_only": model.allocate_many(symbol=ids, method=method).robot,
                      "novel": model.allocate_many(requires=Q, method=method).robot}
            alloc = median_seconds(partial(model.allocate_many, requires=Q, method=method))
            # As `socm dispatch` does: each task to its best free robot that covers some of it.
            batch = baselines.sequential(model.rank_many(task=ids, method=method),
                                         covs["learned"] > 0)
            _single_query_metrics(runs, name, chosen, covs, best, able)
            _batch_metrics(runs, name, batch, covs["learned"], optimum)
            runs.add(name, "train_seconds", train_seconds)
            runs.add(name, "allocate_seconds", alloc / len(Q))
            for kind in QUERY_KINDS:
                runs.answer(name, f"{index}:{kind}", chosen[kind])
        for method, (single, assignment) in fixed.items():
            _single_query_metrics(runs, method, single, covs, best, able)
            _batch_metrics(runs, method, assignment, covs["learned"], optimum)
            runs.add(method, "train_seconds", 0.0)
            runs.add(method, "allocate_seconds", times.get(method, 0.0) / per_query[method])
            for kind in QUERY_KINDS:
                if single[kind] is not None:
                    runs.answer(method, f"{index}:{kind}", single[kind])

    if ensemble[0]:
        _evaluate_ensembles(scn, Q, ids, *ensemble, covs, best, able, runs, index)

def stability(answers: list[np.ndarray]) -> float:
    """Mean over queries of the share of seeds that give the most common answer.

    ``answers`` holds one array of chosen robots per seed.
    """
    A = np.stack(answers)  # seeds x queries
    shares = [np.bincount(col - col.min()).max() / len(col) for col in A.T]
    return float(np.mean(shares))


def stability_summaries(answers: dict[str, list[np.ndarray]]) -> dict:
    """``stability`` over all of a method's answer sets, and ``stability_<kind>`` over
    each query kind's; ``answers`` maps ``"<scenario>:<kind>"`` to one array per seed."""
    stab = {key: stability(a) for key, a in answers.items()}
    out = {"stability": _summary(stab.values())}
    for kind in QUERY_KINDS:
        out[f"stability_{kind}"] = _summary(v for k, v in stab.items() if k.endswith(f":{kind}"))
    return out


def plan_cases(plan: BenchPlan):
    """The plan's scenarios, each with its novel requirement-only queries."""
    for spec in plan.scenarios:
        scn = generate_scenario(**spec)
        yield scn, random_requirements(plan.novel, len(scn.features), spec["density"],
                                       seed=10_000 + spec["seed"])


def evaluate(cases, seeds: int, progress: Callable[[int, int], None] | None = None,
             ensemble: tuple[int, int] = (0, 0)) -> dict:
    """Every method on every (scenario, novel queries) case with ``seeds`` SOCM seeds,
    and ``ensemble = (maps, seeds)`` ensembles (none by default).

    Returns ``{method: {metric: {"mean", "min", "median", "max"}}}``.
    """
    cases = list(cases)
    runs = _Runs()
    SOCM(random_state=0).fit("paper")  # compiled code loaded before anything is timed
    for i, (scn, Q) in enumerate(cases):
        _evaluate_scenario(scn, np.asarray(Q, dtype=np.float64), seeds, runs, i, ensemble)
        if progress is not None:
            progress(i + 1, len(cases))
    methods = {}
    for method in BENCH_METHODS:
        if not runs.values[method]:  # not evaluated (the ensemble, unless asked for)
            continue
        per = {metric: _summary(v) for metric, v in runs.values[method].items()}
        per.update(stability_summaries(runs.answers[method]))
        methods[method] = per
    return methods


# -- scaling ---------------------------------------------------------------------------
def _clustered(n: int, d: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    centres = rng.random((20, d))
    return centres[rng.integers(0, 20, n)] + 0.05 * rng.standard_normal((n, d))


def minisom_online(X: np.ndarray, rows: int, cols: int, iterations: int, seed: int):
    """MiniSom (optional dependency) trained online with the paper's schedules (eqs. 6-9)."""
    from minisom import MiniSom

    from ..core.som import tau1

    t1 = tau1(iterations, 5.0)
    som = MiniSom(rows, cols, X.shape[1], sigma=5.0, learning_rate=0.1, random_seed=seed,
                  decay_function=lambda lr, t, n: lr * math.exp(-t / n))
    som._sigma_decay_function = lambda s, t, n: s * math.exp(-t / t1)
    som.train(X, iterations, random_order=True)
    return som


def _fit_new(scn: Any) -> SOCM:
    """A new map (seed 0) fitted to ``scn``."""
    return SOCM(random_state=0).fit(scn)


def _minisom_bmus(som: Any, X: np.ndarray) -> np.ndarray:
    """The BMU of every row of ``X`` on MiniSom's map ``som``."""
    return np.argmin(som._distance_from_weights(X), axis=1)


def scaling(plan: BenchPlan, progress: Callable[[int, int], None] | None = None) -> dict:
    """Training and allocation time against tasks, features and lattice size.

    The lattice part trains ``plan.scaling_iterations`` online updates on
    clustered data and finds the BMUs of all inputs, for the SOCM's map and
    (when installed) MiniSom on the same data and lattice.
    """
    from ..core.som import SelfOrganizingMap

    try:
        import minisom  # noqa: F401

        have_minisom = True
    except ImportError:
        have_minisom = False
    out: dict[str, Any] = {"tasks": [], "features": [], "lattice": [], "minisom": have_minisom,
           "iterations": plan.scaling_iterations}
    steps = len(plan.tasks_axis) + len(plan.features_axis) + len(plan.lattices) * len(plan.inputs)
    done = 0

    def tick():
        nonlocal done
        done += 1
        if progress is not None:
            progress(done, steps)

    for axis, values in (("tasks", plan.tasks_axis), ("features", plan.features_axis)):
        for v in values:
            tasks, features = (v, 32) if axis == "tasks" else (100, v)
            scn = generate_scenario(tasks, features, 10, seed=v)
            Q = random_requirements(10_000, features, seed=v)
            model = SOCM(random_state=0).fit(scn)
            train = median_seconds(partial(_fit_new, scn))
            alloc = median_seconds(partial(model.allocate_many, requires=Q)) / len(Q)
            row: dict[str, Any] = {axis: v, "lattice": list(model.lattice_shape),
                                   "train_seconds": train, "allocate_seconds": alloc}
            if axis == "tasks":  # peak memory of a fresh process fitting it
                row["peak_mb"] = fit_in_child(tasks, features, 10, seed=v)["peak_mb"]
            out[axis].append(row)
            tick()
    for n, d in plan.inputs:
        X = _clustered(n, d, seed=n + d)
        for side in plan.lattices:
            som = SelfOrganizingMap(side, side, iterations=plan.scaling_iterations,
                                    qe_interval=0, random_state=0)
            som.fit(X[:100])  # compiled code warm for this shape of call
            start = time.perf_counter()
            som.fit(X)
            train = time.perf_counter() - start
            bmus = median_seconds(partial(som.predict, X), repeat=3)
            row = {"inputs": n, "dim": d, "lattice": side, "train_seconds": train,
                   "bmu_seconds": bmus, "qe": float(som.quantization_error(X))}
            batch = SelfOrganizingMap(side, side, iterations=BATCH_EPOCHS, qe_interval=0,
                                      random_state=0, algorithm="batch")
            start = time.perf_counter()
            batch.fit(X)
            row["batch_train_seconds"] = time.perf_counter() - start
            row["batch_qe"] = float(batch.quantization_error(X))
            if have_minisom and n <= plan.minisom_max_inputs:
                start = time.perf_counter()
                ms = minisom_online(X, side, side, plan.scaling_iterations, 0)
                row["minisom_train_seconds"] = time.perf_counter() - start
                # MiniSom's own vectorised path to all BMUs (as in its quantization()).
                row["minisom_bmu_seconds"] = median_seconds(partial(_minisom_bmus, ms, X), 1)
                row["minisom_qe"] = float(ms.quantization_error(X))
                row["train_ratio"] = row["minisom_train_seconds"] / train
                row["bmu_ratio"] = row["minisom_bmu_seconds"] / bmus
            out["lattice"].append(row)
            tick()
    return out


# -- the whole run ---------------------------------------------------------------------
def cue_bench(plan: BenchPlan, progress: Callable[[int, int], None] | None = None) -> dict:
    """The cue kinds (``socm.research.cues``) per method, for three groups: the
    paper's scenario and the built-in ``field`` one, every cue enumerated (exact),
    and the plan's generated scenarios, ``cues_per_task`` drawn a task and kind
    (seeded by the scenario). ``{group: {"methods": {method: {kind: summary}},
    "ceiling": {kind: summary}, "exact": bool}}``, summaries over runs."""
    from ..core.scenario import builtin
    from .cues import CUE_KINDS, evaluate_cues

    groups = {"paper": [(builtin("paper"), 0, True)], "field": [(builtin("field"), 0, True)],
              "generated": [(generate_scenario(**spec), 20_000 + spec["seed"], False)
                            for spec in plan.scenarios]}
    total = sum(len(cases) for cases in groups.values())
    done, out = 0, {}
    ensemble = (plan.ensemble_maps, max(1, plan.ensemble_seeds // 2))
    for group, cases in groups.items():
        runs: dict = {}
        ceilings: dict = {k: [] for k in CUE_KINDS}
        exact = True
        for scn, draw_seed, enumerate_all in cases:
            result = evaluate_cues(scn, plan.seeds, plan.cues_per_task, draw_seed, ensemble,
                                   enumerate_all)
            for kind, value in result.pop("ceiling").items():
                ceilings[kind].append(value)
            exact = all(result.pop("exact").values()) and exact
            for method, per in result.items():
                for kind, values in per.items():
                    runs.setdefault(method, {}).setdefault(kind, []).extend(values)
            done += 1
            if progress is not None:
                progress(done, total)
        out[group] = {"methods": {m: {k: _summary(v) for k, v in per.items()}
                                  for m, per in runs.items()},
                      "ceiling": {k: _summary(v) for k, v in ceilings.items()},
                      "exact": exact}
    return out


def run_bench(plan: BenchPlan, quick: bool,
              progress: Callable[[str, int, int], None] | None = None) -> dict:
    """Evaluation and scaling, as the JSON object ``socm bench --json`` prints."""
    start = time.perf_counter()

    def stage(name):
        return None if progress is None else (lambda done, total: progress(name, done, total))

    methods = evaluate(plan_cases(plan), plan.seeds, stage("evaluating methods"),
                       ensemble=(plan.ensemble_maps, plan.ensemble_seeds))
    cues = cue_bench(plan, stage("cues"))
    scale = scaling(plan, stage("timing"))
    return {
        "methods": {m: {k: v["mean"] for k, v in per.items()} for m, per in methods.items()},
        "spread": methods,
        "scenarios": {"count": len(plan.scenarios), "seeds": plan.seeds,
                      "novel_per_scenario": plan.novel, "specs": list(plan.scenarios),
                      "size": plan.describe(), "quick": quick},
        "cues": cues,
        "scaling": scale,
        "seconds": time.perf_counter() - start,
    }


_COLUMNS = (("learned", "learned", 1, "{:.3f}"), ("symbol_only", "symbol only", 1, "{:.3f}"),
            ("novel", "novel", 1, "{:.3f}"), ("stability", "stability", 1, "{:.3f}"),
            ("coverage", "coverage", 1, "{:.3f}"),
            ("feasible_served", "feasible served", 1, "{:.3f}"),
            ("infeasible_flagged", "infeasible flagged", 1, "{:.3f}"),
            ("batch_gap", "batch gap", 1, "{:.3f}"),
            ("train_seconds", "train (ms)", 1e3, "{:.2f}"),
            ("allocate_seconds", "allocate (us/query)", 1e6, "{:.3f}"))


def _cell(summary: dict, scale: float, fmt: str) -> str:
    if summary is None or summary["mean"] is None:
        return "n/a"
    mean = fmt.format(summary["mean"] * scale)
    if summary["min"] == summary["max"]:
        return mean
    return f"{mean} ({fmt.format(summary['min'] * scale)}-{fmt.format(summary['max'] * scale)})"


def scale_iterations(result: dict) -> str:
    return f"{result['scaling']['iterations']:,}"


def bench_markdown(result: dict) -> str:
    """The bench report: the method table, then the scaling tables."""
    sc = result["scenarios"]
    lines = [
        "# socm bench" + (" (quick)" if sc["quick"] else ""),
        "",
        f"{sc['size']}; {result['seconds']:.1f} s in all.",
        "",
        "Agreement with the oracle (the chosen robot has the largest weighted coverage) by "
        "query kind, and the other metrics: mean over runs (one run = one scenario, one "
        "seed), with min-max across runs. Batch gap: shortfall of total coverage from the "
        "Hungarian optimum for the scenario's tasks under the single-task-robot constraint. "
        "n/a: the method cannot answer (a bare symbol carries no requirements) or has no "
        "batch rule of its own.",
        "",
        "| method | " + " | ".join(c[1] for c in _COLUMNS) + " |",
        "|---|" + "---|" * len(_COLUMNS),
    ]
    for method, per in result["spread"].items():
        cells = [_cell(per.get(key), scale, fmt) for key, _, scale, fmt in _COLUMNS]
        lines.append(f"| {method} | " + " | ".join(cells) + " |")
    lines += ["", "Stability by query kind (the share of seeds that give a query's most "
              "common answer):", "", "| method | learned | symbol only | novel |",
              "|---|---|---|---|"]
    for method, per in result["spread"].items():
        cells = [_cell(per.get(f"stability_{kind}"), 1, "{:.3f}") for kind in QUERY_KINDS]
        lines.append(f"| {method} | " + " | ".join(cells) + " |")
    lines += cue_markdown(result["cues"])
    scale = result["scaling"]
    for axis in ("tasks", "features"):
        memory = axis == "tasks"
        lines += ["", f"## Time against {axis}", ""]
        if memory:
            lines += ["Peak memory: the resident set of a fresh process that imports socm and "
                      "fits the scenario (about 150 MB of it is Python, NumPy and the "
                      "compiled code).", ""]
        lines += [f"| {axis} | lattice | train (ms) | allocate (us/query) |"
                  + (" peak memory (MB) |" if memory else ""),
                  "|---|---|---|---|" + ("---|" if memory else "")]
        for row in scale[axis]:
            lines.append(f"| {row[axis]} | {row['lattice'][0]}x{row['lattice'][1]} | "
                         f"{row['train_seconds'] * 1e3:.2f} | "
                         f"{row['allocate_seconds'] * 1e6:.3f} |"
                         + (f" {row['peak_mb']:.0f} |" if memory else ""))
    lines += ["", "## Time against lattice size, against MiniSom on the same data", ""]
    if not scale["minisom"]:
        lines += ["MiniSom is not installed (`pip install MiniSom`): its columns are empty.", ""]
    lines += [f"Online training: {scale_iterations(result)} updates; batch map: "
              f"{BATCH_EPOCHS} epochs over all inputs (`algorithm=\"batch\"`).", "",
              "| inputs | lattice | train (s) | MiniSom train (s) | ratio | all BMUs (s) | "
              "MiniSom BMUs (s) | ratio | QE | MiniSom QE | batch map (s) | batch QE |",
              "|---" * 12 + "|"]
    for r in scale["lattice"]:
        def opt(key, fmt="{:.3f}", r=r):
            return fmt.format(r[key]) if key in r else "-"
        lines.append(f"| {r['inputs']:,} x {r['dim']} | {r['lattice']}x{r['lattice']} | "
                     f"{r['train_seconds']:.3f} | {opt('minisom_train_seconds')} | "
                     f"{opt('train_ratio', '{:.1f}x')} | {r['bmu_seconds']:.3f} | "
                     f"{opt('minisom_bmu_seconds')} | {opt('bmu_ratio', '{:.1f}x')} | "
                     f"{r['qe']:.4f} | {opt('minisom_qe', '{:.4f}')} | "
                     f"{r['batch_train_seconds']:.3f} | {r['batch_qe']:.4f} |")
    return "\n".join(lines) + "\n"


def cue_markdown(cues: dict) -> list[str]:
    """The cue tables: agreement with the oracle for the whole task, and its ratio to
    the Bayes ceiling, per method and cue kind, for each group of scenarios."""
    from .cues import CUE_KINDS, CUE_METHODS

    heads = {"partial_1": "one hidden", "partial_half": "half hidden", "noisy": "noisy"}
    lines = ["", "## Partial information: cues", "",
             "A cue is a learned task's requirements with one hidden, half hidden, or one "
             "dropped and one unrelated feature added; the truth is the oracle for the "
             "whole task. Each cell: agreement (its ratio to the Bayes ceiling, the best "
             "any method can do knowing the task table and how cues are drawn)."]
    for group, data in cues.items():
        how = ("every cue enumerated, exact" if group != "generated" else
               "cues drawn per task, seeded")
        lines += ["", f"**{group}** ({how}):", "",
                  "| method | " + " | ".join(heads[k] for k in CUE_KINDS) + " |",
                  "|---|" + "---|" * len(CUE_KINDS)]
        for method in CUE_METHODS:
            per = data["methods"].get(method, {})
            cells = []
            for kind in CUE_KINDS:
                s, ceiling = per.get(kind), data["ceiling"][kind]["mean"]
                if not s or s["mean"] is None:
                    cells.append("n/a")
                else:
                    ratio = f" ({s['mean'] / ceiling:.3f})" if method != "bayes" else ""
                    cells.append(f"{s['mean']:.3f}{ratio}")
            lines.append(f"| {method} | " + " | ".join(cells) + " |")
    return lines


def write_bench(result: dict, out_dir) -> list[Path]:
    """Write bench.md, bench.json and the plots (``socm.plots.FIGURES.bench``) into
    ``out_dir``; all or nothing. Returns the files written."""
    import json

    from ..plots import FIGURES, write_report

    return write_report({"bench.md": bench_markdown(result),
                         "bench.json": json.dumps(result, indent=2, allow_nan=False) + "\n"},
                        FIGURES.bench, result, out_dir)
