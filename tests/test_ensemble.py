"""Ensembles: seeds, bootstrap, keep-best, consensus, files and a Dask cluster."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

import socm
from socm import SOCM, Ensemble, InputError
from socm.encoding import task_inputs
from socm.ensemble import _member_seeds

NOVEL = ["Fast", "Battery >3h", "Aquatic"]


@pytest.fixture(scope="module")
def paper32():
    return Ensemble(32, random_state=0).fit("paper")


def test_members_are_the_socms_of_their_seeds(paper32):
    seeds = _member_seeds(0, 32)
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


class _Member:
    """A stand-in map that always answers the same robot."""

    def __init__(self, robot, scenario):
        self.robot, self.scenario_ = robot, scenario

    def allocate(self, **query):
        return _Fixed(self.robot)


def _voting(robots):
    e = Ensemble(len(robots))
    scn = socm.load_scenario("paper")
    e.members_ = [_Member(r, scn) for r in robots]
    return e.allocate(task="Door")


def test_vote_counts_shares_and_ties():
    r = _voting(["Robot #3", "Robot #1", "Robot #3", "Robot #2"])
    assert (r.robot, r.confidence) == ("Robot #3", 0.5)
    assert r.alternatives == [{"robot": "Robot #1", "share": 0.25},
                              {"robot": "Robot #2", "share": 0.25}]
    tie = _voting(["Robot #3", "Robot #2", None, None, "Robot #2", "Robot #3"])
    assert (tie.robot, tie.confidence) == ("Robot #2", pytest.approx(1 / 3))
    assert [a["robot"] for a in tie.alternatives] == ["Robot #3", None]


def test_allocate_many_is_the_vote_of_the_members(paper32):
    rng = np.random.default_rng(0)
    R = (rng.random((300, 13)) < 0.3).astype(float)
    R[R.sum(axis=1) == 0, 0] = 1
    robot, share = paper32.allocate_many(requires=R, method="domain")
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


def test_keep_the_best_maps_by_qe_and_te_ranks():
    full = Ensemble(8, random_state=5).fit("paper")
    kept = Ensemble(8, keep=3, random_state=5).fit("paper")
    X = task_inputs(full.scenario_)
    qe = np.array([m.map_.quantization_error(X) for m in full.members_])
    te = np.array([m.map_.topographic_error(X) for m in full.members_])
    rank = np.argsort(np.argsort(qe, kind="stable")) + np.argsort(np.argsort(te, kind="stable"))
    expected = sorted(np.argsort(rank, kind="stable")[:3].tolist())
    assert kept.seeds_ == [full.seeds_[i] for i in expected]


def test_bad_parameters_are_clear():
    with pytest.raises(InputError, match="n_maps must be an integer >= 1, got 0"):
        Ensemble(0).fit("paper")
    with pytest.raises(InputError, match=r"keep must be an integer in \[1, n_maps=4\], got 5"):
        Ensemble(4, keep=5).fit("paper")
    with pytest.raises(InputError, match="unexpected keyword argument 'lattice'"):
        Ensemble(2, lattice=8).fit("paper")


def test_file_round_trip_and_bytes(tmp_path, paper32):
    a, b = tmp_path / "a.npz", tmp_path / "b.npz"
    paper32.save(a)
    paper32.save(b)
    assert a.read_bytes() == b.read_bytes()
    loaded = SOCM.load(a)
    assert isinstance(loaded, Ensemble) and loaded.seeds_ == paper32.seeds_
    for x, y in zip(loaded.members_, paper32.members_, strict=True):
        assert np.array_equal(x.map_.weights_, y.map_.weights_)
        assert np.array_equal(x.domains_, y.domains_)
    assert loaded.allocate(symbol="Stairs").to_dict() == paper32.allocate(symbol="Stairs").to_dict()
    boot = Ensemble(3, bootstrap=True, keep=2, random_state=2).fit("paper")
    boot.save(tmp_path / "boot.npz")
    back = SOCM.load(tmp_path / "boot.npz")
    assert back.bootstrap and [list(s) for s in back.samples_] == [list(s) for s in boot.samples_]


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


def test_unreachable_scheduler_is_one_clear_error():
    pytest.importorskip("distributed")
    with pytest.raises(InputError, match="cannot reach the Dask scheduler at tcp://127.0.0.1:9"):
        Ensemble(2, scheduler="tcp://127.0.0.1:9").fit("paper")


def test_cli_ensemble_train_allocate_show(tmp_path, capsys):
    import json

    from socm.cli import main

    model = tmp_path / "ens.npz"
    assert main(["train", "paper", "-o", str(model), "--ensemble", "8", "--seed", "3"]) == 0
    assert "8 of 8 trained" in capsys.readouterr().out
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
        "socm: error: --bootstrap, --keep and --scheduler go with --ensemble K")
    assert main(["train", "paper", "-o", str(tmp_path / "x.npz"), "--ensemble", "2",
                 "--keep", "3"]) == 2
    assert capsys.readouterr().err.strip() == "socm: error: --keep 3 is more than --ensemble 2"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["e.png", "ens.npz"]
