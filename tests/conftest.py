"""Shared fixtures."""

from __future__ import annotations

from pathlib import Path

import pytest


@pytest.fixture
def cwd(tmp_path, monkeypatch) -> Path:
    """An empty working directory (file names in messages are then exact)."""
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("SOCM_DEBUG", raising=False)
    return tmp_path
