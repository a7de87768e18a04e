"""Ensembles: seeds, bootstrap, keep-best, consensus, files and a Dask cluster."""

from __future__ import annotations

import json
import re
from dataclasses import dataclass

import numpy as np
import pytest
from numpy.testing import assert_array_equal

import socm
from socm import SOCM, Ensemble, InputError, ModelFileError, NotFittedError, load_model
from socm.cli import main
from socm.core.dispatch import dispatch
from socm.core.encoding import task_inputs

NOVEL = ["Fast", "Battery >3h", "Aquatic"]


@pytest.fixture(scope="module")
def paper32():
    return Ensemble(32, random_state=0).fit("paper")


def test_members_are_the_socms_of_their_seeds(paper32):
    seeds = [int(s.generate_state(1)[0]) for s in np.random.SeedSequence(0).spawn(32)]
    assert paper32.seeds_ == seeds and len(set(seeds)) == 32
    alone = SOCM(random_state=seeds[5]).fit("paper")
    assert np.array_equal(paper32.members_[5].map_.weights_, alone.map_.weights_)


def test_same_seed_same_ensemble_different_seed_different():
    a, b = Ensemble(4, random_state=7).fit("paper"), Ensemble(4, random_state=7).fit("paper")
    c = Ensemble(4, random_state=8).fit("paper")
    for x, y in zip(a.members_, b.members_, strict=True):
        assert np.array_equal(x.map_.weights_, y.map_.weights_)
    assert not np.array_equal(a.members_[0].map_.weights_, c.members_[0].map_.weights_)


def test_paper_tests_by_consensus(paper32):
    door = paper32.allocate(task="Door")
    assert (door.robot, door.confidence, door.alternatives, door.maps) == ("Robot #2", 1.0, [], 32)
    novel = paper32.allocate(requires=NOVEL)
    assert (novel.robot, novel.confidence) == ("Robot #3", 1.0)
    stairs = paper32.allocate(symbol="Stairs", method="domain")
    assert stairs.robot == "Robot #2"
    assert stairs.confidence + sum(a["share"] for a in stairs.alternatives) == pytest.approx(1)
    d = stairs.to_dict()
    assert d["confidence"] == stairs.confidence and d["maps"] == 32 and d["robot"] == "Robot #2"
    # The associative method breaks the Stairs tie the same way on every map.
    stairs = paper32.allocate(symbol="Stairs")
    assert (stairs.robot, stairs.confidence, stairs.alternatives) == ("Robot #2", 1.0, [])


def test_consensus_is_stable_across_ensemble_seeds():
    # The paper's three tests, ten ensembles of 32 maps each: the same answer every time.
    answers = {q: set() for q in ("door", "stairs", "novel")}
    for seed in range(10):
        e = Ensemble(32, random_state=100 + seed).fit("paper")
        answers["door"].add(e.allocate(task="Door", method="domain").robot)
        answers["stairs"].add(e.allocate(symbol="Stairs", method="domain").robot)
        answers["novel"].add(e.allocate(requires=NOVEL, method="domain").robot)
    assert answers == {"door": {"Robot #2"}, "stairs": {"Robot #2"}, "novel": {"Robot #3"}}


@dataclass
class _Fixed:
    robot: str | None
    confidence: float | None = None
    consensus: float | None = None
    alternatives: list | None = None
    maps: int | None = None


class _Member:
    """A stand-in map that always answers the same robot (with a cue's confidence)."""

    def __init__(self, robot, scenario, confidence=None):
        self.robot, self.scenario_, self.confidence = robot, scenario, confidence

    def allocate(self, query=None, **keywords):
        return _Fixed(self.robot, self.confidence)


def _voting(robots, confidences=None):
    e = Ensemble(len(robots))
    scn = socm.load_scenario("paper")
    e.members_ = [_Member(r, scn, c) for r, c in
                  zip(robots, confidences or [None] * len(robots), strict=True)]
    return e.allocate(task="Door")


def test_vote_counts_shares_and_ties():
    r = _voting(["Robot #3", "Robot #1", "Robot #3", "Robot #2"])
    assert (r.robot, r.confidence, r.consensus) == ("Robot #3", 0.5, 0.5)
    assert r.alternatives == [{"robot": "Robot #1", "share": 0.25},
                              {"robot": "Robot #2", "share": 0.25}]
    tie = _voting(["Robot #3", "Robot #2", None, None, "Robot #2", "Robot #3"])
    assert (tie.robot, tie.confidence) == ("Robot #2", pytest.approx(1 / 3))
    assert [a["robot"] for a in tie.alternatives] == ["Robot #3", None]
    # a cue's answers are as sure as the maps that gave the winner say, times their share
    cue = _voting(["Robot #3", "Robot #1", "Robot #3", "Robot #3"], [0.8, 0.9, 0.6, 0.7])
    assert cue.consensus == 0.75 and cue.confidence == pytest.approx(0.75 * 0.7)


def test_allocate_many_is_the_vote_of_the_members(paper32):
    rng = np.random.default_rng(0)
    R = (rng.random((300, 13)) < 0.3).astype(float)
    R[R.sum(axis=1) == 0, 0] = 1
    batch = paper32.allocate_many(requires=R, method="domain")
    robot, share = batch.robot, batch.confidence
    assert_array_equal(batch.bmu, paper32.members_[0].allocate_many(requires=R).bmu)
    votes = np.stack([m.allocate_many(requires=R, method="domain").robot
                      for m in paper32.members_])
    for i in range(0, 300, 7):
        counts = np.bincount(votes[:, i], minlength=3)
        assert robot[i] == np.argmax(counts) and share[i] == counts.max() / 32
    names = paper32.scenario_.robot_names
    for i in range(0, 300, 37):
        features = [f for f, v in zip(paper32.scenario_.feature_names, R[i], strict=True) if v]
        assert paper32.allocate(requires=features, method="domain").robot == names[robot[i]]


def test_bootstrap_resamples_tasks_per_map():
    e = Ensemble(6, bootstrap=True, random_state=3).fit("paper")
    assert all(s.shape == (10,) and s.min() >= 0 and s.max() < 10 for s in e.samples_)
    assert len({tuple(s) for s in e.samples_}) == 6
    X = task_inputs(e.scenario_)
    first = SOCM(random_state=e.seeds_[0]).make_map(e.scenario_).fit(X[e.samples_[0]])
    assert np.array_equal(first.weights_, e.members_[0].map_.weights_)
    assert len(e.members_[0].labels_) == 64  # every unit still labelled with a task
    # The resample is not drawn from the stream that gave the map its initial weights.
    for seed, sample in zip(e.seeds_, e.samples_, strict=True):
        assert not np.array_equal(sample, np.random.default_rng(seed).integers(0, 10, 10))


class _Map:
    def __init__(self, qe, te):
        self.qe, self.te = qe, te

    def quantization_error(self):
        return self.qe

    def topographic_error(self):
        return self.te


def test_keep_the_best_maps_by_qe_and_te_ranks():
    e = Ensemble(4, keep=2, random_state=5).fit("paper")  # keeps 2 of 4 real maps
    assert len(e.members_) == len(e.seeds_) == 2
    # Four stand-in maps: QE ranks 3 0 2 1 and TE ranks 3 2 0 1 sum to 6 2 2 2, so
    # maps 1 and 2 are kept (the tie with map 3 goes to the earlier map).
    maps = [(0.5, 0.3), (0.1, 0.2), (0.3, 0.0), (0.2, 0.1)]
    e.members_ = [_Map(q, t) for q, t in maps]
    e.seeds_, e.samples_ = [10, 11, 12, 13], [None] * 4
    e._keep_best()
    assert e.seeds_ == [11, 12]
    assert [m.qe for m in e.members_] == [0.1, 0.3]


def test_bad_parameters_are_clear():
    with pytest.raises(InputError, match=r"n_maps: must be an integer in \[1, 10000\], got 0"):
        Ensemble(0).fit("paper")
    with pytest.raises(InputError, match=r"keep: must be an integer in \[1, n_maps=4\], got 5"):
        Ensemble(4, keep=5).fit("paper")
    with pytest.raises(InputError, match=r"n_jobs: must be an integer in \[1, 1024\], got 0"):
        Ensemble(3, n_jobs=0).fit("paper")
    with pytest.raises(InputError, match="sigma0: must be a number > 1, got 0.5"):
        Ensemble(2, sigma0=0.5).fit("paper")
    with pytest.raises(InputError, match="scheduler: must be an address such as "
                                         "tcp://host:8786, got 'not a url'"):
        Ensemble(2, scheduler="not a url").fit("paper")
    with pytest.raises(TypeError, match="unexpected keyword argument 'lattice'"):
        Ensemble(2, lattice=8)
    with pytest.raises(TypeError, match="positional"):
        Ensemble(2, False)  # everything after n_maps is keyword-only


def test_file_round_trip_and_bytes(tmp_path, paper32):
    a, b = tmp_path / "a.npz", tmp_path / "b.npz"
    paper32.save(a)
    paper32.save(b)
    assert a.read_bytes() == b.read_bytes()
    loaded = Ensemble.load(a)
    assert isinstance(load_model(a), Ensemble) and loaded.seeds_ == paper32.seeds_
    for x, y in zip(loaded.members_, paper32.members_, strict=True):
        assert np.array_equal(x.map_.weights_, y.map_.weights_)
        assert np.array_equal(x.domains_, y.domains_)
    assert loaded.allocate(symbol="Stairs").to_dict() == paper32.allocate(symbol="Stairs").to_dict()
    boot = Ensemble(3, bootstrap=True, keep=2, random_state=2).fit("paper")
    boot.save(tmp_path / "boot.npz")
    back = Ensemble.load(tmp_path / "boot.npz")
    assert back.bootstrap and [list(s) for s in back.samples_] == [list(s) for s in boot.samples_]


def test_each_kind_of_model_loads_as_itself(tmp_path, paper32, paper):
    paper32.save(tmp_path / "e.npz")
    paper.save(tmp_path / "m.npz")
    assert isinstance(load_model(tmp_path / "m.npz"), SOCM)
    with pytest.raises(ModelFileError, match=r"e\.npz: holds an ensemble of maps; read it with "
                       r"socm\.Ensemble\.load or socm\.load_model"):
        SOCM.load(tmp_path / "e.npz")
    with pytest.raises(ModelFileError, match=r"m\.npz: holds a single map; read it with "
                       r"socm\.SOCM\.load or socm\.load_model"):
        Ensemble.load(tmp_path / "m.npz")


def test_consensus_ranking_and_dispatch(paper32, tmp_path, capsys):
    rng = np.random.default_rng(1)
    R = (rng.random((200, 13)) < 0.3).astype(float)
    R[R.sum(axis=1) == 0, 0] = 1.0
    ranks = paper32.rank_many(requires=R)
    assert_array_equal(ranks[:, 0], paper32.allocate_many(requires=R).robot)
    assert all(sorted(row) == [0, 1, 2] for row in ranks.tolist())
    # The paper's batch: as for a single map (README), by consensus.
    d = dispatch(paper32, ["Door", "Stairs", {"requires": NOVEL}])
    assert [(a["task"], a["robot"]) for a in d.assignments] == [
        ("Door", "Robot #2"), ("Stairs", "Robot #1"), ("Fast+Battery >3h+Aquatic", "Robot #3")]
    paper32.save(tmp_path / "e.npz")
    (tmp_path / "t.yaml").write_text("tasks: [Door, Stairs]\n", encoding="utf-8")
    assert main(["dispatch", str(tmp_path / "e.npz"), str(tmp_path / "t.yaml"), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert [a["robot"] for a in out["assignments"]] == ["Robot #2", "Robot #1"]


def test_an_unfitted_ensemble_says_so():
    with pytest.raises(NotFittedError, match="this Ensemble is not fitted yet; call fit first"):
        Ensemble(2).allocate(task="Door")


@pytest.mark.slow
def test_dask_cluster_gives_the_local_result():
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=True,
                                  dashboard_address=None) as cluster:
        remote = Ensemble(6, bootstrap=True, random_state=11,
                          scheduler=cluster.scheduler_address).fit("paper")
    local = Ensemble(6, bootstrap=True, random_state=11).fit("paper")
    for x, y in zip(remote.members_, local.members_, strict=True):
        assert np.array_equal(x.map_.weights_, y.map_.weights_)
    assert remote.allocate(task="Door").to_dict() == local.allocate(task="Door").to_dict()


def test_unreachable_scheduler_is_one_clear_error(monkeypatch):
    pytest.importorskip("distributed")
    monkeypatch.setattr(socm.core.ensemble, "SCHEDULER_TIMEOUT", "0.5s")
    with pytest.raises(InputError, match="cannot reach the Dask scheduler at tcp://127.0.0.1:9"):
        Ensemble(2, scheduler="tcp://127.0.0.1:9").fit("paper")


def test_cli_ensemble_train_allocate_show(tmp_path, capsys):
    import json

    from socm.cli import main

    model = tmp_path / "ens.npz"
    assert main(["train", "paper", "-o", str(model), "--ensemble", "8", "--seed", "3"]) == 0
    assert re.search(r"maps\s+│\s+8 trained\s", capsys.readouterr().out)
    assert main(["allocate", str(model), "--task", "Door", "--json"]) == 0
    obj = json.loads(capsys.readouterr().out)
    assert (obj["robot"], obj["confidence"], obj["alternatives"], obj["maps"]) == (
        "Robot #2", 1.0, [], 8)
    expected = Ensemble(8, random_state=3).fit("paper").allocate(task="Door").to_dict()
    assert obj == expected
    assert main(["show", str(model), "-o", str(tmp_path / "e.png"), "--task", "Door"]) == 0
    assert (tmp_path / "e.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    capsys.readouterr()
    assert main(["train", "paper", "-o", str(tmp_path / "x.npz"), "--keep", "3"]) == 2
    assert capsys.readouterr().err.strip() == (
        "socm: error: --bootstrap, --keep, --scheduler and --jobs go with --ensemble K")
    assert main(["train", "paper", "-o", str(tmp_path / "x.npz"), "--ensemble", "2",
                 "--keep", "3"]) == 2
    assert capsys.readouterr().err.strip() == "socm: error: --keep 3 is more than --ensemble 2"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["e.png", "ens.npz"]
