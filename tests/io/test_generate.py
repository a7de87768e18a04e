"""Tests of socm.generate and ``socm generate``: sizes, densities, overlap, weights, files.

The generator is seeded, so every test checks fixed values; the statistical
tests use one seed and a tolerance of several standard deviations.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
from cli_helpers import error_line, listing, run

from socm import InputError, load_scenario
from socm.cli import main
from socm.core.encoding import capability_matrix, requirement_matrix
from socm.io.generate import generate_matrices, generate_scenario, random_requirements


def pairwise_disagreement(C: np.ndarray) -> float:
    """Mean share of features on which two robots differ (present vs absent)."""
    B = C > 0
    d = (B[:, None, :] != B[None, :, :]).mean(axis=2)
    return float(d[np.triu_indices(len(B), 1)].mean())


SIZES = {"tasks": 6, "features": 10, "robots": 4}
GEN = ["generate", "--tasks", "6", "--features", "10", "--robots", "4"]


# -- the matrices ---------------------------------------------------------------------
@pytest.mark.parametrize("weighted", [False, True])
def test_same_seed_same_matrices_other_seed_other(weighted):
    a = generate_matrices(20, 15, 8, weighted=weighted, seed=5)
    b = generate_matrices(20, 15, 8, weighted=weighted, seed=5)
    c = generate_matrices(20, 15, 8, weighted=weighted, seed=6)
    assert a[0].shape == (20, 15) and a[1].shape == (8, 15)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    assert not np.array_equal(a[0], c[0])
    assert not np.array_equal(a[1], c[1])


@pytest.mark.parametrize("weighted", [False, True])
@pytest.mark.parametrize("overlap", [0.0, 0.5, 1.0])
@pytest.mark.parametrize("density", [0.0, 0.02, 0.3])
def test_every_task_requires_and_every_robot_has_a_feature(density, overlap, weighted):
    R, C = generate_matrices(50, 20, 30, density=density, overlap=overlap, weighted=weighted,
                             seed=1)
    assert (R > 0).sum(axis=1).min() >= 1
    assert (C > 0).sum(axis=1).min() >= 1
    if density == 0:  # only the one feature added to each empty row
        assert ((R > 0).sum(axis=1) == 1).all()
        assert ((C > 0).sum(axis=1) == 1).all()


def test_density_1_gives_all_ones():
    R, C = generate_matrices(5, 7, 3, density=1.0, overlap=0.4, seed=2)
    np.testing.assert_array_equal(R, np.ones((5, 7)))
    np.testing.assert_array_equal(C, np.ones((3, 7)))
    Rw, Cw = generate_matrices(5, 7, 3, density=1.0, weighted=True, seed=2)
    assert (Rw > 0).all() and (Cw > 0).all()


def test_binary_entries_are_0_or_1():
    R, C = generate_matrices(30, 12, 9, seed=3)
    assert set(np.unique(R)) == {0.0, 1.0}
    assert set(np.unique(C)) == {0.0, 1.0}


@pytest.mark.parametrize("weighted", [False, True])
@pytest.mark.parametrize("density", [0.0, 0.3, 0.9])
def test_overlap_1_gives_identical_robots(density, weighted):
    _, C = generate_matrices(3, 25, 6, density=density, overlap=1.0, weighted=weighted, seed=4)
    for row in C[1:]:
        np.testing.assert_array_equal(row, C[0])  # weights too


def test_overlap_0_gives_robots_that_differ():
    _, C = generate_matrices(3, 30, 6, density=0.5, overlap=0.0, seed=4)
    rows = {tuple(r) for r in C}
    assert len(rows) == 6  # pairwise different


def test_measured_density_is_close_to_p():
    # 400,000 task entries (sd of the mean 0.0006) and 100,000 robot entries (0.0013).
    R, C = generate_matrices(2000, 200, 500, density=0.2, overlap=0.0, seed=7)
    assert abs(R.mean() - 0.2) < 0.005
    assert abs(C.mean() - 0.2) < 0.01


@pytest.mark.parametrize(("overlap", "expected"), [(0.0, 0.5), (0.5, 0.375), (1.0, 0.0)])
def test_overlap_sets_how_often_two_robots_differ(overlap, expected):
    # Two robots agree for sure when both copy the base (overlap**2); otherwise
    # at density 0.5 they differ half the time: (1 - overlap**2) / 2.
    _, C = generate_matrices(1, 2000, 40, density=0.5, overlap=overlap, seed=8)
    assert pairwise_disagreement(C) == pytest.approx(expected, abs=0.01)


def test_weighted_values_are_two_decimals_in_0_1_to_1():
    R, C = generate_matrices(300, 40, 100, density=0.5, weighted=True, seed=9)
    for M in (R, C):
        w = M[M > 0]
        assert w.min() == 0.1 and w.max() == 1.0  # both ends are reached
        np.testing.assert_array_equal(np.round(w, 2), w)
        assert len(np.unique(w)) == 91  # 0.10, 0.11, ..., 1.00


def test_random_requirements():
    Q = random_requirements(40, 12, density=0.0, seed=3)
    np.testing.assert_array_equal((Q > 0).sum(axis=1), np.ones(40))
    np.testing.assert_array_equal(random_requirements(4, 5, density=1.0, seed=3),
                                  np.ones((4, 5)))
    np.testing.assert_array_equal(random_requirements(10, 8, seed=3),
                                  random_requirements(10, 8, seed=3))
    w = random_requirements(50, 8, density=0.5, weighted=True, seed=3)
    assert set(np.round(w[w > 0], 2)) <= {k / 100 for k in range(10, 101)}


@pytest.mark.parametrize(("args", "message"), [
    ((0, 5, 3), "tasks must be an integer >= 1, got 0"),
    ((2.5, 5, 3), "tasks must be an integer >= 1, got 2.5"),
    ((True, 5, 3), "tasks must be an integer >= 1, got True"),
    ((4, 0, 3), "features must be an integer >= 1, got 0"),
    ((4, 5, -1), "robots must be an integer >= 1, got -1"),
    ((4, 5, 3, 1.5), "density must be a number in [0, 1], got 1.5"),
    ((4, 5, 3, float("nan")), "density must be a number in [0, 1], got nan"),
    ((4, 5, 3, 0.3, -0.1), "overlap must be a number in [0, 1], got -0.1"),
])
def test_generate_matrices_rejects_bad_arguments(args, message):
    with pytest.raises(InputError) as info:
        generate_matrices(*args)
    assert str(info.value) == message


def test_numpy_integers_are_sizes():
    R, C = generate_matrices(np.int64(3), np.int32(4), np.int64(2), density=np.float32(0.5))
    assert R.shape == (3, 4) and C.shape == (2, 4)


# -- the scenario ---------------------------------------------------------------------
def test_scenario_holds_the_matrices():
    scn = generate_scenario(11, 4, 3, density=0.5, seed=2)
    R, C = generate_matrices(11, 4, 3, density=0.5, seed=2)
    np.testing.assert_array_equal(requirement_matrix(scn), R)
    np.testing.assert_array_equal(capability_matrix(scn), C)
    assert scn.name == "generated-t11-f4-r3-s2"
    assert scn.feature_names == ["f0", "f1", "f2", "f3"]
    assert [f.group for f in scn.features] == ["sensor", "sensor", "actuator", "descriptor"]
    assert scn.task_ids == [f"T{i:02d}" for i in range(11)]  # padded: T00 ... T10
    assert scn.robot_names == ["R0", "R1", "R2"]


def test_weighted_scenario_holds_the_weights():
    scn = generate_scenario(5, 6, 4, weighted=True, seed=1, name="fleet")
    R, C = generate_matrices(5, 6, 4, weighted=True, seed=1)
    assert scn.name == "fleet"
    np.testing.assert_array_equal(requirement_matrix(scn), R)
    np.testing.assert_array_equal(capability_matrix(scn), C)


@pytest.mark.parametrize("name", ["", "   ", 5])
def test_scenario_name_must_be_a_nonempty_string(name):
    with pytest.raises(InputError, match="name must be a non-empty string"):
        generate_scenario(2, 2, 2, name=name)


@pytest.mark.slow
def test_large_scenario_generates():
    scn = generate_scenario(10_000, 500, 1_000, seed=0)
    assert (len(scn.tasks), len(scn.features), len(scn.robots)) == (10_000, 500, 1_000)
    assert (scn.task_ids[0], scn.task_ids[-1]) == ("T0000", "T9999")
    assert (scn.robot_names[0], scn.robot_names[-1]) == ("R000", "R999")
    assert [sum(f.group == g for f in scn.features) for g in
            ("sensor", "actuator", "descriptor")] == [167, 167, 166]
    # 5,000,000 Bernoulli(0.3) entries: the mean per task is 150 +- 0.03 (sd).
    assert np.mean([len(t.requires) for t in scn.tasks]) == pytest.approx(150, abs=0.5)
    assert min(len(r.capabilities) for r in scn.robots) >= 1


# -- socm generate --------------------------------------------------------------------
def _summary(path: Path) -> str:
    """The summary line, computed independently from the written file."""
    scn = load_scenario(path)
    reqs = np.mean([len(t.requires) for t in scn.tasks])
    caps = np.mean([len(r.capabilities) for r in scn.robots])
    doable = np.mean([any(set(t.requires) <= set(r.capabilities) for r in scn.robots)
                      for t in scn.tasks])
    return (f"wrote {path}: {len(scn.tasks)} tasks, {len(scn.features)} features, "
            f"{len(scn.robots)} robots; {reqs:.2f} requirements per task, {caps:.2f} "
            f"capabilities per robot (means); {doable:.1%} of tasks have a robot with every "
            "required feature\n")


@pytest.mark.parametrize("name", ["x.yaml", "x.yml", "x.json", "X.YAML"])
def test_generate_round_trips_through_validate_and_load(cwd, capsys, name):
    code, out, err = run(capsys, *GEN, "--density", "0.4", "--seed", "3", "-o", name)
    assert (code, err) == (0, "")
    assert out == _summary(Path(name))
    assert listing(cwd) == [name]  # no temporary file left beside it
    expected = generate_scenario(**SIZES, density=0.4, seed=3)
    assert load_scenario(name) == expected
    text = (cwd / name).read_text(encoding="utf-8")
    assert text == (expected.to_json() + "\n" if name.endswith(".json") else expected.to_yaml())
    if name.endswith(".json"):
        assert json.loads(text)["name"] == "generated-t6-f10-r4-s3"
    code, out, err = run(capsys, "validate", name)
    assert (code, err) == (0, "")
    assert f"{name}: scenario 'generated-t6-f10-r4-s3' is valid" in out
    assert re.search(r"features\s*│\s*10\s*│\s*4 sensors, 3 actuators, 3 descriptors", out)
    assert re.search(r"robots\s*│\s*4\s*│\s*R0 \(\d+\), R1", out)
    assert re.search(r"weights\s*│\s*│\s*binary", out)


def test_generate_weighted_with_a_name(cwd, capsys):
    code, out, err = run(capsys, *GEN, "--weighted", "--overlap", "0.9", "--seed", "2",
                         "--name", "my fleet", "-o", "w.yaml")
    assert (code, err) == (0, "")
    assert out == _summary(Path("w.yaml"))
    scn = load_scenario("w.yaml")
    assert scn == generate_scenario(**SIZES, overlap=0.9, weighted=True, seed=2,
                                    name="my fleet")
    weights = [w for t in scn.tasks for w in t.requires.values()]
    assert min(weights) >= 0.1 and max(weights) <= 1.0
    assert all(round(w, 2) == w for w in weights)
    # Written as short decimals, e.g. "f3: 0.62", never 0.6200000000000001.
    values = re.findall(r": (\d\.\d+)$", (cwd / "w.yaml").read_text(), re.MULTILINE)
    assert values and all(len(v) <= 4 for v in values)
    _, out, _ = run(capsys, "validate", "w.yaml")
    assert "w.yaml: scenario 'my fleet' is valid" in out
    assert re.search(r"weights\s*│\s*│\s*weighted", out)


def test_generate_summary_values(cwd, capsys):
    # Density 1: every task requires and every robot has all 4 features.
    code, out, _ = run(capsys, "generate", "--tasks", "3", "--features", "4", "--robots", "2",
                       "--density", "1", "-o", "full.yaml")
    assert code == 0
    assert out == ("wrote full.yaml: 3 tasks, 4 features, 2 robots; 4.00 requirements per "
                   "task, 4.00 capabilities per robot (means); 100.0% of tasks have a robot "
                   "with every required feature\n")
    # Weighted: a robot has every required feature even if its weights are below 1.
    code, out, _ = run(capsys, "generate", "--tasks", "3", "--features", "4", "--robots", "2",
                       "--density", "1", "--weighted", "-o", "fullw.yaml")
    assert code == 0
    assert out.endswith("; 100.0% of tasks have a robot with every required feature\n")
    # Density 0: one feature each; a task is doable when a robot has its one feature.
    code, out, _ = run(capsys, "generate", "--tasks", "40", "--features", "10", "--robots",
                       "3", "--density", "0", "--seed", "1", "-o", "sparse.json")
    assert code == 0
    R, C = generate_matrices(40, 10, 3, density=0.0, seed=1)
    share = np.isin(R.argmax(axis=1), C.argmax(axis=1)).mean()
    assert 0 < share < 1
    assert out == ("wrote sparse.json: 40 tasks, 10 features, 3 robots; 1.00 requirements per "
                   f"task, 1.00 capabilities per robot (means); {share:.1%} of tasks have a "
                   "robot with every required feature\n")


@pytest.mark.parametrize("name", ["a.yaml", "a.json"])
def test_generate_same_options_same_bytes(cwd, capsys, name):
    assert main([*GEN, "--weighted", "--seed", "4", "-o", name]) == 0
    first = (cwd / name).read_bytes()
    assert main([*GEN, "--weighted", "--seed", "4", "-o", name]) == 0  # overwrites
    assert (cwd / name).read_bytes() == first
    assert main([*GEN, "--weighted", "--seed", "5", "-o", name]) == 0
    assert (cwd / name).read_bytes() != first
    capsys.readouterr()


def test_generate_write_failure_leaves_no_file(cwd, capsys, monkeypatch):
    (cwd / "keep.yaml").write_text("old\n", encoding="utf-8")

    def half_then_fail(self, text, *args, **kwargs):
        with open(self, "w", encoding="utf-8") as fh:
            fh.write(text[: len(text) // 2])
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(Path, "write_text", half_then_fail)
    for name in ("new.yaml", "keep.yaml"):
        code, out, err = run(capsys, *GEN, "-o", name)
        assert code == 1
        assert error_line(err).startswith("socm: internal error: OSError:")
        assert out == ""
    assert listing(cwd) == ["keep.yaml"]
    assert (cwd / "keep.yaml").read_text(encoding="utf-8") == "old\n"


# (id, arguments after `socm generate`, exact message or prefix, text the rest contains)
ERRORS = [
    ("extension-txt", ["--tasks", "2", "--features", "2", "--robots", "2", "-o", "s.txt"],
     "socm generate: error: Invalid value for '-o' / '--output': scenario files end in .yaml, "
     ".yml or .json, got 's.txt'", None),
    ("no-extension", ["--tasks", "2", "--features", "2", "--robots", "2", "-o", "scenario"],
     "socm generate: error: Invalid value for '-o' / '--output': scenario files end in .yaml, "
     ".yml or .json, got 'scenario'", None),
    ("tasks-0", ["--tasks", "0", "--features", "2", "--robots", "2", "-o", "s.yaml"],
     "socm generate: error: Invalid value for '--tasks': ", "1"),
    ("features-0", ["--tasks", "2", "--features", "0", "--robots", "2", "-o", "s.yaml"],
     "socm generate: error: Invalid value for '--features': ", "1"),
    ("robots-negative", ["--tasks", "2", "--features", "2", "--robots", "-3", "-o", "s.yaml"],
     "socm generate: error: Invalid value for '--robots': ", "1"),
    ("tasks-text", ["--tasks", "many", "--features", "2", "--robots", "2", "-o", "s.yaml"],
     "socm generate: error: Invalid value for '--tasks': ", "integer"),
    ("density-1.5", [*GEN[1:], "--density", "1.5", "-o", "s.yaml"],
     "socm generate: error: Invalid value for '--density': ", "1"),
    ("density-negative", [*GEN[1:], "--density", "-0.1", "-o", "s.yaml"],
     "socm generate: error: Invalid value for '--density': ", "0"),
    ("density-nan", [*GEN[1:], "--density", "nan", "-o", "s.yaml"],
     "socm generate: error: Invalid value for '--density': must be a finite number, got nan",
     None),
    ("density-1.5-message", [*GEN[1:], "--density", "1.5", "-o", "s.yaml"],
     "socm generate: error: Invalid value for '--density': must be in [0, 1], got 1.5", None),
    ("tasks-huge", ["--tasks", "100000000", "--features", "4", "--robots", "2", "-o", "s.yaml"],
     "socm generate: error: Invalid value for '--tasks': ", "1000000"),
    ("overlap-2", [*GEN[1:], "--overlap", "2", "-o", "s.yaml"],
     "socm generate: error: Invalid value for '--overlap': ", "1"),
    ("seed-negative", [*GEN[1:], "--seed", "-1", "-o", "s.yaml"],
     "socm generate: error: Invalid value for '--seed': ", "0"),
    ("empty-name", [*GEN[1:], "--name", " ", "-o", "s.yaml"],
     "socm: error: name must be a non-empty string, got ' '", None),
    ("missing-tasks", ["--features", "2", "--robots", "2", "-o", "s.yaml"],
     "socm generate: error: Missing option '--tasks'.", None),
    ("missing-output", GEN[1:], "socm generate: error: Missing option '-o' / '--output'.",
     None),
    ("missing-directory", [*GEN[1:], "-o", "nodir/s.yaml"],
     "socm: error: nodir/s.yaml: directory 'nodir' does not exist", None),
    ("output-is-directory", [*GEN[1:], "-o", "adir.yaml"],
     "socm: error: adir.yaml: is a directory", None),
]


@pytest.mark.parametrize(("args", "message", "contains"), [e[1:] for e in ERRORS],
                         ids=[e[0] for e in ERRORS])
def test_generate_errors(cwd, capsys, args, message, contains):
    (cwd / "adir.yaml").mkdir()
    code, out, err = run(capsys, "generate", *args)
    assert code == 2
    assert out == ""
    line = error_line(err)
    if contains is None and not message.endswith(": "):
        assert line == message
    else:
        assert line.startswith(message)
        assert contains is None or contains in line.removeprefix(message)
    assert listing(cwd) == ["adir.yaml"]  # nothing written, no temporary file
