"""Hostile and careless input: bombs, deep nesting, read-only installs, signals, crafted
model files, names, numbers, labels, options, and what a weight means."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
import unicodedata
from pathlib import Path

import numpy as np
import pytest
from cli_helpers import error_line, listing, run
from hypothesis import given, settings
from hypothesis import strategies as st

import socm
from socm.core.errors import describe_value
from socm.io import data as data_module
from socm.io.generate import generate_scenario

PACKAGE = Path(socm.__file__).parent


def strict(text: str):
    """Parse JSON refusing NaN and infinities, as strict JSON readers do."""
    def refuse(name):
        raise ValueError(f"not JSON: {name}")

    return json.loads(text, parse_constant=refuse)


# -- 1, 2: bombs and deep nesting --------------------------------------------------------
def _alias_bomb(levels: int = 9, width: int = 9) -> str:
    lines = [f"a0: &a0 [{', '.join(['x'] * width)}]"]
    for i in range(1, levels):
        lines.append(f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * width)}]")
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize("command", ["validate", "dispatch"])
def test_an_alias_bomb_is_refused_before_it_expands(cwd, capsys, paper_file, command):
    (cwd / "bomb.yaml").write_text(_alias_bomb())
    args = ["validate", "bomb.yaml"] if command == "validate" else [
        "dispatch", paper_file, "bomb.yaml"]
    code, out, err = run(capsys, *args)
    assert (code, out) == (2, "")
    assert error_line(err) == ("socm: error: bomb.yaml: more than 5,000,000 values once its "
                               "aliases are expanded")


def test_aliases_within_the_bound_still_work(cwd):
    text = ("name: a\nfeatures: [{name: A, group: sensor}]\n"
            "tasks: [{id: T, requires: &need [A]}, {id: U, requires: *need}]\n"
            "robots: [{name: R, capabilities: *need}]\n")
    (cwd / "ok.yaml").write_text(text)
    assert socm.load_scenario(cwd / "ok.yaml").tasks[1].requires == {"A": 1.0}


@pytest.mark.parametrize(("name", "text"), [
    ("deep.yaml", "name: " + "[" * 1000 + "]" * 1000 + "\n"),
    ("deep.json", '{"name": ' + "[" * 1000 + "]" * 1000 + "}"),
    ("deeper.json", '{"tasks": [' + "[" * 100_000 + "]" * 100_000 + "]}"),
    ("block.yaml", "".join(f"{'  ' * i}k{i}:\n" for i in range(40)) + "  " * 40 + "v: 1\n"),
])
@pytest.mark.parametrize("command", ["validate", "dispatch"])
def test_deep_nesting_is_bad_input(cwd, capsys, paper_file, name, text, command):
    (cwd / name).write_text(text)
    args = ["validate", name] if command == "validate" else ["dispatch", paper_file, name]
    code, out, err = run(capsys, *args)
    assert (code, out) == (2, "")
    assert error_line(err) == f"socm: error: {name}: nested deeper than 32 levels"


def test_file_and_value_bounds(cwd, monkeypatch):
    big = cwd / "big.json"
    with open(big, "wb") as fh:  # a sparse file: the size is checked before reading
        fh.truncate(data_module.MAX_FILE_BYTES + 1)
    with pytest.raises(socm.InputError) as info:
        socm.load_scenario(big)
    assert info.value.code == "too_large"
    assert str(info.value) == (f"{big}: 33,554,433 bytes; files of up to 33,554,432 bytes "
                               "are read")
    monkeypatch.setattr(data_module, "MAX_NODES", 1000)
    (cwd / "many.json").write_text(json.dumps({"tasks": ["Door"] * 1000}))
    with pytest.raises(socm.InputError, match="more than 1,000 values") as info:
        socm.load_tasks(cwd / "many.json", "paper")
    assert info.value.code == "too_large"
    (cwd / "many.yaml").write_text("tasks: [" + ", ".join(["Door"] * 1000) + "]\n")
    with pytest.raises(socm.InputError, match="more than 1,000 values"):
        socm.load_tasks(cwd / "many.yaml", "paper")


def test_messages_never_render_more_than_they_print():
    class Loud:
        def __repr__(self):
            raise AssertionError("rendered")

    huge = [list(range(1000))] * 100_000
    assert len(describe_value(huge)) == 40
    assert describe_value({"a": [1, 2]}) == "{'a': [1, 2]}"
    assert describe_value([[[[[[1]]]]]]).startswith("[[[[...")
    text = describe_value(["x" * 10**7])
    assert len(text) == 40 and text.endswith("...")
    with pytest.raises(AssertionError):
        describe_value(Loud())  # only a container's visible part is ever rendered
    with pytest.raises(socm.InputError) as info:
        socm.Query.of(requires=huge)
    assert len(info.value.message) < 200


# -- 3: read-only installs ---------------------------------------------------------------
def _run_read_only(tmp_path: Path, args: list[str], writable_tmp: bool = True):
    """``python -m socm ARGS`` with the package and HOME unwritable (and, unless
    ``writable_tmp``, every temporary directory and the working directory too):
    read-only bind mounts in a mount namespace of its own when run as root (root
    ignores permission bits), file modes otherwise."""
    home, tmp = tmp_path / "home", tmp_path / "tmp"
    home.mkdir()
    tmp.mkdir()
    env = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_")}
    env.update(HOME=str(home), TMPDIR=str(tmp), XDG_CACHE_HOME=str(home / ".cache"))
    frozen = [PACKAGE, home]
    if not writable_tmp:
        if os.geteuid() != 0:
            if os.environ.get("CI") or os.environ.get("SOCM_CI"):
                pytest.fail("making /tmp unwritable needs root (a mount namespace); CI "
                            "runs as root")
            pytest.skip("making /tmp unwritable needs a mount namespace, so root (as in CI)")
        frozen += [tmp, tmp_path] + [Path(p) for p in ("/tmp", "/var/tmp") if Path(p).is_dir()]
    command = [sys.executable, "-m", "socm", *map(str, args)]
    if os.geteuid() == 0:
        mounts = " && ".join(f"mount --bind '{p}' '{p}' && mount -o remount,bind,ro '{p}'"
                             for p in frozen)
        quoted = " ".join(f"'{c}'" for c in command)
        command = ["unshare", "--mount", "sh", "-c", f"{mounts} && exec {quoted}"]
        return subprocess.run(command, capture_output=True, text=True, env=env, cwd=tmp_path)
    copy = tmp_path / "site"
    shutil.copytree(PACKAGE, copy / "socm", ignore=shutil.ignore_patterns("__pycache__"))
    env["PYTHONPATH"] = str(copy)
    for path in [copy, *frozen[1:]]:
        for p in [path, *path.rglob("*")]:
            p.chmod(p.stat().st_mode & ~0o222)
    return subprocess.run(command, capture_output=True, text=True, env=env, cwd=tmp_path)


@pytest.mark.slow
def test_a_read_only_install_caches_compiled_code_in_a_private_place(tmp_path, paper_file):
    done = _run_read_only(tmp_path, ["--help"])
    assert done.returncode == 0, done.stderr
    assert "Task allocation" in done.stdout and done.stderr == ""
    work = tmp_path / "w"
    work.mkdir()
    shutil.copy(paper_file, work / "m.npz")
    done = _run_read_only(work, ["allocate", work / "m.npz", "--task", "Door", "--json"])
    assert done.returncode == 0, done.stderr
    assert done.stderr == ""
    assert json.loads(done.stdout)["robot"] == "Robot #2"
    cache = work / "tmp" / f"socm-numba-{os.getuid()}"
    assert cache.is_dir() and any(cache.rglob("*.nbi"))
    assert cache.stat().st_mode & 0o077 == 0  # private: numba's cache files are unpickled


@pytest.mark.slow
def test_with_nowhere_to_write_it_compiles_every_time_and_says_so_once(tmp_path, paper_file):
    shutil.copy(paper_file, tmp_path / "m.npz")
    done = _run_read_only(tmp_path, ["allocate", tmp_path / "m.npz", "--task", "Door"],
                          writable_tmp=False)
    assert done.returncode == 0, done.stderr
    assert "Robot #2" in done.stdout
    assert done.stderr.strip().splitlines() == [
        "socm: warning: no writable place to cache the compiled code (set NUMBA_CACHE_DIR); "
        "it is compiled again in every process"]


# -- 4: outputs and signals --------------------------------------------------------------
@pytest.mark.slow
@pytest.mark.parametrize("command", ["reproduce", "bench"])
def test_an_unwritable_output_directory_is_refused_before_any_work(tmp_path, command):
    out = tmp_path / "out"
    out.mkdir()
    args = [command, "--out", out] + (["--seeds", "3"] if command == "reproduce" else
                                      ["--quick"])
    if os.geteuid() == 0:
        quoted = " ".join(f"'{a}'" for a in [sys.executable, "-m", "socm", *map(str, args)])
        cmd = ["unshare", "--mount", "sh", "-c",
               f"mount --bind '{out}' '{out}' && mount -o remount,bind,ro '{out}' && "
               f"exec {quoted}"]
    else:
        out.chmod(0o555)
        cmd = [sys.executable, "-m", "socm", *map(str, args)]
    start = time.perf_counter()
    done = subprocess.run(cmd, capture_output=True, text=True)
    assert done.returncode == 2
    assert done.stdout == ""
    assert done.stderr.startswith(f"socm: error: {out}: cannot write here (")
    assert done.stderr.count("\n") == 1
    assert time.perf_counter() - start < 20  # refused at once, not after the work
    assert listing(tmp_path) == ["out"]


@pytest.mark.slow
@pytest.mark.parametrize("stage", ["training", "writing"])
@pytest.mark.parametrize(("signum", "code", "line"), [(signal.SIGTERM, 143, "terminated"),
                                                      (signal.SIGINT, 130, "interrupted")])
def test_a_signal_during_reproduce_leaves_nothing_behind(tmp_path, signum, code, line, stage):
    """Signalled while retraining seeds, or while the figures are being staged."""
    seeds = "10000" if stage == "training" else "3"
    proc = subprocess.Popen([sys.executable, "-m", "socm", "reproduce", "--out", "rep",
                             "--seeds", seeds], cwd=tmp_path, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    if stage == "training":  # imported, compiled, retraining: by its CPU time, not the
        # wall clock, which a busy machine stretches
        while _cpu_seconds(proc.pid) < 3.0:
            assert proc.poll() is None and time.monotonic() < deadline
            time.sleep(0.05)
    else:
        while not any(p.name.startswith(".rep.") for p in tmp_path.iterdir()):
            assert proc.poll() is None and time.monotonic() < deadline
            time.sleep(0.01)
    assert proc.poll() is None
    proc.send_signal(signum)
    out, err = proc.communicate(timeout=60)
    if stage == "writing" and proc.returncode == 0:
        # the signal came as the finished output was moved into place and the process
        # was ending (a busy machine let the staging be seen late): all, not nothing
        assert err == "" and not any(p.name.startswith(".rep.") for p in tmp_path.iterdir())
        assert (tmp_path / "rep" / "report.md").is_file()
        return
    assert proc.returncode == code, err
    assert err == f"socm: {line}\n"
    assert listing(tmp_path) == []


class _Stop(BaseException):
    pass


def _raise_stop(signum, frame):
    raise _Stop


def test_a_signal_the_instant_a_temporary_output_is_made_or_moved_leaves_nothing_half(
        tmp_path, monkeypatch):
    """Deterministic: the signal comes inside mkdtemp/mkstemp (just after the directory
    or file exists) or between two moves of the finished files."""
    import tempfile

    from socm.io.outputs import atomic_path, staged_directory

    previous = signal.signal(signal.SIGINT, _raise_stop)
    try:
        for name in ("mkdtemp", "mkstemp"):
            real = getattr(tempfile, name)

            def made(*args, real=real, **kwargs):
                made_now = real(*args, **kwargs)
                os.kill(os.getpid(), signal.SIGINT)  # the instant it exists
                return made_now
            monkeypatch.setattr(tempfile, name, made)
            place = staged_directory(tmp_path / "out") if name == "mkdtemp" else \
                atomic_path(tmp_path / "out.txt")
            with pytest.raises(_Stop), place:
                pass
            monkeypatch.undo()
            assert listing(tmp_path) == [], name
        real_replace = os.replace

        def replace(a, b):
            real_replace(a, b)
            os.kill(os.getpid(), signal.SIGINT)  # after the first file moved
        monkeypatch.setattr(os, "replace", replace)
        with pytest.raises(_Stop), staged_directory(tmp_path / "out") as staging:
            for k in range(3):
                (staging / f"f{k}").write_text("x")
        monkeypatch.undo()
        assert listing(tmp_path) == ["out"]  # all three moved, or none would be
        assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["f0", "f1", "f2"]
    finally:
        signal.signal(signal.SIGINT, previous)


def test_a_signal_dropped_where_it_landed_is_raised_again():
    """A signal raised in a ``__del__`` or a callback from C is dropped by Python (it
    reaches ``sys.unraisablehook``): it is raised again, to end the run after all."""
    import types

    from socm.cli import _raised_again, _Signalled

    seen, passed_on = [], []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: seen.append(signum))
    try:
        hook = _raised_again(passed_on.append)
        hook(types.SimpleNamespace(exc_value=_Signalled(signal.SIGINT)))
        hook(types.SimpleNamespace(exc_value=ValueError("not a signal")))
        deadline = time.monotonic() + 10
        while not seen and time.monotonic() < deadline:
            time.sleep(0.01)
        assert seen == [signal.SIGINT] and len(passed_on) == 1
    finally:
        signal.signal(signal.SIGINT, previous)


def _cpu_seconds(pid: int) -> float:
    """A process's CPU time so far (user + system, from /proc)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


# -- 5: crafted or damaged model files ---------------------------------------------------
def _rewrite(src: Path, dst: Path, **members) -> Path:
    """A copy of model file ``src`` with some members replaced (arrays, saved as is)."""
    with np.load(src, allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files}
    arrays.update(members)
    with open(dst, "wb") as fh:
        np.savez(fh, **arrays)
    return dst


def _params(src: Path, **changes) -> np.ndarray:
    with np.load(src, allow_pickle=False) as data:
        params = json.loads(str(data["params"]))
    params.update(changes)
    return np.array(json.dumps(params))


@pytest.fixture(scope="module")
def files(tmp_path_factory, paper_file):
    single, ens = paper_file, tmp_path_factory.mktemp("files") / "e.npz"
    socm.Ensemble(3, bootstrap=True, random_state=0).fit("paper").save(ens)
    return single, ens


def _weights(src: Path) -> np.ndarray:
    with np.load(src, allow_pickle=False) as data:
        return data["weights"]


CRAFTED = [
    ("huge weights", "m", lambda s: {"weights": _weights(s) * 1e200},
     "weights outside [0, 1], which no socm map holds"),
    ("complex weights", "m", lambda s: {"weights": _weights(s).astype(complex)},
     "weights holds complex128 values, not real numbers"),
    ("algorithm gpu", "m", lambda s: {"params": _params(s, algorithm="gpu")},
     "params: algorithm: must be one of online, batch, got 'gpu'"),
    ("eta0 5", "m", lambda s: {"params": _params(s, eta0=5)},
     "params: eta0: must be a number in (0, 1], got 5"),
    ("iterations many", "m", lambda s: {"params": _params(s, iterations="many")},
     "params: iterations: must be an integer in [1, 100000000], got 'many'"),
    ("2-D QE history", "m", lambda s: {"qe_history": np.zeros((2, 2))},
     "qe_history is not a list of quantization errors"),
    ("version 1.5", "m", lambda s: {"version": np.array(1.5)},
     "version array(1.5) is not an integer"),
    ("sample out of range", "e",
     lambda s: {"samples": np.full((3, 10), 99)},
     "bootstrap samples are not 3 lists of 10 task indices"),
    ("negative map count", "e", lambda s: {"params": np.array(json.dumps(
        {**json.loads(str(np.load(s)["params"])), "n_maps": -1}))},
     "params: n_maps: must be an integer in [1, 10000], got -1"),
    ("3-D QE history", "e", lambda s: {"qe_history": np.zeros((3, 2, 2))},
     "qe_history is not lists of quantization errors"),
]


@pytest.mark.parametrize(("which", "change", "reason"), [c[1:] for c in CRAFTED],
                         ids=[c[0] for c in CRAFTED])
def test_crafted_model_files_are_refused_with_the_reason(cwd, capsys, files, which, change,
                                                         reason):
    src = files[0] if which == "m" else files[1]
    bad = _rewrite(src, cwd / "bad.npz", **change(src))
    code, out, err = run(capsys, "allocate", "bad.npz", "--task", "Door", "--json")
    assert (code, out) == (2, "")
    line = error_line(err)
    assert line.startswith("socm: error: bad.npz: ")
    assert reason in line, line
    with pytest.raises(socm.ModelFileError):
        socm.load_model(bad)


def test_every_json_output_is_strict_json(cwd, capsys, files):
    single, ens = files
    (cwd / "t.yaml").write_text("tasks: [Door, {requires: [Fast]}, {symbol: Stairs}]\n")
    for args in (["allocate", single, "--task", "Door", "--json"],
                 ["allocate", ens, "--requires", "Fast,Aquatic", "--json"],
                 ["allocate", single, "--task", "Door", "--policy", "coalition", "--json"],
                 ["dispatch", single, "t.yaml", "--json"],
                 ["dispatch", ens, "t.yaml", "--optimal", "--json"]):
        code, out, _ = run(capsys, *args)
        assert code == 0
        assert isinstance(strict(out), dict)


# -- 6, 7: names and numbers -------------------------------------------------------------
def _scenario_text(feature_a: str, feature_b: str = "Arm") -> str:
    return (f"name: n\nfeatures: [{{name: '{feature_a}', group: sensor}}, "
            f"{{name: '{feature_b}', group: actuator}}]\n"
            f"tasks: [{{id: T, requires: ['{feature_a}']}}]\n"
            f"robots: [{{name: R, capabilities: ['{feature_b}']}}]\n")


def test_names_that_differ_only_in_normal_form_are_one_name(cwd, capsys):
    composed, decomposed = "Caf\u00e9", unicodedata.normalize("NFD", "Caf\u00e9")
    (cwd / "s.yaml").write_text(_scenario_text(composed, decomposed), encoding="utf-8")
    code, _, err = run(capsys, "validate", "s.yaml")
    assert code == 2
    assert error_line(err) == ("socm: error: s.yaml: features[1].name: duplicate feature name "
                               "'Caf\u00e9' (first at features[0])")
    (cwd / "t.yaml").write_text(_scenario_text(decomposed), encoding="utf-8")
    scn = socm.load_scenario(cwd / "t.yaml")
    model = socm.SOCM(random_state=0, iterations=50).fit(scn)
    assert model.allocate(requires=[composed]).given == {composed: 1.0}
    assert model.allocate(requires=[decomposed]).given == {composed: 1.0}


@pytest.mark.parametrize(("raw", "shown"), [("Cam\\0era", "'Cam\\x00era'"),
                                             ("Cam\\nera", "'Cam\\nera'"),
                                             ("Cam\\tera", "'Cam\\tera'")])
def test_control_characters_in_names_are_refused(cwd, capsys, raw, shown):
    text = _scenario_text("X").replace("id: T", f'id: "{raw}"')
    (cwd / "s.yaml").write_text(text)
    code, _, err = run(capsys, "validate", "s.yaml")
    assert code == 2
    line = error_line(err)
    assert line.startswith(f"socm: error: s.yaml: tasks[0].id: a name {shown} holds the "
                           "control character U+00")


def test_yaml_numbers_in_exponent_form(cwd):
    text = _scenario_text("A").replace("requires: ['A']", "requires: {A: 5e-2}").replace(
        "capabilities: ['Arm']", "capabilities: {Arm: 1E0, A: 2.5e-1}")
    (cwd / "s.yaml").write_text(text)
    scn = socm.load_scenario(cwd / "s.yaml")
    assert scn.tasks[0].requires == {"A": 0.05}
    assert scn.robots[0].capabilities == {"Arm": 1.0, "A": 0.25}
    assert socm.io.data.parse_yaml("a: 7\nb: 1e\nc: '5e-2'\n") == {"a": 7, "b": "1e",
                                                                  "c": "5e-2"}


# -- 8: dispatch labels ------------------------------------------------------------------
def test_dispatch_labels_are_unique_and_never_pass_one_item_off_as_another():
    scn = socm.Scenario.model_validate({
        "name": "l", "features": [{"name": "Camera", "group": "sensor"},
                                  {"name": "Arm", "group": "actuator"}],
        "tasks": [{"id": "Look", "requires": ["Camera"]},
                  {"id": "Look#2", "requires": ["Camera", "Arm"]},
                  {"id": "Camera", "requires": ["Arm"]}],
        "robots": [{"name": f"R{i}", "capabilities": ["Camera", "Arm"]} for i in range(6)]})
    model = socm.SOCM(random_state=0, iterations=50).fit(scn)
    d = socm.dispatch(model, ["Look", "Look", "Look#2", {"requires": ["Camera"]}, "Camera",
                              {"requires": ["Camera"]}])
    labels = [a["task"] for a in d.assignments + d.waiting]
    assert labels == ["Look", "Look#3", "Look#2", "requires:Camera", "Camera",
                      "requires:Camera#2"]
    assert len(set(labels)) == len(labels)


# -- 9, 10: options and the Python API ---------------------------------------------------
@pytest.mark.parametrize(("args", "line"), [
    (["train", "paper", "-o", "e.npz", "--ensemble", "2", "--scheduler", "not a url"],
     "socm: error: scheduler: must be an address such as tcp://host:8786, got 'not a url'"),
    (["reproduce", "--seeds", "100000000000"], None),
])
def test_options_are_bounded(cwd, capsys, args, line):
    code, out, err = run(capsys, *args)
    assert (code, out) == (2, "")
    if line is None:
        assert error_line(err).startswith("socm reproduce: error: Invalid value for '--seeds'")
        assert "10000" in err
    else:
        assert error_line(err) == line
    assert listing(cwd) == []


@pytest.mark.parametrize(("call", "code"), [
    (lambda m: m.allocate(task=5), "wrong_type"),
    (lambda m: m.allocate(requires=[["Arm"]]), "wrong_type"),
    (lambda m: m.allocate(task="Door", max_team=1.5), "wrong_type"),
    (lambda m: m.allocate(task="Door", policy=None), "wrong_type"),
    (lambda m: m.allocate_many(requires=np.zeros((2, 5))), "wrong_type"),
    (lambda m: socm.Ensemble(3, n_jobs=0).fit("paper"), "out_of_range"),
    (lambda m: socm.SOCM(random_state=-1).fit("paper"), "out_of_range"),
])
def test_the_python_api_raises_the_library_s_own_errors(call, code):
    model = socm.SOCM(random_state=0, iterations=50).fit("paper")
    with pytest.raises(socm.InputError) as info:
        call(model)
    assert info.value.code == code


# -- 11: same requirements, same robot ---------------------------------------------------
def test_stating_a_learned_task_s_requirements_gets_that_task_s_robot(cwd, capsys):
    scn = socm.Scenario.model_validate({
        "name": "s", "features": [{"name": n, "group": "sensor"} for n in
                                  ("Camera", "Arm", "Wheels")],
        "tasks": [{"id": "Photo", "requires": ["Camera"]},
                  {"id": "Pick", "requires": ["Camera", "Arm", "Wheels"]}],
        "robots": [{"name": "Scout", "capabilities": ["Camera"]},
                   {"name": "Rover", "capabilities": ["Camera", "Arm", "Wheels"]}]})
    for seed in range(10):
        model = socm.SOCM(random_state=seed).fit(scn)
        assert model.allocate(requires=["Camera"]).robot == "Scout"
        assert model.allocate(task="Photo").robot == "Scout"
        assert model.allocate(requires=["Camera"]).recalled == {}
        d1 = socm.dispatch(model, [{"requires": ["Camera"]}, "Pick"])
        d2 = socm.dispatch(model, ["Photo", "Pick"])
        assert d1.total_coverage == d2.total_coverage == 2.0


@settings(max_examples=15, deadline=None)
@given(st.integers(0, 10_000), st.integers(4, 30), st.integers(2, 8))
def test_every_learned_task_stated_as_a_list_gets_the_task_s_robot(seed, tasks, robots):
    scn = generate_scenario(tasks, 10, robots, density=0.4, overlap=0.5, seed=seed)
    model = socm.SOCM(random_state=seed, iterations=300).fit(scn)
    lists = [dict(t.requires) for t in scn.tasks]
    assert (model.allocate_many(requires=lists).robot.tolist()
            == model.allocate_many(task=scn.task_ids).robot.tolist())
    for t, req in zip(scn.tasks[:3], lists[:3], strict=True):
        assert model.allocate(requires=req).robot == model.allocate(task=t.id).robot


# -- 12: what a weight means -------------------------------------------------------------
def test_a_weight_is_an_amount_and_every_part_agrees():
    scn = socm.Scenario.model_validate({
        "name": "w", "features": [{"name": "Battery >4h", "group": "descriptor"},
                                  {"name": "Arm", "group": "actuator"}],
        "tasks": [{"id": "Long", "requires": {"Battery >4h": 1.0}},
                  {"id": "Lift", "requires": {"Arm": 0.5, "Battery >4h": 0.5}}],
        "robots": [{"name": "Half", "capabilities": {"Battery >4h": 0.5, "Arm": 0.5}},
                   {"name": "Full", "capabilities": {"Battery >4h": 1.0}}]})
    model = socm.SOCM(random_state=0, iterations=100).fit(scn)
    # Half has half the battery Long needs: half covered, not feasible, refused.
    a = model.allocate(task="Long", policy="refuse")
    assert a.ranking[-1] == {**a.ranking[-1], "robot": "Half", "coverage": 0.5}
    assert model.allocate(requires={"Battery >4h": 1.0}, policy="refuse").robot == "Full"
    half = model.with_robots([scn.robots[0]])
    refused = half.allocate(task="Long", policy="refuse")
    assert (refused.robot, refused.feasible, refused.missing) == (None, False, ["Battery >4h"])
    assert half.allocate(task="Long", policy="coalition").nobody_has == ["Battery >4h"]
    # A query that matches a robot's weights exactly is fully covered by it.
    exact = model.allocate(requires={"Arm": 0.5, "Battery >4h": 0.5})
    assert (exact.robot, exact.coverage, exact.feasible) == ("Half", 1.0, True)
    # A coalition needs each requirement at its weight from one member.
    team = model.with_robots([{"name": "Arm", "capabilities": {"Arm": 1.0}},
                              {"name": "Weak", "capabilities": {"Battery >4h": 0.25}},
                              {"name": "Strong", "capabilities": {"Battery >4h": 0.75}}]
                             ).allocate(task="Lift", policy="coalition")
    assert sorted(team.team) == ["Arm", "Strong"] and team.uncovered == []


# -- 13: figures that do not contradict themselves ---------------------------------------
@pytest.mark.slow
def test_show_names_the_domain_and_the_choice_when_they_differ(cwd, capsys, monkeypatch, paper):
    from socm import plots as plotting

    model = paper
    model.save(cwd / "m.npz")
    rows, cols = model.lattice_shape
    titles = []
    real = plotting.domains_figure
    monkeypatch.setattr(plotting, "domains_figure",
                        lambda m, **kw: titles.append(kw["title"]) or real(m, **kw))
    R = (np.random.default_rng(0).random((400, 13)) < 0.4).astype(float)
    R[R.sum(axis=1) == 0, 0] = 1.0
    assoc, dom = (model.allocate_many(requires=R, method=k) for k in ("associative", "domain"))
    i = int(np.flatnonzero(assoc.robot != dom.robot)[0])  # a query the two rules split on
    names, robots = model.scenario_.feature_names, model.scenario_.robot_names
    text = ",".join(names[j] for j in np.flatnonzero(R[i]))
    code, _, _ = run(capsys, "show", "m.npz", "-o", "q.png", "--requires", text)
    assert code == 0
    owner, chosen = robots[dom.robot[i]], robots[assoc.robot[i]]
    bmu = divmod(int(assoc.bmu[i]), cols)
    assert titles[-1].endswith(f"query BMU {bmu} in {owner}'s domain; associative choice: "
                               f"{chosen}")
    run(capsys, "show", "m.npz", "-o", "d.png", "--requires", text, "--method", "domain")
    assert titles[-1].endswith(f"query BMU {bmu} in {owner}'s domain")


def test_the_query_mark_does_not_hide_the_unit_label_and_na_is_written(paper):
    from socm import plots as plotting

    fig = plotting.domains_figure(paper, query_bmu=(3, 0))
    ax = fig.axes[0]
    mark = next(a for a in ax.get_lines() if a.get_gid() == "query-bmu")
    assert all(t.get_zorder() > mark.get_zorder() for t in ax.texts)
    spread = {"socm": {k: {"mean": 1.0, "min": 1.0, "max": 1.0}
                       for k in ("learned", "symbol_only", "novel")},
              "direct": {"learned": {"mean": 0.9, "min": 0.8, "max": 1.0},
                         "symbol_only": {"mean": None}, "novel": {"mean": 0.9, "min": 0.9,
                                                                  "max": 0.9}}}
    fig = plotting.agreement_figure(spread)
    gids = [t.get_gid() for t in fig.axes[0].texts]
    assert gids == ["na-direct-symbol_only"]
    assert fig.axes[0].texts[0].get_text() == "n/a"


def test_names_without_glyphs_give_one_warning(tmp_path):
    from socm import plots as plotting

    scn = socm.Scenario.model_validate({
        "name": "e", "features": [{"name": "A", "group": "sensor"}],
        "tasks": [{"id": "\U0001f525fire", "requires": ["A"]},
                  {"id": "\U0001f30a\U0001f30awave", "requires": ["A"]}],
        "robots": [{"name": "\U0001f916bot", "capabilities": ["A"]}]})
    model = socm.SOCM(random_state=0, iterations=20).fit(scn)
    with pytest.warns(UserWarning) as caught:
        plotting.save_figure(plotting.domains_figure(model), tmp_path / "e.png")
    messages = [str(w.message) for w in caught]
    assert messages == ["3 characters of the names have no glyph in the figure's font and "
                        "are drawn as boxes"]


def test_show_refuses_a_lattice_too_large_to_draw(cwd, capsys):
    socm.SOCM(rows=201, cols=201, iterations=1, random_state=0).fit("paper").save(cwd / "b.npz")
    code, out, err = run(capsys, "show", "b.npz", "-o", "b.png")
    assert (code, out) == (2, "")
    assert error_line(err) == ("socm: error: b.npz: a 201 x 201 lattice is more than show "
                               "draws (40,000 units, 200 x 200)")
    assert listing(cwd) == ["b.npz"]
