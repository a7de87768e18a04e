"""Cue queries: pattern completion, its rule by hand, its paths, the bench's ceiling."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from cli_helpers import error_line, run
from numpy.testing import assert_allclose, assert_array_equal

import socm
from socm.core.cue import CueModel
from socm.io.generate import generate_scenario
from socm.research.cues import all_cues, bayes_ceiling, draw_cues, nearest_task, stated_oracle

NOVEL = ["Fast", "Battery >3h", "Aquatic"]


@pytest.fixture(scope="module")
def model(paper):
    return paper  # the shared paper model (conftest.py), by the name used here


def test_the_posterior_by_hand():
    # Features A B C D; tasks T0 = {A, B}, T1 = {A, B, C}, T2 = {D}.
    R = np.array([[1.0, 1, 0, 0], [1, 1, 1, 0], [0, 0, 0, 1]])
    cues = CueModel(R)
    p = cues.posterior(np.array([[1.0, 0, 0, 0]]))[0]  # the cue: A
    # T0: a=1, b=1: 1!1!/3! = 1/6. T1: a=1, b=2: 1!2!/4! = 1/12. T2: a=0, b=1, one slip
    # (A, which T2 does not require; slip = 1/4): 0!1!/2! x 1/4 = 1/8.
    like = np.array([1 / 6, 1 / 12, 1 / 8])
    assert_allclose(p, like / like.sum(), rtol=1e-12)
    # A cue that leaves nothing of T0 out is as unlikely as a slip for T0.
    q = cues.posterior(np.array([[1.0, 1, 0, 0]]))[0]
    # T0: 2!0!/3! x 1/4 = 1/12; T1: 2!1!/4! = 1/12; T2: 0!1!/2! x (1/4)^2 = 1/32.
    like = np.array([1 / 12, 1 / 12, 1 / 32])
    assert_allclose(q, like / like.sum(), rtol=1e-12)
    completed = cues.completion(np.array([[1.0, 0, 0, 0]]), p[None, :])[0]
    assert_allclose(completed, [1.0, p[0] + p[1], p[1], p[2]], rtol=1e-12)


def test_a_cue_is_judged_on_what_the_task_meant_more_likely_than_not_requires():
    # Features A B C D; T0 = {A, B/2}, T1 = {A, B, C}, T2 = {C, D}; posterior 0.6, 0.3, 0.1
    R = np.array([[1.0, 0.5, 0, 0], [1, 1, 1, 0], [0, 0, 1, 1]])
    likely = CueModel(R).likely(np.array([[0.8, 0, 0, 0]]), np.array([[0.6, 0.3, 0.1]]))
    # A stated (0.8 kept); B required with probability 0.9, at (0.6 x 0.5 + 0.3) / 0.9;
    # C with 0.4 and D with 0.1: not more likely than not
    assert_allclose(likely, [[0.8, 2 / 3, 0, 0]], rtol=1e-12)


def test_a_cue_is_refused_or_sent_as_its_task_would_be():
    """Under ``refuse``, a cue that most probably means one task (p > 0.5) lacks what
    that task lacks, not the small shares other tasks add to its completion."""
    field = socm.SOCM(random_state=0).fit("field")
    checked = 0
    for task in field.scenario_.tasks:
        if len(task.requires) < 2:
            continue
        by_id = field.allocate(task=task.id, policy="refuse")
        for hidden in task.requires:
            a = field.allocate(cue=[f for f in task.requires if f != hidden], policy="refuse")
            top = a.candidates[0]
            if (top["task"], a.ranking[0]["robot"]) == (task.id, by_id.ranking[0]["robot"]) \
                    and top["probability"] > 0.5:
                assert (a.robot, set(a.missing)) == (by_id.robot, set(by_id.missing))
                checked += 1
    assert checked == 49  # of the 56 one-hidden cues of the field scenario


def test_a_cue_is_completed_and_sent_to_the_robot_most_probably_best(model):
    a = model.allocate(cue=["Fast", "Aquatic"])
    assert a.query == socm.Query.of(cue=["Fast", "Aquatic"])
    assert a.given == {"Fast": 1.0, "Aquatic": 1.0}
    assert a.candidates[0]["task"] == "Float"
    probabilities = [c["probability"] for c in a.candidates]
    assert probabilities == sorted(probabilities, reverse=True) and probabilities[0] < 1
    assert set(a.recalled).isdisjoint(a.given) and all(0 < w <= 1 for w in a.recalled.values())
    assert a.requirements == {**a.given, **a.recalled}
    assert a.robot == "Robot #3" and 0.5 < a.confidence <= 1
    assert a.nearest_task == "Float"  # the BMU is the most likely task's
    d = a.to_dict()
    assert d["candidates"] == a.candidates and d["confidence"] == a.confidence
    assert "alternatives" not in d and "maps" not in d
    json.dumps(d, allow_nan=False)


def test_requires_and_cue_mean_different_things(model):
    """A complete requirement list is asked as it is; a cue is completed first."""
    r, c = model.allocate(requires=NOVEL), model.allocate(cue=NOVEL)
    assert r.recalled.keys() <= {f for f in model.scenario_.feature_names if f not in NOVEL}
    assert r.coverage == pytest.approx(2 / 3) and c.given == r.given
    assert c.candidates[0]["task"] == "Float" and len(c.requirements) > len(NOVEL)
    assert r.robot == c.robot == "Robot #3"


def test_one_cue_a_batch_and_the_full_ranking_agree(model):
    rng = np.random.default_rng(4)
    S = (rng.random((400, 13)) < 0.25) * rng.choice([0.5, 1.0], (400, 13))
    S[S.sum(axis=1) == 0, 8] = 1.0
    batch = model.allocate_many(cue=S)
    ranks = model.rank_many(cue=S)
    assert_array_equal(batch.robot, ranks[:, 0])
    names = model.scenario_.feature_names
    for i in range(0, 400, 23):
        cue = {names[f]: float(S[i, f]) for f in np.flatnonzero(S[i])}
        a = model.allocate(cue=cue)
        assert a.robot == model.scenario_.robot_names[batch.robot[i]]
        assert divmod(int(batch.bmu[i]), 8) == a.bmu
        assert [x["robot"] for x in a.ranking] == [model.scenario_.robot_names[j]
                                                  for j in ranks[i]]
    domain = model.allocate_many(cue=S, method="domain")
    assert_array_equal(domain.robot, model.allocate_many(requires=S, method="domain").robot)
    with pytest.raises(socm.InputError, match="cue row 0 is all zeros") as info:
        model.allocate_many(cue=np.zeros((1, 13)))
    assert info.value.code == "empty"


def test_cues_from_an_ensemble_a_tasks_file_and_the_command_line(model, cwd, capsys):
    ens = socm.Ensemble(4, random_state=0).fit("paper")
    a = ens.allocate(cue=["Fast", "Aquatic"])
    one = ens.members_[0].allocate(cue=["Fast", "Aquatic"])
    assert (a.robot, a.maps, a.consensus) == ("Robot #3", 4, 1.0)
    assert a.confidence == pytest.approx(one.confidence) and 0.6 < a.confidence < 0.7  # 65%
    assert ens.allocate_many(cue=[["Fast", "Aquatic"]]).robot.tolist() == [2]
    model.save(cwd / "m.npz")
    code, out, _ = run(capsys, "allocate", "m.npz", "--cue", "Fast,Aquatic", "--json")
    assert code == 0 and json.loads(out) == json.loads(json.dumps(
        model.allocate(cue=["Fast", "Aquatic"]).to_dict()))
    (cwd / "t.yaml").write_text("tasks: [Door, {cue: [Fast, Aquatic]}]\n")
    code, out, _ = run(capsys, "dispatch", "m.npz", "t.yaml", "--json")
    d = json.loads(out)
    assert code == 0 and [x["task"] for x in d["assignments"]] == ["Door", "cue:Fast+Aquatic"]
    assert d["assignments"][1]["robot"] == "Robot #3"
    code, out, err = run(capsys, "show", "m.npz", "--cue", "Fast,Aquatic", "-o", "c.png")
    assert (code, err) == (0, "") and (cwd / "c.png").read_bytes()[:4] == b"\x89PNG"
    code, _, err = run(capsys, "allocate", "m.npz", "--cue", "Fast,Fins")
    assert code == 2 and error_line(err).startswith("socm: error: --cue: unknown feature 'Fins'")


def test_show_frames_the_units_a_cue_recalls(model):
    from socm import plots as plotting

    fig = plotting.domains_figure(model, recall={model.scenario_.task_ids.index("Float"): 0.6})
    frames = next(c for c in fig.axes[0].collections if c.get_gid() == "cue-recall")
    assert len(frames.get_offsets()) == int((model.labels_ == 8).sum())


# -- the bench's cues and ceiling --------------------------------------------------------
R_HAND = np.array([[1.0, 1, 0, 0], [1, 1, 1, 0], [0, 0, 1, 1]])


def test_cues_are_drawn_as_the_kind_says():
    rng = np.random.default_rng(0)
    for kind, hidden, foreign in (("partial_1", 1, 0), ("partial_half", None, 0),
                                  ("noisy", 1, 1)):
        tasks, S = draw_cues(R_HAND, kind, 5, rng)
        assert len(tasks) == 15
        for t, row in zip(tasks, S, strict=True):
            need = R_HAND[t] > 0
            n = need.sum()
            assert ((row > 0) & ~need).sum() == foreign
            assert (need & (row <= 0)).sum() == (n // 2 if hidden is None else hidden)


def test_the_bayes_ceiling_by_hand():
    """Tasks T0 = {A, B}, T1 = {A, B, C}, T2 = {C, D}: every cue of one or half hidden
    names its task, so the ceiling is 1. Add T3 = {A, D}, which another robot does
    best: the cue {A} is then T0's or T3's, half each, and half right."""
    C = np.array([[1.0, 1, 1, 0], [0, 0, 1, 1]])
    cover = socm.core.allocation.coverage(R_HAND, C)
    best = socm.core.allocation.oracle_sets(cover)
    for kind in ("partial_1", "partial_half"):
        ceiling, exact = bayes_ceiling(kind, R_HAND, best, np.zeros((0, 4)))
        assert exact and ceiling == pytest.approx(1.0)
    # Add T3 = {A, D}, best done by Q: the one-hidden cue {A} is T0's, T3's (half each).
    R = np.vstack([R_HAND, [1.0, 0, 0, 1]])
    C2 = np.array([[1.0, 1, 1, 0], [1, 0, 0, 1]])
    best = socm.core.allocation.oracle_sets(socm.core.allocation.coverage(R, C2))
    tasks, rows, weights = all_cues("partial_1", R)
    assert len(rows) == 2 + 3 + 2 + 2 and weights.sum() == pytest.approx(1.0)
    ceiling, exact = bayes_ceiling("partial_1", R, best, np.zeros((0, 4)))
    # Cues {A} (from T0 w.p. 1/4 x 1/2, from T3 w.p. 1/4 x 1/2) are ambiguous: half right;
    # every other cue names its task.
    assert exact and ceiling == pytest.approx(1 - 2 * (1 / 4) * (1 / 2) * (1 / 2))


def test_the_map_free_baselines():
    S = np.array([[1.0, 0, 0, 0], [0, 0, 1, 1]])
    C = np.array([[1.0, 1, 1, 0], [0, 0, 1, 1]])
    cover = socm.core.allocation.coverage(R_HAND, C)
    assert nearest_task(S, R_HAND, cover).tolist() == [0, 1]  # {A} -> T0 ; {C, D} -> T2
    assert stated_oracle(S, C).tolist() == [0, 1]


@pytest.mark.parametrize("seed", [1, 2])
def test_on_a_generated_scenario_socm_stays_near_the_ceiling(seed):
    scn = generate_scenario(40, 16, 6, density=0.3, seed=seed)
    from socm.research.cues import evaluate_cues

    r = evaluate_cues(scn, 2, 4, 100 + seed)
    for kind in ("partial_1", "partial_half", "noisy"):
        ratio = np.mean(r["socm"][kind]) / r["ceiling"][kind]
        assert ratio >= 0.95, (kind, ratio)
        assert np.mean(r["socm"][kind]) > np.mean(r["socm_requires"][kind]) - 1e-9
        assert math.isclose(np.mean(r["bayes"][kind]), r["ceiling"][kind])


def test_the_bench_s_cue_part_on_a_small_plan(monkeypatch):
    import dataclasses

    from socm.research import cues
    from socm.research.bench import QUICK, cue_bench, cue_markdown

    plan = dataclasses.replace(QUICK, scenarios=QUICK.scenarios[:1], seeds=1, cues_per_task=2,
                               ensemble_maps=2, ensemble_seeds=1)
    monkeypatch.setattr(cues, "MAX_ENUMERATED", 0)  # the ceiling from the sampled cues
    out = cue_bench(plan)
    assert set(out) == {"paper", "field", "generated"}
    for group in out.values():
        assert not group["exact"]
        assert set(group["methods"]) == set(cues.CUE_METHODS)
        for kind in cues.CUE_KINDS:
            ceiling = group["ceiling"][kind]["mean"]
            assert 0 < ceiling <= 1
            assert group["methods"]["bayes"][kind]["mean"] == pytest.approx(ceiling)
    text = "\n".join(cue_markdown(out))
    assert "| socm | " in text and "**generated** (cues drawn per task, seeded)" in text
