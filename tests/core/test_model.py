"""The SOCM: contextual map, nested domains, the paper's tests, batch queries, model files."""

from __future__ import annotations

import io
import json
import pathlib
import time
import zipfile

import numpy as np
import pytest
from numpy.testing import assert_array_equal

import socm
from socm.core.encoding import requirement_matrix, robot_inputs, task_inputs

FEATURES = ["Infrared", "Ultrasonic", "Camera", "CO2 detector", "Pan-tilt", "Arm", "Deploy O2",
            "Mobile", "Fast", "Battery >3h", "Land", "Aquatic", "Small"]
TASKS = ["Door", "PU", "PD", "Fire-D", "Stairs", "R-S", "PTR", "PTW", "Float", "Fire-ex"]
ROBOTS = ["Robot #1", "Robot #2", "Robot #3"]
# Table II, as feature lists.
ROBOT_2 = ["Ultrasonic", "Camera", "Arm", "Mobile", "Land"]
DOOR = ["Infrared", "Ultrasonic", "Camera", "Pan-tilt", "Arm", "Mobile", "Land"]  # Table I
NOVEL = ["Fast", "Battery >3h", "Aquatic"]  # the paper's third test


@pytest.fixture(scope="module")
def model(paper):
    return paper  # the shared paper model (conftest.py), by the name used here


def tiny():
    """Two tasks, three features, two robots that each do exactly one task."""
    return socm.Scenario.model_validate({
        "name": "tiny",
        "features": [{"name": "A", "group": "sensor"}, {"name": "B", "group": "actuator"},
                     {"name": "C", "group": "descriptor"}],
        "tasks": [{"id": "T0", "requires": ["A", "B"]}, {"id": "T1", "requires": ["C"]}],
        "robots": [{"name": "R0", "capabilities": ["A", "B"]},
                   {"name": "R1", "capabilities": ["C"]}],
    })


# -- the fitted map -------------------------------------------------------------------------
def test_paper_lattice_is_8x8(model):
    assert model.lattice_shape == (8, 8)
    assert model.map_.weights_.shape == (8, 8, 23)
    assert model.labels_.shape == model.domains_.shape == (64,)
    assert model.task_bmus_.shape == (10,)
    assert model.map_.qe_history_.shape == (40,)


def test_each_task_wins_its_own_bmu(model):
    assert_array_equal(model.labels_[model.task_bmus_], np.arange(10))
    assert len(set(model.task_bmus_.tolist())) == 10
    # The task BMUs are the map's eq. 3 winners.
    assert_array_equal(model.task_bmus_, model.map_.predict(task_inputs(model.scenario_)))


def test_contextual_map_and_domains_by_hand(model):
    W = model.map_.codebook_
    X = task_inputs(model.scenario_)
    R = robot_inputs(model.scenario_)
    labels = [int(np.argmin([np.linalg.norm(w - x) for x in X])) for w in W]
    owners = [int(np.argmin([np.linalg.norm(w - r) for r in R])) for w in W]
    assert_array_equal(model.labels_, labels)
    assert_array_equal(model.domains_, owners)  # "unit" mode: nearest robot vector
    assert set(model.domains_.tolist()) == {0, 1, 2}  # every robot has a domain


def test_task_domains_give_whole_clusters_to_one_robot(model):
    m = socm.SOCM(random_state=0, domains="task").fit("paper")
    R = robot_inputs(m.scenario_)
    W = m.map_.codebook_
    for t in range(10):
        owners = set(m.domains_[m.labels_ == t].tolist())
        nearest = int(np.argmin(np.linalg.norm(W[m.task_bmus_[t]] - R, axis=1)))
        assert owners == {nearest}, TASKS[t]
    # Same map as "unit" mode; only the domains are decided differently.
    unit = model
    assert np.array_equal(m.map_.weights_, unit.map_.weights_)
    assert_array_equal(m.labels_, unit.labels_)


def test_unknown_domain_mode():
    with pytest.raises(socm.ParameterError,
                       match="domains: must be one of unit, task, got 'area'"):
        socm.SOCM(random_state=0, iterations=10, domains="area").fit("paper")


# -- the paper's three tests (section III) -------------------------------------------------
def test_door_goes_to_robot_2(model):
    a = model.allocate(task="Door")
    assert a.robot == "Robot #2"
    assert a.query == socm.Query.of(task="Door")
    assert a.query.to_dict() == {"task": "Door"}
    assert a.nearest_task == "Door"
    assert a.bmu == divmod(int(model.task_bmus_[0]), 8)
    assert a.requirements == dict.fromkeys(DOOR, 1.0)
    # Against Table II: Robot #2 has five of Door's seven features.
    assert a.covered == ["Ultrasonic", "Camera", "Arm", "Mobile", "Land"]
    assert a.missing == ["Infrared", "Pan-tilt"]
    assert a.feasible is False
    assert [r["robot"] for r in a.ranking][0] == "Robot #2"
    assert sorted(r["robot"] for r in a.ranking) == ROBOTS
    d = [r["distance"] for r in a.ranking]
    assert d == sorted(d)
    x = task_inputs(model.scenario_)[0]
    assert a.distance == pytest.approx(np.linalg.norm(x - model.map_.weights_[a.bmu]),
                                       rel=1e-12)


def test_novel_task_goes_to_robot_3(model):
    a = model.allocate(requires=NOVEL)
    assert a.robot == "Robot #3"
    assert a.query.to_dict() == {"requires": dict.fromkeys(NOVEL, 1.0)}
    assert a.covered == ["Fast", "Aquatic"]
    assert a.missing == ["Battery >3h"]
    assert a.feasible is False


def test_symbol_only_query(model):
    a = model.allocate(symbol="Stairs")
    assert a.query == socm.Query("symbol", "Stairs")
    # Judged on what was learned for the task.
    assert a.requirements == model.scenario_.tasks[4].requires
    assert a.requirements == model.allocate(task="Stairs").requirements
    assert a.robot == "Robot #2"  # the paper's second test, at seed 0
    assert a.covered == ["Ultrasonic", "Camera", "Mobile", "Land"]
    assert a.missing == ["Infrared", "Pan-tilt"]


def test_paper_results_hold_across_seeds():
    door = novel = 0
    for seed in range(100):
        m = socm.SOCM(random_state=seed).fit("paper")
        door += m.allocate(task="Door").robot == "Robot #2"
        novel += m.allocate(requires=NOVEL).robot == "Robot #3"
        assert_array_equal(m.labels_[m.task_bmus_], np.arange(10))
    assert door >= 95
    assert novel >= 95


def test_tiny_scenario_is_obvious_and_feasible():
    m = socm.SOCM(random_state=0).fit(tiny())
    assert m.lattice_shape == (4, 4)  # eq. 1: Obs = 6, M = 12.2 -> 4 x 4
    for query, robot, covered in [({"task": "T0"}, "R0", ["A", "B"]),
                                  ({"task": "T1"}, "R1", ["C"]),
                                  ({"symbol": "T0"}, "R0", ["A", "B"]),
                                  ({"symbol": "T1"}, "R1", ["C"]),
                                  ({"requires": ["A", "B"]}, "R0", ["A", "B"]),
                                  ({"requires": ["C"]}, "R1", ["C"])]:
        a = m.allocate(**query)
        assert (a.robot, a.covered, a.missing, a.feasible) == (robot, covered, [], True)
    a = m.allocate(requires=["A"])
    assert (a.robot, a.feasible) == ("R0", True)
    d = a.to_dict()
    assert d["robot"] == "R0" and d["feasible"] is True and d["missing"] == []
    assert json.loads(json.dumps(d)) == d


def test_weighted_query_scale_does_not_matter(model):
    # A query's vector is normalised (eq. 2), so uniform weights give the same BMU,
    # even weights so small that their squares underflow.
    base = model.allocate(requires=NOVEL)
    for w in (0.5, 1e-3, 1e-170):
        a = model.allocate(requires=dict.fromkeys(NOVEL, w))
        assert (a.robot, a.bmu) == (base.robot, base.bmu)
        assert a.bmu[0] >= 0
        assert a.distance == pytest.approx(base.distance, rel=1e-12)
    rows = np.zeros((3, 13))
    rows[:, [8, 9, 11]] = np.array([1.0, 1e-3, 1e-170])[:, None]
    batch = model.allocate_many(requires=rows)
    assert_array_equal(batch.bmu, [base.bmu[0] * 8 + base.bmu[1]] * 3)


def test_query_needs_exactly_one_kind(model):
    with pytest.raises(socm.InputError, match="give exactly one of task, symbol, requires or cue$"):
        model.allocate()
    with pytest.raises(socm.InputError, match=r"\(got task, requires\)"):
        model.allocate(task="Door", requires=["Arm"])
    with pytest.raises(socm.InputError, match="give exactly one of requires, task, symbol or cue"):
        model.allocate_many(task=["Door"], symbol=["Door"])


def test_unfitted_model():
    with pytest.raises(socm.NotFittedError, match="this SOCM is not fitted yet"):
        socm.SOCM().allocate(task="Door")
    with pytest.raises(socm.NotFittedError):
        socm.SOCM().lattice_shape  # noqa: B018


# -- batch allocation ----------------------------------------------------------------------
def _loop(model, **query):
    robots = model.scenario_.robot_names
    out = [model.allocate(**query) for query in _queries(**query)]
    return (np.array([robots.index(a.robot) for a in out]),
            np.array([a.bmu[0] * model.lattice_shape[1] + a.bmu[1] for a in out]))


def _queries(task=None, symbol=None, requires=None):
    if task is not None:
        return [{"task": t} for t in task]
    if symbol is not None:
        return [{"symbol": s} for s in symbol]
    return [{"requires": r} for r in requires]


def test_allocate_many_tasks_and_symbols(model):
    for kind in ("task", "symbol"):
        ids = TASKS + ["Door", "Float"]
        batch = model.allocate_many(**{kind: ids})
        robot, bmu = _loop(model, **{kind: ids})
        assert_array_equal(batch.robot, robot)
        assert_array_equal(batch.bmu, bmu)
    assert_array_equal(model.allocate_many(task=TASKS).bmu, model.task_bmus_)


def test_allocate_many_requirement_rows(model):
    TABLE_I = requirement_matrix(model.scenario_)  # checked against the paper in test_encoding
    names = [[FEATURES[j] for j in np.flatnonzero(row)] for row in TABLE_I]
    from_array = model.allocate_many(requires=TABLE_I)
    from_names = model.allocate_many(requires=names)
    robot, bmu = _loop(model, requires=names)
    for batch in (from_array, from_names):
        assert_array_equal(batch.robot, robot)
        assert_array_equal(batch.bmu, bmu)
    novel = np.zeros((1, 13))
    novel[0, [8, 9, 11]] = 1
    assert ROBOTS[int(model.allocate_many(requires=novel).robot[0])] == "Robot #3"


def test_allocate_many_random_rows(model):
    rng = np.random.default_rng(42)
    R = (rng.random((200, 13)) < 0.35).astype(float)
    R[R.sum(axis=1) == 0, 0] = 1.0  # every query names a feature
    names = [[FEATURES[j] for j in np.flatnonzero(row)] for row in R]
    robot, bmu = _loop(model, requires=names)
    for given in (R, names, R.astype(np.float32), R.astype(bool)):
        batch = model.allocate_many(requires=given)
        assert batch.robot.shape == batch.bmu.shape == (200,)
        assert_array_equal(batch.robot, robot)
        assert_array_equal(batch.bmu, bmu)
    # Weighted rows too: allocate with a weight mapping agrees with the batch.
    W = R * rng.uniform(0.1, 1.0, R.shape)
    batch = model.allocate_many(requires=W)
    robot, bmu = _loop(model, requires=[{FEATURES[j]: float(row[j]) for j in np.flatnonzero(row)}
                                        for row in W])
    assert_array_equal(batch.robot, robot)
    assert_array_equal(batch.bmu, bmu)
    assert set(batch.robot.tolist()) <= {0, 1, 2}


def test_allocate_many_empty(model):
    batch = model.allocate_many(requires=np.zeros((0, 13)))
    assert batch.robot.shape == batch.bmu.shape == (0,)


def test_all_zero_requirement_row_is_named(model):
    R = np.eye(13)[:4].copy()
    R[2] = 0.0
    with pytest.raises(socm.InputError, match="requires row 2 is all zeros: a query needs at "
                                              "least one feature"):
        model.allocate_many(requires=R)


@pytest.mark.parametrize("shape", [(3, 12), (3, 14), (13,), (2, 13, 1), (3, 23)])
def test_wrong_requirement_shapes(model, shape):
    with pytest.raises(socm.InputError, match=r"requires must have shape \(n, 13\) \(one "
                                              rf"column per feature\), got \({shape[0]},"):
        model.allocate_many(requires=np.ones(shape))


@pytest.mark.parametrize("value", [1.5, -0.5, np.nan, np.inf])
def test_requirement_values_outside_unit_interval(model, value):
    R = np.eye(13)[:2].copy()
    R[1, 3] = value
    with pytest.raises(socm.InputError, match=r"requires weights must be finite and in \[0, 1\]"):
        model.allocate_many(requires=R)


def test_empty_name_list_in_batch(model):
    with pytest.raises(socm.InputError, match="must name at least one feature"):
        model.allocate_many(requires=[["Camera"], []])


# -- model files -----------------------------------------------------------------------------
QUERIES = [{"task": "Door"}, {"symbol": "Stairs"}, {"requires": NOVEL}, {"task": "PTW"},
           {"requires": {"Camera": 0.5, "Small": 1.0}}]


def test_save_load_round_trip(model, tmp_path):
    path = tmp_path / "model.npz"
    model.save(path)
    loaded = socm.SOCM.load(path)
    assert np.array_equal(loaded.map_.weights_, model.map_.weights_)
    assert np.array_equal(loaded.map_.qe_history_, model.map_.qe_history_)
    assert_array_equal(loaded.labels_, model.labels_)
    assert_array_equal(loaded.domains_, model.domains_)
    assert_array_equal(loaded.task_bmus_, model.task_bmus_)
    assert loaded.get_params() == model.get_params()
    assert loaded.scenario_ == model.scenario_
    assert loaded.lattice_shape == (8, 8)
    for q in QUERIES:
        assert loaded.allocate(**q) == model.allocate(**q)
    R = (np.random.default_rng(0).random((50, 13)) < 0.4).astype(float)
    R[:, 2] = 1.0
    assert_array_equal(loaded.allocate_many(requires=R).bmu, model.allocate_many(requires=R).bmu)
    # Loaded and saved again: the same file.
    again = tmp_path / "again.npz"
    loaded.save(again)
    assert again.read_bytes() == path.read_bytes()


def test_round_trip_of_task_domains_and_weighted_scenario(tmp_path):
    scn = socm.Scenario.model_validate({
        "name": "weighted",
        "features": [{"name": "A", "group": "sensor"}, {"name": "B", "group": "sensor"}],
        "tasks": [{"id": "T0", "requires": {"A": 0.5, "B": 1.0}}, {"id": "T1", "requires": ["A"]}],
        "robots": [{"name": "R", "capabilities": {"A": 0.25}}, {"name": "S",
                                                                "capabilities": ["B"]}],
    })
    m = socm.SOCM(rows=3, cols=2, iterations=300, random_state=7, domains="task").fit(scn)
    m.save(tmp_path / "m.npz")
    loaded = socm.SOCM.load(tmp_path / "m.npz")
    assert loaded.scenario_ == scn
    assert loaded.scenario_.robots[0].capabilities == {"A": 0.25}
    assert loaded.domains == "task"
    assert loaded.lattice_shape == (3, 2)
    assert np.array_equal(loaded.map_.weights_, m.map_.weights_)
    assert_array_equal(loaded.domains_, m.domains_)


def test_saving_twice_gives_identical_bytes(model, tmp_path, monkeypatch):
    a, b = tmp_path / "a.npz", tmp_path / "b.npz"
    model.save(a)
    # A different clock must not change the bytes (no timestamps in the archive).
    monkeypatch.setattr(time, "time", lambda: 2_000_000_000.0)
    model.save(b)
    assert a.read_bytes() == b.read_bytes()
    assert zipfile.ZipFile(a).namelist() == [f"{m}.npy" for m in
                                             ("format", "version", "weights", "qe_history",
                                              "params", "scenario")]


def test_same_seed_fits_save_identical_bytes(tmp_path):
    paths = []
    for k in range(2):
        m = socm.SOCM(random_state=12, iterations=500).fit("paper")
        paths.append(tmp_path / f"fit{k}.npz")
        m.save(paths[-1])
    assert paths[0].read_bytes() == paths[1].read_bytes()
    other = tmp_path / "other.npz"
    socm.SOCM(random_state=13, iterations=500).fit("paper").save(other)
    assert other.read_bytes() != paths[0].read_bytes()


def test_save_needs_integer_seed_and_fitted_model(tmp_path):
    m = socm.SOCM(random_state=np.random.default_rng(0), iterations=10).fit("paper")
    with pytest.raises(socm.InputError, match="only models seeded with an integer"):
        m.save(tmp_path / "m.npz")
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(socm.NotFittedError):
        socm.SOCM().save(tmp_path / "m.npz")
    with pytest.raises(socm.InputError, match="does not exist"):
        socm.SOCM(random_state=0, iterations=10).fit("paper").save(tmp_path / "no" / "m.npz")


@pytest.fixture
def saved(model, tmp_path):
    path = tmp_path / "good.npz"
    model.save(path)
    return path


def _rewrite(saved, target, **members):
    with np.load(saved) as data:
        arrays = {k: data[k] for k in data.files}
    arrays.update(members)
    np.savez(target, **arrays)
    return target


def _expect_model_file_error(path, *fragments):
    with pytest.raises(socm.ModelFileError) as info:
        socm.SOCM.load(path)
    message = str(info.value)
    assert str(path) in message
    for fragment in fragments:
        assert fragment in message
    return message


def test_load_truncated_file(saved, tmp_path):
    data = saved.read_bytes()
    for cut, reason in ((0, "not a socm model file (not an .npz archive)"),
                        (3, "not a socm model file (not an .npz archive)"),
                        (10, "not a readable socm model file"),
                        (len(data) // 2, "not a readable socm model file"),
                        (len(data) - 30, "not a readable socm model file")):
        path = tmp_path / f"cut{cut}.npz"
        path.write_bytes(data[:cut])
        _expect_model_file_error(path, reason)


def test_load_random_bytes_and_text(tmp_path):
    junk = tmp_path / "junk.npz"
    junk.write_bytes(np.random.default_rng(0).bytes(2000))
    _expect_model_file_error(junk, "not a socm model file (not an .npz archive)")
    text = tmp_path / "notes.npz"
    text.write_text("weights: 1 2 3\n")
    _expect_model_file_error(text, "not a socm model file (not an .npz archive)")


def test_load_corrupted_archive(saved, tmp_path, model):
    # Flipped bytes anywhere: a ModelFileError, or (metadata only) the same model.
    data = saved.read_bytes()
    path = tmp_path / "flipped.npz"
    for pos in range(0, len(data), 53):
        flipped = bytearray(data)
        flipped[pos] ^= 0xFF
        path.write_bytes(bytes(flipped))
        try:
            loaded = socm.SOCM.load(path)
        except socm.ModelFileError as exc:
            assert str(path) in str(exc)
        else:
            assert np.array_equal(loaded.map_.weights_, model.map_.weights_)


def test_load_npz_without_format_member(tmp_path):
    path = tmp_path / "other.npz"
    np.savez(path, weights=np.zeros((8, 8, 23)))
    _expect_model_file_error(path, "not a socm model file (it has no socm 'format' member)")


def test_load_wrong_format_string(saved, tmp_path):
    path = _rewrite(saved, tmp_path / "fmt.npz", format=np.array("other-model"))
    _expect_model_file_error(path, "not a socm model file")


def test_load_npy_file(tmp_path):
    path = tmp_path / "array.npy"
    np.save(path, np.arange(5))
    _expect_model_file_error(path, "not a socm model file")


def test_load_missing_member(saved, tmp_path):
    with np.load(saved) as data:
        arrays = {k: data[k] for k in data.files if k != "qe_history"}
    path = tmp_path / "partial.npz"
    np.savez(path, **arrays)
    _expect_model_file_error(path, "damaged socm model file (missing qe_history)")


def test_load_wrong_version(saved, tmp_path):
    path = _rewrite(saved, tmp_path / "v2.npz", version=np.array(2))
    _expect_model_file_error(path, "model file version 2 is not supported", "reads version 1")
    path = _rewrite(saved, tmp_path / "vx.npz", version=np.array("two"))
    _expect_model_file_error(path, "damaged socm model file", "not an integer")


@pytest.mark.parametrize(
    ("member", "value", "fragment"),
    [("params", "{not json", "damaged socm model file"),
     ("params", json.dumps({"rows": None, "colour": 3}), "damaged socm model file"),
     ("params", json.dumps({"random_state": 0, "domains": "area"}),
      "params: domains: must be one of unit, task, got 'area'"),
     ("scenario", "{}", "damaged socm model file"),
     ("weights", "text", "damaged socm model file"),
     ("qe_history", "text", "damaged socm model file")],
)
def test_load_damaged_members(saved, tmp_path, member, value, fragment):
    path = _rewrite(saved, tmp_path / "damaged.npz", **{member: np.array(value)})
    _expect_model_file_error(path, fragment)


@pytest.mark.parametrize(("member", "value", "code", "fragment"), [
    ("params", "[" * 5000 + "]" * 5000, "too_deep", "nested deeper than 32 levels"),
    ("scenario", '{"features": ' + "[" * 100 + "]" * 100 + "}", "too_deep", "nested deeper"),
    ("params", '{"random_state": ' + "9" * 5000 + "}", "too_large", "5,000 digits"),
    ("params", '{"rows": 8, "rows": 9}', "duplicate_key", "rows"),
], ids=["deep params", "deep scenario", "long integer", "repeated key"])
def test_crafted_json_members_are_one_error_of_the_contract(saved, tmp_path, member, value,
                                                            code, fragment):
    path = _rewrite(saved, tmp_path / "crafted.npz", **{member: np.array(value)})
    with pytest.raises(socm.ModelFileError) as info:
        socm.SOCM.load(path)
    assert info.value.code == code and fragment in str(info.value)
    assert f"damaged socm model file ({member}: " in str(info.value)


@pytest.mark.parametrize(("weights", "reason"), [
    (np.zeros((8, 8, 22)), "weights of shape (8, 8, 22) are not a lattice of the scenario's "
                           "23 dimensions"),
    (np.zeros((64, 23)), "weights of shape (64, 23) are not a lattice"),
    (np.zeros((0, 8, 23)), "weights of shape (0, 8, 23) are not a lattice"),
    (np.full((8, 8, 23), np.nan), "weights that are not finite numbers"),
])
def test_load_weights_that_are_no_lattice(saved, tmp_path, weights, reason):
    path = _rewrite(saved, tmp_path / "w.npz", weights=weights)
    message = _expect_model_file_error(path, f"damaged socm model file ({reason}")
    assert message.count("damaged") == 1  # said once, not wrapped again


def test_load_params_that_are_no_mapping(saved, tmp_path):
    path = _rewrite(saved, tmp_path / "p.npz", params=np.array("[1, 2]"))
    _expect_model_file_error(path, "damaged socm model file (params is not a mapping)")


def test_load_missing_file_and_directory(tmp_path):
    _expect_model_file_error(tmp_path / "absent.npz", "no such model file")
    _expect_model_file_error(tmp_path, "not a readable socm model file")


class _Bomb:
    """Unpickling this creates a file: proof that a loader ran pickle."""

    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (pathlib.Path.touch, (pathlib.Path(self.marker),))


@pytest.mark.parametrize("member", ["weights", "format", "params"])
def test_object_arrays_are_rejected_not_unpickled(saved, tmp_path, member):
    marker = tmp_path / "unpickled"
    bomb = np.empty(1, dtype=object)
    bomb[0] = _Bomb(str(marker))
    path = _rewrite(saved, tmp_path / "bomb.npz", **{member: bomb})
    # The file really holds a pickle that would run.
    with np.load(path, allow_pickle=True) as data:
        data[member]
    assert marker.exists()
    marker.unlink()
    _expect_model_file_error(path, "not a readable socm model file")
    assert not marker.exists()


def test_loader_uses_np_load_without_pickle(saved, monkeypatch):
    calls = []
    real = np.load

    def spy(*args, **kwargs):
        calls.append(kwargs)
        return real(*args, **kwargs)

    monkeypatch.setattr(np, "load", spy)
    socm.SOCM.load(saved)
    assert calls == [{"allow_pickle": False}]


def test_a_header_claiming_more_than_the_file_holds_is_refused(saved, tmp_path):
    # 4000^3 doubles (477 GiB) claimed, 8 bytes held: refused before any allocation.
    path = tmp_path / "huge.npz"
    with np.load(saved) as data:
        arrays = {k: data[k] for k in data.files if k != "weights"}
    np.savez(path, **arrays)
    header = io.BytesIO()
    np.lib.format.write_array_header_1_0(
        header, {"descr": "<f8", "fortran_order": False, "shape": (4000, 4000, 4000)})
    with zipfile.ZipFile(path, "a") as archive:
        archive.writestr("weights.npy", header.getvalue() + bytes(8))  # magic included
    _expect_model_file_error(path, "damaged socm model file (weights: its header claims "
                             "shape (4000, 4000, 4000), which is not what it holds)")


def test_lattice_parameters_must_match_the_weights(saved, tmp_path):
    with np.load(saved) as data:
        params = json.loads(str(data["params"]))
    params["rows"] = 3
    path = _rewrite(saved, tmp_path / "rows.npz", params=np.array(json.dumps(params)))
    _expect_model_file_error(path, "damaged socm model file (rows = 3, but the weights have 8)")


def test_estimator_conventions():
    """Keyword-only parameters after the lattice, params from the signature, and the
    constraint table checked by fit with the library's own error."""
    with pytest.raises(TypeError, match="positional"):
        socm.SOCM(8, 8, 2000)
    m = socm.SOCM(random_state=3)
    assert list(m.get_params()) == ["rows", "cols", "iterations", "sigma0", "eta0",
                                    "random_state", "domains", "qe_interval", "algorithm"]
    assert m.set_params(iterations=50) is m and m.iterations == 50
    assert repr(m).startswith("SOCM(rows=None, cols=None, iterations=50,")
    with pytest.raises(socm.ParameterError, match="invalid parameter 'lattice' for SOCM") as e:
        m.set_params(lattice=8)
    assert e.value.code == "invalid_parameter"
    for params, code, loc in (({"sigma0": 0.5}, "out_of_range", ("sigma0",)),
                              ({"domains": "x"}, "invalid_choice", ("domains",)),
                              ({"iterations": "many"}, "wrong_type", ("iterations",)),
                              ({"rows": 10**6, "cols": 8}, "out_of_range", ("rows",))):
        with pytest.raises(socm.ParameterError) as info:
            socm.SOCM(**params).fit("paper")
        assert (info.value.code, info.value.loc) == (code, loc)
        assert isinstance(info.value, ValueError)  # what code written before 0.2 caught


def test_one_protocol_for_a_map_and_an_ensemble(paper):
    single = paper
    ensemble = socm.Ensemble(3, random_state=0).fit("paper")
    for model in (single, ensemble):
        assert isinstance(model, socm.Allocator)
        a = model.allocate(task="Door")
        assert type(a) is socm.Allocation and a.robot == "Robot #2"
        batch = model.allocate_many(task=["Door", "Stairs"])
        assert type(batch) is socm.BatchAllocation and batch.robot.shape == (2,)
        assert model.rank_many(task=["Door"]).shape == (1, 3)
        assert model.members[0].lattice_shape == (8, 8)
    assert single.allocate(task="Door").confidence is None
    assert "confidence" not in single.allocate(task="Door").to_dict()
    assert ensemble.allocate(task="Door").confidence == 1.0
    assert ensemble.allocate_many(task=["Door"]).confidence.tolist() == [1.0]
    assert len(ensemble.members) == 3 and single.members == [single]
