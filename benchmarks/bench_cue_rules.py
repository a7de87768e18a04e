"""Which completion rule for cues? Recall from the map's units against socm's rule.

Run:  python benchmarks/bench_cue_rules.py [--seeds 3]

For the paper's scenario, the built-in ``field`` one and the bench's generated
scenarios (the same cue draws as ``socm bench``), prints the agreement with the
oracle for the whole task of three rules, by cue kind:

- ``map BMU``: a SOM's missing-value completion: the best-matching unit on the
  stated components only (squared distance of the cue's weights to each
  unit's neighbourhood shares, over the stated features), the cue completed
  with that unit's shares, the robot with the best coverage of the result;
- ``map, soft``: the same with every unit weighted by ``exp(-d / 0.05)``;
- ``socm``: the rule ``socm`` ships (``socm.core.cue``: a posterior over the
  learned tasks, the robot most probably among the best);
- ``kinds known``: the same choice on the posterior of a rule told how the bench
  draws its cues (one of its three kinds, equally likely, not which): a
  reference, not a rule to ship, since it assumes how much a cue leaves out;
- ``nearest_task``, the map-free lookup, and the Bayes ceiling (told the kind too);

and the share of learned tasks that label at least one unit of the map.
"""

from __future__ import annotations

import argparse

import numpy as np

from socm import SOCM
from socm.core.allocation import coverage, oracle_sets
from socm.core.encoding import capability_matrix, requirement_matrix
from socm.core.scenario import builtin
from socm.io.generate import generate_scenario
from socm.research.bench import FULL
from socm.research.cues import CUE_KINDS, bayes_ceiling, bench_cues, likelihood, nearest_task


def map_rule(model: SOCM, S: np.ndarray, C: np.ndarray, tau: float | None) -> np.ndarray:
    shares = model._recall[:-1]  # (units, features), the neighbourhood recall
    stated = S > 0
    d = np.stack([((row - shares) ** 2 * mask).sum(axis=1) for row, mask in zip(S, stated,
                                                                               strict=True)])
    if tau is None:
        recalled = shares[np.argmin(d, axis=1)]
    else:
        w = np.exp(-(d - d.min(axis=1, keepdims=True)) / tau)
        recalled = (w / w.sum(axis=1, keepdims=True)) @ shares
    completed = np.where(stated, S, np.where(recalled >= 0.01, recalled, 0.0))
    return np.argmax(coverage(completed, C), axis=1)


def kinds_known_rule(S: np.ndarray, R: np.ndarray, best: np.ndarray) -> np.ndarray:
    present = (R > 0).astype(np.float64)
    like = sum(likelihood(kind, S, present) for kind in CUE_KINDS)
    return np.argmax((like / like.sum(axis=1, keepdims=True)) @ best, axis=1)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=3)
    args = parser.parse_args()
    # as socm bench: paper and field ask every cue the process can draw, weighted by its
    # probability (exact); the generated scenarios, the cues drawn from their seed
    groups = {"paper": [(builtin("paper"), 0, True)], "field": [(builtin("field"), 0, True)],
              "generated": [(generate_scenario(**s), 20_000 + s["seed"], False)
                            for s in FULL.scenarios]}
    names = ("bmu", "soft", "socm", "known", "nearest", "ceiling")
    print(f"{'group':10} {'kind':13} {'map BMU':>8} {'map, soft':>10} {'socm':>6} "
          f"{'kinds known':>12} {'nearest_task':>13} {'ceiling':>8}  tasks on the map")
    for group, cases in groups.items():
        scores = {k: {name: [] for name in names} for k in CUE_KINDS}
        labelled = []
        for scn, draw_seed, exact in cases:
            R, C = requirement_matrix(scn), capability_matrix(scn)
            cover = coverage(R, C)
            best = oracle_sets(cover)
            cues = bench_cues(R, 4, draw_seed, exact)
            for kind, (tasks, S, w) in cues.items():
                if len(tasks):  # the map-free rows: once a scenario, weighted like a seed
                    row = scores[kind]
                    row["known"] += [w @ best[tasks, kinds_known_rule(S, R, best)]] * args.seeds
                    row["nearest"] += [w @ best[tasks, nearest_task(S, R, cover)]] * args.seeds
                    row["ceiling"] += [bayes_ceiling(kind, R, best, S)[0]] * args.seeds
            for seed in range(args.seeds):
                model = SOCM(random_state=seed).fit(scn)
                labelled.append(len(set(model.labels_.tolist())) / len(scn.tasks))
                for kind, (tasks, S, w) in cues.items():
                    if not len(tasks):
                        continue
                    for name, robots in (("bmu", map_rule(model, S, C, None)),
                                         ("soft", map_rule(model, S, C, 0.05)),
                                         ("socm", model.allocate_many(cue=S).robot)):
                        scores[kind][name].append(w @ best[tasks, robots])
        for kind in CUE_KINDS:
            s = {k: np.mean(v) for k, v in scores[kind].items()}
            print(f"{group:10} {kind:13} {s['bmu']:8.3f} {s['soft']:10.3f} {s['socm']:6.3f} "
                  f"{s['known']:12.3f} {s['nearest']:13.3f} {s['ceiling']:8.3f}  "
                  f"{np.mean(labelled):.0%}")

if __name__ == "__main__":
    main()
