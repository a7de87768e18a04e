"""Speed of the SOCM against the paper's figures and MiniSom, measured in one run.

Run:  python benchmarks/bench_speed.py [--repeat 101]

Prints, each as a median over repeated runs after one warm-up:
- training the paper configuration (8 x 8, N = 2000, sigma0 = 5, eta0 = 0.1,
  the default QE recording), and MiniSom 2.3.6's online training with the same
  schedules on the same inputs, and their ratio;
- the first training in a fresh process (import + compiled-code cache load), and
  ``import socm`` alone;
- a new fleet for a fitted model (``with_robots``: domains, coverage and ranking
  tables rebuilt, nothing retrained), and its ratio to a fit;
- a generated 1,000 tasks x 32 features x 10 robots scenario: the fit, the
  contextual labelling alone (its share of the fit) and the peak memory of a
  fresh process that fits it;
- an ensemble of 32 maps (threads share the work: the compiled loop releases the GIL);
- allocations per second through ``allocate_many`` on 5,000,000 requirement
  rows (a NumPy array), and the single ``allocate`` call.
"""

from __future__ import annotations

import argparse
import subprocess
import sys

import numpy as np

from socm import SOCM, Ensemble, load_scenario
from socm.core.contextual import contextual_labels
from socm.core.encoding import task_input_rows, task_inputs
from socm.io.generate import generate_scenario
from socm.research.bench import minisom_online
from socm.research.timing import fit_in_child, median_seconds

PAPER_TRAIN_S = 21.204
PAPER_ALLOC_S = 0.009


def fresh_process(code: str) -> float:
    """Seconds ``code`` takes in a new Python process (it prints them itself)."""
    code = f"import time; t = time.perf_counter(); {code}; print(time.perf_counter() - t)"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True)
    return float(done.stdout.strip())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=101)
    parser.add_argument("--rows", type=int, default=5_000_000)
    args = parser.parse_args()

    scenario = load_scenario("paper")
    X = task_inputs(scenario)
    seeds = iter(range(10**9))
    ours = median_seconds(lambda: SOCM(random_state=next(seeds)).fit(scenario), args.repeat,
                          warmup=True)
    print(f"train paper config (SOCM.fit, 8x8, N=2000): median {ours * 1e3:.3f} ms "
          f"(target <= 1.5 ms; paper {PAPER_TRAIN_S} s, {PAPER_TRAIN_S / ours:,.0f}x)")
    try:
        theirs = median_seconds(lambda: minisom_online(X, 8, 8, 2000, next(seeds)),
                                max(5, args.repeat // 10), warmup=True)
    except ImportError:
        print("MiniSom is not installed (pip install MiniSom==2.3.6): ratio skipped")
    else:
        print(f"MiniSom 2.3.6 online, same schedules: median {theirs * 1e3:.2f} ms; "
              f"ratio MiniSom / socm = {theirs / ours:.1f}x (target >= 25x)")
    fresh = [fresh_process("import socm; socm.SOCM(random_state=0).fit('paper')")
             for _ in range(3)]
    print(f"fresh process, import + first fit (compiled code from cache): median "
          f"{np.median(fresh):.3f} s")
    imports = [fresh_process("import socm") for _ in range(11)]
    print(f"fresh process, import socm: median {np.median(imports) * 1e3:.0f} ms")

    model = SOCM(random_state=0).fit(scenario)
    robots = list(scenario.robots)  # validated already: the rebuild alone
    rebuild = median_seconds(lambda: model.with_robots(robots), args.repeat * 10, warmup=True)
    fleet = [r.model_dump() for r in robots]  # plain data, parsed and checked each time
    swap = median_seconds(lambda: model.with_robots(fleet), args.repeat * 10, warmup=True)
    print(f"with_robots (nothing retrained): domains, coverage and ranking tables rebuilt "
          f"for a validated fleet, median {rebuild * 1e6:.1f} us = {rebuild / ours:.1%} of a "
          f"fit (target < 5%); from plain data, parsing included, {swap * 1e6:.1f} us = "
          f"{swap / ours:.1%}")
    lose = median_seconds(lambda: model.update_robot("Robot #2", ["Arm", "Mobile"]),
                          args.repeat * 10, warmup=True)
    print(f"update_robot (a robot loses capabilities): median {lose * 1e6:.1f} us")

    big = generate_scenario(1000, 32, 10, seed=0)
    fit_big = median_seconds(lambda: SOCM(random_state=0).fit(big), 3, warmup=True)
    fitted = SOCM(random_state=0).fit(big)
    rows = task_input_rows(big)
    labels = median_seconds(lambda: contextual_labels(fitted._wT, rows), 11, warmup=True)
    peak = fit_in_child(1000, 32, 10)["peak_mb"]
    print(f"1,000 tasks x 32 features x 10 robots ({fitted.lattice_shape[0]}x"
          f"{fitted.lattice_shape[1]}): fit median {fit_big:.2f} s, contextual labels "
          f"{labels * 1e3:.1f} ms = {labels / fit_big:.1%} of the fit (target < 10%), peak "
          f"memory of a fresh process {peak:.0f} MB (target < 600 MB)")

    ens = median_seconds(lambda: Ensemble(32, random_state=next(seeds)).fit(scenario),
                         max(5, args.repeat // 10), warmup=True)
    print(f"Ensemble of 32 paper-configuration maps on 2 threads: median {ens * 1e3:.1f} ms "
          f"(target < 100 ms; {32 * ours * 1e3:.1f} ms for 32 single fits back to back)")

    rng = np.random.default_rng(0)
    R = (rng.random((args.rows, len(scenario.features))) < 0.4).astype(np.float64)
    R[R.sum(axis=1) == 0, 0] = 1.0
    batch = median_seconds(lambda: model.allocate_many(requires=R), 5, warmup=True)
    rate = args.rows / batch
    print(f"allocate_many, {args.rows:,} requirement rows: median {batch:.3f} s = "
          f"{rate / 1e6:.2f} M allocations/s (target >= 5 M/s)")
    cue = median_seconds(lambda: model.allocate_many(cue=R), 5, warmup=True)
    print(f"allocate_many(cue=...), the same rows as cues: median {cue:.3f} s = "
          f"{args.rows / cue / 1e6:.2f} M/s, {cue / batch:.2f}x the requirement lists "
          "(target <= 2x)")
    single = median_seconds(lambda: model.allocate(task="Door"), args.repeat * 10, warmup=True)
    print(f"allocate(task='Door'): median {single * 1e6:.1f} us "
          f"(paper {PAPER_ALLOC_S} s, {PAPER_ALLOC_S / single:,.0f}x)")


if __name__ == "__main__":
    main()
