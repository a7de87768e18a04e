"""Where numba keeps the compiled kernels, on installs that cannot write next to them.

numba caches compiled code next to the source or in the user's cache
directory. A read-only install (a container image, a service user such as
``nobody`` with no home) has neither, and numba then refuses to define a
cached function at all. :func:`cache_compiled_code` finds a place before the
kernels are defined: numba's own choice if it has one, else a private
directory in the temporary directory, else no cache (one warning; every
process then compiles again).
"""

from __future__ import annotations

import os
import stat
import tempfile
import warnings
from pathlib import Path

import numba

__all__ = ["cache_compiled_code"]


def _probe() -> None:
    """A function for numba to find a cache location for (never compiled)."""


def _numba_can_cache() -> bool:
    try:
        numba.njit(cache=True)(_probe)
    except RuntimeError:  # "cannot cache function ...: no locator available"
        return False
    return True


def _private_dir() -> Path | None:
    """``$TMPDIR/socm-numba-<uid>``, made by us and writable by us alone: numba's cache
    files are unpickled, so a directory someone else could write to is never used.
    Never the working directory (where ``tempfile`` falls back to last)."""
    try:
        temp = Path(tempfile.gettempdir())  # FileNotFoundError: no writable one at all
        if temp.resolve() == Path.cwd().resolve():
            return None
        path = temp / f"socm-numba-{os.getuid()}"
        path.mkdir(mode=0o700, exist_ok=True)
        info = path.lstat()
        if (not stat.S_ISDIR(info.st_mode) or info.st_uid != os.getuid()
                or info.st_mode & (stat.S_IWGRP | stat.S_IWOTH)):
            return None
        with tempfile.TemporaryFile(dir=path):
            pass
    except OSError:
        return None
    return path


def cache_compiled_code() -> bool:
    """Whether the kernels can be cached, with numba pointed at a usable place."""
    if _numba_can_cache():
        return True
    private = _private_dir()
    if private is not None:
        # numba.config sets its attributes from the environment at run time (through
        # globals()), so the type checker sees none of them.
        numba.config.CACHE_DIR = str(private)  # type: ignore[attr-defined]
        if _numba_can_cache():
            return True
    warnings.warn("no writable place to cache the compiled code (set NUMBA_CACHE_DIR); it "
                  "is compiled again in every process", RuntimeWarning, stacklevel=2)
    return False
