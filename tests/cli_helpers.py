"""Helpers for driving the command line in-process."""

from __future__ import annotations

import os
from pathlib import Path

from socm.cli import main


def run(capsys, *args) -> tuple[int, str, str]:
    """Exit code, stdout and stderr of ``socm ARGS``."""
    code = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return code, out, err


def error_line(err: str) -> str:
    """The one line of an error on stderr (no traceback, no second line)."""
    assert "Traceback" not in err
    line = err.strip()
    assert line
    assert "\n" not in line, err
    return line


def listing(path: Path) -> list[str]:
    """Every entry, hidden ones too (temporary files start with '.')."""
    return sorted(os.listdir(path))
