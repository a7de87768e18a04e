"""The package's shape: which package imports which, no cycles, a light ``import socm``,
old module names, and the documented error codes."""

from __future__ import annotations

import re
import subprocess
import sys
import warnings
from pathlib import Path

import grimp
import pytest

import socm

ROOT = Path(__file__).resolve().parents[1]
#: Lowest first: a package may import only packages below it (docs/architecture.md).
LAYERS = [["socm.core"], ["socm.io"], ["socm.planners"], ["socm.fleet"], ["socm.plots"],
          ["socm.sim", "socm.research"], ["socm.cli", "socm.service", "socm.client"]]
HEAVY = ("scipy", "matplotlib", "typer", "rich", "pandas", "joblib", "distributed", "numba",
         "fastapi", "sqlalchemy")


@pytest.fixture
def graph():
    """A fresh import graph of socm (tests add imports to it)."""
    return grimp.build_graph("socm")


def test_import_linter_contract_is_kept(capsys):
    from importlinter.cli import lint_imports

    assert lint_imports(config_filename=str(ROOT / "pyproject.toml"), no_cache=True) == 0
    assert "1 kept, 0 broken" in capsys.readouterr().out


def _layer(module: str) -> int | None:
    for i, layer in enumerate(LAYERS):
        if any(module == p or module.startswith(p + ".") for p in layer):
            return i
    return None


def _upward(graph) -> list[tuple[str, str]]:
    bad = []
    for importer in graph.modules:
        for imported in graph.find_modules_directly_imported_by(importer):
            a, b = _layer(importer), _layer(imported)
            if a is not None and b is not None and b > a:
                bad.append((importer, imported))
    return bad


def test_no_import_points_upward(graph):
    assert _upward(graph) == []
    # The check can fail: an import from the core into io is caught.
    graph.add_import(importer="socm.core.model", imported="socm.io.modelfile")
    assert _upward(graph) == [("socm.core.model", "socm.io.modelfile")]


def _cycles(graph) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph.find_modules_directly_imported_by(v):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            part = []
            while True:
                w = stack.pop()
                on.discard(w)
                part.append(w)
                if w == v:
                    break
            if len(part) > 1:
                out.append(sorted(part))

    for v in sorted(graph.modules):
        if v not in index:
            visit(v)
    return out


def test_no_import_cycle_anywhere(graph):
    assert _cycles(graph) == []
    graph.add_import(importer="socm.core.names", imported="socm.core.query")
    assert _cycles(graph) == [["socm.core.names", "socm.core.query"]]


def _loaded(code: str, modules: tuple[str, ...]) -> list[str]:
    """Which of ``modules`` a fresh interpreter holds after running ``code``."""
    code += f"; import sys; print(' '.join(m for m in {modules!r} if m in sys.modules))"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True)
    return done.stdout.split()


@pytest.mark.slow
def test_import_socm_loads_the_core_only():
    assert _loaded("import socm", HEAVY) == []
    # ... and they do load when a feature needs them: numba with the first map.
    assert _loaded("import socm; socm.SOCM(iterations=5).fit('paper')",
                   ("numba", "matplotlib")) == ["numba"]


@pytest.mark.slow
def test_the_service_s_store_imports_without_the_http_stack():
    """A transport of its own (MQTT) can use the store, its settings and tables alone."""
    http = ("fastapi", "starlette", "uvicorn")
    light = "import socm.service, socm.service.store, socm.service.settings, socm.service.db"
    assert _loaded(light, http) == []
    # The check can fail: the app (asked for by name) brings FastAPI in.
    assert _loaded(light + "; socm.service.create_app", http) == ["fastapi", "starlette"]


def test_old_module_names_still_work_and_say_where_they_moved():
    sys.modules.pop("socm.model", None)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        import socm.model as old  # noqa: PLC0415
    assert old is socm.core.model
    assert old.SOCM is socm.SOCM
    assert any("socm.model is now socm.core.model" in str(w.message) for w in caught)
    assert all(w.category is DeprecationWarning for w in caught)


def test_every_error_code_is_documented():
    text = (ROOT / "docs" / "errors.md").read_text(encoding="utf-8")
    errors, _, dropped = text.partition("## VDA 5050: messages dropped")
    documented = set(re.findall(r"^\| `([a-z_]+)` \|", errors, flags=re.M))
    assert documented == set(socm.CODES)
    from socm.service.vda.transport import DROPS  # noqa: PLC0415

    assert set(re.findall(r"^\| `([a-z_]+)` \|", dropped, flags=re.M)) == set(DROPS)
    with pytest.raises(AssertionError, match="undocumented error code"):
        socm.InputError("x", code="no_such_code")


def test_errors_are_data():
    with pytest.raises(socm.InputError) as info:
        socm.SOCM(random_state=0).fit("paper").allocate(requires=["Camra"])
    exc = info.value
    assert exc.code == "unknown_feature" and exc.loc == ("requires", 0)
    assert exc.to_dict() == {"code": "unknown_feature", "loc": ["requires", 0],
                             "message": exc.message}
    assert str(exc) == f"requires[0]: {exc.message}"
    assert exc.message.startswith("unknown feature 'Camra' (did you mean 'Camera'?)")


@pytest.mark.parametrize(("batch", "code", "loc"), [
    ({"cue": [["Fast"], ["Fast", "Fins"]]}, "unknown_feature", ("cue", 1, 1)),
    ({"requires": [["Fast"], ["Fast", "Fast"]]}, "duplicate_feature", ("requires", 1, 1)),
    ({"cue": [[]]}, "empty", ("cue", 0)),
    ({"requires": [{"Fast": 2.0}]}, "out_of_range", ("requires", 0, "Fast")),
    ({"task": ["Door", "Nope"]}, "unknown_task", ("task", 1)),
    ({"symbol": [3]}, "wrong_type", ("symbol", 0)),
])
def test_a_batch_s_errors_say_which_row_and_item(batch, code, loc):
    with pytest.raises(socm.InputError) as info:
        socm.SOCM(random_state=0).fit("paper").allocate_many(**batch)
    assert (info.value.code, info.value.loc) == (code, loc)
