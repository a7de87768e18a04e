"""Evaluation metrics on hand-made cases with known answers, and `socm bench`."""

from __future__ import annotations

import json

import numpy as np
import pytest

from socm import Scenario
from socm.cli import main
from socm.research.bench import (
    BENCH_METHODS,
    batch_gap,
    bench_markdown,
    chosen_coverage,
    evaluate,
    in_best,
    stability,
    stability_summaries,
)


def _scenario(tasks: dict, robots: dict, features: list[str]) -> Scenario:
    return Scenario.model_validate({
        "name": "hand-made",
        "features": [{"name": f, "group": "sensor"} for f in features],
        "tasks": [{"id": t, "requires": r} for t, r in tasks.items()],
        "robots": [{"name": n, "capabilities": c} for n, c in robots.items()],
    })


def test_in_best_marks_chosen_members_and_no_choice_as_miss():
    best = np.array([[True, False, True], [False, True, False], [True, True, True]])
    assert in_best(best, np.array([2, 0, -1])).tolist() == [True, False, False]


def test_chosen_coverage_reads_the_chosen_robot_and_zero_for_none():
    cov = np.array([[0.5, 0.2], [0.0, 1.0], [0.3, 0.7]])
    assert chosen_coverage(cov, np.array([1, -1, 0])).tolist() == [0.2, 0.0, 0.3]


def test_stability_is_the_mean_share_of_the_most_common_answer():
    answers = [np.array([0, 1, 2]), np.array([0, 1, 1]), np.array([0, 2, 1])]
    # query 0: 3 of 3 agree; query 1: 2 of 3 (robot 1); query 2: 2 of 3 (robot 1)
    assert stability(answers) == pytest.approx(7 / 9)
    assert stability([np.array([4, 4])]) == 1.0


def test_stability_overall_and_by_query_kind():
    a = np.array
    answers = {"0:learned": [a([0, 1]), a([0, 1])],       # 1
               "0:novel": [a([0, 0]), a([1, 0])],         # (1/2 + 1) / 2 = 3/4
               "1:learned": [a([2]), a([1])],             # 1/2
               "1:novel": [a([1, 1]), a([1, 1])]}         # 1
    s = stability_summaries(answers)
    assert s["stability"]["mean"] == pytest.approx((1 + 0.75 + 0.5 + 1) / 4)
    assert (s["stability_learned"]["mean"], s["stability_learned"]["min"]) == (0.75, 0.5)
    assert s["stability_novel"]["mean"] == pytest.approx(0.875)
    assert s["stability_symbol_only"]["mean"] is None  # no answers of that kind


def test_batch_gap_is_the_share_of_the_optimum_missed():
    assert batch_gap(2.25, 3.0) == pytest.approx(0.25)
    assert batch_gap(3.0, 3.0) == 0.0
    assert batch_gap(0.0, 0.0) == 0.0


@pytest.fixture(scope="module")
def matched():
    """Three robots, each exactly one task's features, no feature shared."""
    features = [f"f{i}" for i in range(6)]
    scn = _scenario({"A": ["f0", "f1"], "B": ["f2", "f3"], "C": ["f4", "f5"]},
                    {"RA": ["f0", "f1"], "RB": ["f2", "f3"], "RC": ["f4", "f5"]}, features)
    novel = np.zeros((6, 6))
    novel[np.arange(6), np.arange(6)] = 1.0  # each single feature: one robot covers it
    return evaluate([(scn, novel)], seeds=3)


def test_matched_robots_every_method_agrees_with_the_oracle(matched):
    assert set(matched) == set(BENCH_METHODS) - {"ensemble"}
    for method in set(BENCH_METHODS) - {"ensemble"}:
        for kind in ("learned", "novel"):
            assert matched[method][kind]["mean"] == 1.0, (method, kind)
        assert matched[method]["coverage"]["mean"] == 1.0
        assert matched[method]["feasible_served"]["mean"] == 1.0
        assert matched[method]["infeasible_flagged"]["mean"] is None  # nothing infeasible
        assert matched[method]["stability"]["mean"] == 1.0
    assert matched["socm"]["symbol_only"]["mean"] == 1.0
    assert matched["oracle"]["symbol_only"]["mean"] == 1.0
    for method in ("direct", "greedy", "hungarian"):  # a bare symbol has no requirements
        assert matched[method]["symbol_only"]["mean"] is None


def test_matched_robots_every_batch_reaches_the_optimum(matched):
    for method in ("socm", "direct", "greedy", "hungarian"):
        assert matched[method]["batch_coverage"]["mean"] == pytest.approx(3.0)
        assert matched[method]["batch_gap"]["mean"] == pytest.approx(0.0)
    assert matched["oracle"]["batch_gap"]["mean"] is None
    assert matched["socm"]["train_seconds"]["min"] > 0


def test_direct_picks_the_cosine_nearest_robot_not_the_best_covering():
    # Query {f0, f1}: RA = {f0} covers 1/2 with cosine 0.707; RB = {f0..f4} covers all
    # with cosine 2 / sqrt(10) = 0.632. The oracle says RB, direct says RA.
    features = [f"f{i}" for i in range(5)]
    scn = _scenario({"T0": ["f0", "f1"], "T1": ["f2", "f3", "f4"]},
                    {"RA": ["f0"], "RB": features}, features)
    novel = np.array([[1.0, 1.0, 0, 0, 0], [0, 0, 1.0, 0, 0]])
    res = evaluate([(scn, novel)], seeds=1)
    assert res["direct"]["novel"]["mean"] == 0.5  # query 0 wrong, query 1 right (RB)
    assert res["direct"]["learned"]["mean"] == 0.5  # T0 -> RA (wrong), T1 -> RB
    assert res["oracle"]["novel"]["mean"] == 1.0


def test_a_task_nobody_can_do_is_flagged_by_every_method():
    features = ["f0", "f1", "f2"]
    scn = _scenario({"T0": ["f0"], "T1": ["f1", "f2"]}, {"R0": ["f0"], "R1": ["f1"]},
                    features)
    res = evaluate([(scn, np.array([[0, 0, 1.0]]))], seeds=2, ensemble=(4, 2))
    assert set(res) == set(BENCH_METHODS)
    for method in BENCH_METHODS:
        assert res[method]["infeasible_flagged"]["mean"] == 1.0, method


@pytest.mark.slow
def test_bench_quick_json_and_files(tmp_path, capsys):
    out = tmp_path / "bench"
    assert main(["bench", "--quick", "--out", str(out), "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert set(result) >= {"methods", "scenarios", "seconds"}
    assert set(result["methods"]) == set(BENCH_METHODS)
    for per in result["methods"].values():
        assert {"learned", "symbol_only", "novel", "stability", "batch_gap"} <= set(per)
    assert result["methods"]["direct"]["symbol_only"] is None
    assert result["methods"]["oracle"]["learned"] == 1.0
    assert result["methods"]["hungarian"]["batch_gap"] == 0.0
    # The associative method ranks the stated requirements first: the oracle's choice.
    assert [result["methods"]["socm"][k] for k in ("learned", "symbol_only", "novel")] == [
        1.0, 1.0, 1.0]
    assert result["methods"]["socm_domain"]["novel"] < 1.0
    assert sorted(p.name for p in out.iterdir()) == ["agreement.png", "bench.json",
                                                      "bench.md", "scaling.png"]
    assert (out / "bench.md").read_text() == bench_markdown(result)
