"""Reproduction of the paper's results (section III): figures 2-8 and a report.

:func:`run_reproduction` trains on the built-in scenario, runs the paper's
three generalization tests and, over ``seeds`` more maps, counts how often
each answer comes out; :func:`write_reproduction` writes the figures and
``report.md`` / ``report.json``.
"""

from __future__ import annotations

import json
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any, Literal

import numpy as np

from ..core.contextual import DomainMode
from ..core.encoding import task_inputs
from ..core.model import SOCM
from ..core.scenario import as_scenario
from .timing import median_seconds

__all__ = ["PAPER", "PAPER_TESTS", "Reproduction", "run_reproduction", "write_reproduction"]

#: What the paper reports: one run on an 8 x 8 lattice, N = 2000.
PAPER = {"lattice": [8, 8], "iterations": 2000, "train_seconds": 21.204,
         "allocation_seconds": 0.009}

#: The three generalization tests (Figs. 6-8): name, query, caption, and the
#: paper's robot and nearest task.
PAPER_TESTS: tuple[tuple[str, dict[str, Any], str, str, str], ...] = (
    ("learned", {"task": "Door"}, 'learned task "Opening a door"', "Robot #2", "Door"),
    ("symbol_only", {"symbol": "Stairs"}, 'symbol only: "Climbing stairs"', "Robot #2",
     "Stairs"),
    ("novel", {"requires": ["Fast", "Battery >3h", "Aquatic"]},
     "novel task: Fast + Battery >3h + Aquatic", "Robot #3", "PD"),
)

@dataclass
class Reproduction:
    """Everything the figures and reports are made from."""

    seed: int
    model: SOCM
    first_bmus: np.ndarray
    train_seconds: float
    tests: list[dict]
    seeds: int = 0
    stability: dict = field(default_factory=dict)

    @property
    def captions(self) -> dict[str, str]:
        """What each test asks (the figures' captions), by its name."""
        return {name: caption for name, _q, caption, *_ in PAPER_TESTS}

    def to_json(self) -> dict:
        m = self.model
        out = {
            "seed": self.seed,
            "lattice": list(m.lattice_shape),
            "iterations": m.iterations,
            "sigma0": m.sigma0,
            "eta0": m.eta0,
            "domains": m.domains,
            "train_seconds": self.train_seconds,
            "final_qe": float(m.map_.qe_history_[-1]),
            "paper": PAPER,
            "tests": self.tests,
        }
        if self.seeds:
            out["seeds"] = self.seeds
            out["stability"] = self.stability
        return out


def _first_iteration_bmus(model: SOCM) -> np.ndarray:
    """Feature map after one learning iteration (Fig. 2a), from the same draws."""
    som = model.map_
    X = task_inputs(model.scenario_)
    weights, order = som.initial_state(*X.shape)
    rows, cols = weights.shape[:2]
    first = type(som)(rows, cols, iterations=1, sigma0=som.sigma0, eta0=som.eta0,
                      qe_interval=0).fit(X, initial_weights=weights, order=order[:1])
    return first.predict(X)


def run_reproduction(seed: int = 0, seeds: int = 100, domains: DomainMode = "unit",
                     progress: Callable[[int, int], None] | None = None) -> Reproduction:
    """Train on the paper's scenario, run the three tests, and count answers over seeds.

    ``seeds`` more maps are trained with seeds ``seed .. seed + seeds - 1`` for
    the stability counts (0 skips them).
    """
    scenario = as_scenario("paper")
    SOCM(random_state=seed, domains=domains).fit(scenario)  # warm-up: compiled code loaded
    start = time.perf_counter()
    model = SOCM(random_state=seed, domains=domains).fit(scenario)
    train_seconds = time.perf_counter() - start
    tests = []
    for name, query, _caption, paper_robot, paper_task in PAPER_TESTS:
        a = model.allocate(**query, method="domain")
        tests.append({
            "name": name,
            "query": query,
            "robot": a.robot,
            "bmu": list(a.bmu),
            "nearest_task": a.nearest_task,
            "distance": a.distance,
            "feasible": a.feasible,
            "missing": a.missing,
            "allocation_seconds": median_seconds(
                partial(model.allocate, **query, method="domain"), 200),
            "paper_robot": paper_robot,
            "paper_nearest_task": paper_task,
        })
    result = Reproduction(seed, model, _first_iteration_bmus(model), train_seconds, tests)
    if seeds:
        result.seeds = seeds
        result.stability = _stability(scenario, range(seed, seed + seeds), progress)
    return result


def _stability(scenario, seed_range: range, progress) -> dict:
    """For the paper's rule in each domain mode, and for the associative method: how
    often each robot and nearest task came out in each test."""
    rules: tuple[Literal["unit", "task", "associative"], ...] = ("unit", "task", "associative")
    counts: dict[str, dict[str, dict[str, Counter[str | None]]]] = {
        rule: {name: {"robot": Counter(), "nearest_task": Counter()} for name, *_ in PAPER_TESTS}
        for rule in rules}
    for done, s in enumerate(seed_range, 1):
        fitted = SOCM(random_state=s).fit(scenario)
        for rule in rules:
            mode = fitted.domains if rule == "associative" else rule
            model = fitted if mode == fitted.domains else fitted.with_domains(mode)
            method = "associative" if rule == "associative" else "domain"
            for name, query, *_ in PAPER_TESTS:
                a = model.allocate(**query, method=method)
                counts[rule][name]["robot"][a.robot] += 1
                counts[rule][name]["nearest_task"][a.nearest_task] += 1
        if progress is not None:
            progress(done, len(seed_range))
    return {rule: {name: {k: dict(c.most_common()) for k, c in per.items()}
                   for name, per in tests.items()} for rule, tests in counts.items()}


# -- writing -------------------------------------------------------------------------
def _share(counts: dict, key: str, total: int) -> str:
    return f"{counts.get(key, 0)}/{total}"


def report_markdown(result: Reproduction) -> str:
    """A readable account of the run, set against the paper's claims."""
    m, data = result.model, result.to_json()
    rows, cols = m.lattice_shape
    lines = [
        "# Reproduction of the SOCM task-allocation paper",
        "",
        f"Built-in `paper` scenario (Tables I and II), seed {result.seed}, "
        f"{rows} x {cols} lattice (eq. 1), N = {m.iterations}, sigma0 = {m.sigma0}, "
        f"eta0 = {m.eta0}, domains: `{m.domains}`.",
        "",
        "| | paper | here |",
        "|---|---|---|",
        f"| lattice | 8 x 8 | {rows} x {cols} |",
        f"| training time | {PAPER['train_seconds']} s | {result.train_seconds * 1e3:.2f} ms |",
        f"| mean allocation time (3 tests) | {PAPER['allocation_seconds']} s | "
        f"{np.mean([t['allocation_seconds'] for t in result.tests]) * 1e6:.1f} us |",
        f"| final quantization error (eq. 10) | not given (Fig. 3) | {data['final_qe']:.4f} |",
        "",
        "Times here are medians on this machine after the compiled code is loaded; the "
        "paper's are from 'an average desktop computer'.",
        "",
        "## The three generalization tests (Figs. 6-8)",
        "",
        "| test | query | paper: robot | here: robot | paper: nearest task | "
        "here: nearest task (BMU) | feasible | missing |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for (name, _q, caption, *_), t in zip(PAPER_TESTS, result.tests, strict=True):
        lines.append(
            f"| {name} | {caption} | {t['paper_robot']} | {t['robot']} | "
            f"{t['paper_nearest_task']} | {t['nearest_task']} {tuple(t['bmu'])} | "
            f"{'yes' if t['feasible'] else 'no'} | {', '.join(t['missing']) or '-'} |")
    lines += ["", "No robot of Table II can fully do any of the three tasks: the map "
              "allocates the best partial match, as the paper says it does (section IV); "
              "`missing` lists what the chosen robot lacks."]
    if result.seeds:
        lines += _stability_markdown(result)
    lines += ["", "## Where this differs from the paper", ""]
    lines += _differences(result)
    return "\n".join(lines) + "\n"


def _stability_markdown(result: Reproduction) -> list[str]:
    k = result.seeds
    lines = ["", f"## Stability over {k} seeds ({result.seed} .. {result.seed + k - 1})", "",
             "The paper reports one run. Each seed trains a new map; the counts say how "
             "often each answer came out: for the paper's rule with both domain modes, and "
             "for the associative method (the default of `socm allocate`).", "",
             "| test | rule | robot counts | nearest-task counts | paper's robot | "
             "paper's nearest task |", "|---|---|---|---|---|---|"]
    labels = {"unit": "paper's, `unit` domains", "task": "paper's, `task` domains",
              "associative": "associative"}
    for name, _q, _c, paper_robot, paper_task in PAPER_TESTS:
        for rule, label in labels.items():
            s = result.stability[rule][name]
            robots = ", ".join(f"{r}: {n}" for r, n in s["robot"].items())
            tasks = ", ".join(f"{t}: {n}" for t, n in s["nearest_task"].items())
            lines.append(f"| {name} | {label} | {robots} | {tasks} | "
                         f"{_share(s['robot'], paper_robot, k)} | "
                         f"{_share(s['nearest_task'], paper_task, k)} |")
    lines += ["", "`unit` (the default) is the paper's construction: every unit goes to the "
              "robot vector nearest to its own weights, the same Euclidean match that builds "
              "the contextual map. `task` hands each task's whole cluster to one robot; it is "
              "steadier where two robots tie on a task's requirements (Climbing stairs: "
              "Robot #1 and Robot #2 each have 4 of its 6 features). The associative method "
              "ranks by coverage first and breaks that tie by what each robot has to spare "
              "(Robot #1's Battery >3h is needed by 6 tasks, Robot #2's Arm by 3), the same "
              "way on every map."]
    return lines


def _differences(result: Reproduction) -> list[str]:
    out = []
    for (_name, _q, caption, *_), t in zip(PAPER_TESTS, result.tests, strict=True):
        if t["robot"] != t["paper_robot"]:
            out.append(f"- {caption}: the paper allocates {t['paper_robot']}, this run "
                       f"{t['robot']}.")
        if t["nearest_task"] != t["paper_nearest_task"]:
            out.append(f"- {caption}: the paper finds the query nearest to "
                       f"{t['paper_nearest_task']}, this run's BMU is labelled "
                       f"{t['nearest_task']}.")
    if result.seeds:
        k = result.seeds
        for name, _q, caption, paper_robot, paper_task in PAPER_TESTS:
            s = result.stability[result.model.domains][name]
            if s["robot"].get(paper_robot, 0) < k:
                out.append(f"- {caption}: the paper's robot ({paper_robot}) comes out in "
                           f"{_share(s['robot'], paper_robot, k)} seeds, not in all.")
            if s["nearest_task"].get(paper_task, 0) < k:
                out.append(f"- {caption}: the paper's nearest task ({paper_task}) comes out "
                           f"in {_share(s['nearest_task'], paper_task, k)} seeds.")
    out.append(_nearest_by_input(result.model))
    out.append("- Training takes milliseconds here, not 21.204 s: a compiled online loop "
               "on 64 units of 23 dimensions, against the paper's unstated implementation.")
    return out


def _nearest_by_input(model: SOCM) -> str:
    """Why the novel query's BMU can lie with Float rather than PD: the nearest inputs."""
    query = next(q for name, q, *_ in PAPER_TESTS if name == "novel")["requires"]
    _, x, _ = model.query_vector(requires=query)
    cosine = task_inputs(model.scenario_) @ (x / np.linalg.norm(x))
    order = np.argsort(-cosine, kind="stable")[:3]
    ids = model.scenario_.task_ids
    ranked = ", ".join(f"{ids[i]} {cosine[i]:.3f}" for i in order)
    return (f"- The novel query's nearest task inputs, by cosine: {ranked}. The paper names "
            "PD; Float requires all three asked features and fewer others, so maps mostly "
            "place the query in Float's cluster. The robot is the same.")


def write_reproduction(result: Reproduction, out_dir: str | Path) -> list[Path]:
    """Write the figures and reports into ``out_dir``; all or nothing."""
    from ..plots import FIGURES, write_report

    report = json.dumps(result.to_json(), indent=2, allow_nan=False) + "\n"
    return sorted(write_report({"report.md": report_markdown(result), "report.json": report},
                               FIGURES.reproduce, result, out_dir))
