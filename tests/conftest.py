"""Shared fixtures."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from service_helpers import Postgres

import socm


@pytest.fixture
def cwd(tmp_path, monkeypatch) -> Path:
    """An empty working directory (file names in messages are then exact)."""
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("SOCM_DEBUG", raising=False)
    return tmp_path


@pytest.fixture(scope="session")
def paper() -> socm.SOCM:
    """The paper's model: the paper scenario, seed 0, the default parameters.

    Shared by every test that asks for it: use it, never change it (``with_robots``
    and its kind return a new model; ``set_params`` or ``fit`` would not).
    """
    return socm.SOCM(random_state=0).fit("paper")


@pytest.fixture(scope="session")
def paper_file(paper, tmp_path_factory) -> Path:
    """:func:`paper` saved to a file of its own, to read, never to write."""
    path = tmp_path_factory.mktemp("paper") / "paper.npz"
    paper.save(path)
    return path


@pytest.fixture(scope="session")
def postgres():
    """``(cluster, url)``: a throw-away PostgreSQL cluster for the session and the URL of
    its database ``fleet``; ``cluster.database(name)`` makes another."""
    pg = Postgres()
    if pg.bin is None:
        if os.environ.get("CI") or os.environ.get("SOCM_CI"):
            pytest.fail("PostgreSQL is not installed; .ci/run installs it")
        pytest.skip("PostgreSQL is not installed (CI installs it)")
    url = pg.start()
    yield pg, url
    pg.stop()
