"""Types are part of the contract: mypy passes on the package, with pyproject's config.

``python -m mypy`` from the repository root reads ``[tool.mypy]`` (strict on the core,
io, the planners and the fleet; the default elsewhere) and checks ``src/socm``. The
other tests show the check is a real one: the same configuration reports a misuse of
socm's types, and holds a map and an ensemble to the one ``Allocator`` protocol.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _mypy(*args: str) -> subprocess.CompletedProcess[str]:
    """``python -m mypy ARGS`` from the repository root (its pyproject.toml, its cache),
    reading socm from this checkout's ``src``."""
    env = {**os.environ, "MYPYPATH": str(ROOT / "src")}
    return subprocess.run([sys.executable, "-m", "mypy", *args], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=900, check=False)


def _check(tmp_path: Path, source: str) -> subprocess.CompletedProcess[str]:
    """mypy, with the repository's configuration, on one module of ``source``."""
    module = tmp_path / "typed_use.py"
    module.write_text(textwrap.dedent(source), encoding="utf-8")
    return _mypy("--config-file", str(ROOT / "pyproject.toml"), str(module))


@pytest.mark.slow  # the whole package, from a cold cache: about 40 s
def test_the_package_type_checks():
    result = _mypy()
    output = result.stdout + result.stderr
    assert result.returncode == 0, output
    assert "Success" in result.stdout, output


def test_the_check_reports_a_misuse_of_the_types(tmp_path):
    result = _check(tmp_path, """
        from socm.core.errors import InputError

        InputError("no such task", ("tasks", 1.5))  # a location holds keys and indices
    """)
    assert result.returncode == 1, result.stdout + result.stderr
    assert "typed_use.py:4: error:" in result.stdout
    assert "[arg-type]" in result.stdout


def test_a_map_and_an_ensemble_are_allocators(tmp_path):
    result = _check(tmp_path, """
        from socm.core import SOCM, Allocator, Ensemble, Scenario

        def fleet_of(model: Allocator) -> Scenario:
            return model.scenario_

        models: list[Allocator] = [SOCM(), Ensemble()]
        names = [r.name for m in models for r in fleet_of(m).robots]
    """)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "Success" in result.stdout
