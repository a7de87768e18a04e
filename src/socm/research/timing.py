"""Timing and memory for reports and benchmarks: medians of repeated runs, and the peak
resident memory of a fresh process."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
import time
from collections.abc import Callable

import numpy as np

__all__ = ["fit_in_child", "median_seconds"]


def median_seconds(fn: Callable[[], object], repeat: int = 3, warmup: bool = False) -> float:
    """Median wall time of ``repeat`` calls of ``fn`` (after one untimed call if ``warmup``)."""
    if warmup:
        fn()
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return float(np.median(times))


def fit_in_child(tasks: int, features: int, robots: int, seed: int = 0,
                 params: dict | None = None) -> dict:
    """Fit a generated scenario in a fresh Python process and report its peak resident
    memory (``ru_maxrss``: everything the process held at its worst, the interpreter
    and the compiled code included) and its fit time, as ``{"peak_mb", "fit_seconds"}``.
    The compiled code is loaded before the clock starts."""
    code = textwrap.dedent(f"""
        import json, resource, time
        import socm
        from socm.io.generate import generate_scenario
        socm.SOCM(random_state=0, iterations=5).fit("paper")
        scn = generate_scenario({tasks}, {features}, {robots}, seed={seed})
        start = time.perf_counter()
        socm.SOCM(random_state=0, **{params or {}!r}).fit(scn)
        seconds = time.perf_counter() - start
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        print(json.dumps({{"peak_mb": peak, "fit_seconds": seconds}}))
    """)
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True)
    return json.loads(done.stdout.splitlines()[-1])
