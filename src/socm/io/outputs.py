"""Writing outputs all or nothing: a failed command leaves no partial file behind."""

from __future__ import annotations

import os
import shutil
import signal
import tempfile
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from types import FrameType

from ..core.errors import OutputError

__all__ = ["atomic_path", "check_output_dir", "check_output_path", "staged_directory"]


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def check_output_path(path: str | Path) -> Path:
    """Fail early, before any work, if ``path`` cannot be written as a file."""
    path = Path(path)
    if not path.parent.is_dir():
        raise OutputError(f"{path}: directory '{path.parent}' does not exist")
    if path.is_dir():
        raise OutputError(f"{path}: is a directory")
    return path


@contextmanager
def _signals_held() -> Iterator[None]:
    """SIGINT and SIGTERM wait until the block is done (then they are raised again): for
    a step a signal must not cut in two, such as making a temporary file and arming
    its removal, or moving the files of an output.

    Python runs signal handlers in the main thread, whichever thread the signal
    came to, so the handlers are swapped for ones that only take note (blocking the
    signal in this thread would not hold it: another thread may take it).
    """
    if threading.current_thread() is not threading.main_thread():
        yield  # (handlers cannot be set here, and do not run here either)
        return
    noted: list[int] = []

    def note(signum: int, frame: FrameType | None) -> None:
        noted.append(signum)

    previous = {s: signal.signal(s, note) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler if handler is not None else signal.SIG_DFL)
        if noted:
            signal.raise_signal(noted[0])


@contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; move it into place only on success.

    A failure (or a signal, at any point) leaves nothing behind: no partial output
    file.
    """
    path = check_output_path(path)
    tmp = None
    try:
        with _signals_held():
            try:
                fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=path.suffix,
                                           dir=path.parent)
            except OSError as exc:
                raise OutputError(f"{path}: cannot write here ({exc.strerror})") from None
            os.close(fd)
        yield Path(tmp)
        with _signals_held():
            os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes it private: the usual mode
            os.replace(tmp, path)
    finally:
        if tmp is not None and os.path.exists(tmp):
            os.unlink(tmp)


def _writable(directory: Path) -> str | None:
    """Why nothing can be written in ``directory`` (None: it can). Tried, not guessed
    from permission bits, which say nothing about read-only mounts or root."""
    try:
        with tempfile.TemporaryFile(dir=directory):
            return None
    except OSError as exc:
        return exc.strerror or exc.__class__.__name__


def check_output_dir(out_dir: str | Path) -> Path:
    """Fail early, before any work, if ``out_dir`` cannot become the output directory:
    its parent (where the files are staged) and the directory itself, when it
    exists, must take files."""
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise OutputError(f"{out_dir}: exists and is not a directory")
    parent = out_dir.absolute().parent
    if not parent.is_dir():
        raise OutputError(f"{out_dir}: parent directory '{parent}' does not exist")
    for directory in (parent, out_dir) if out_dir.is_dir() else (parent,):
        reason = _writable(directory)
        if reason is not None:
            raise OutputError(f"{out_dir}: cannot write here ({reason})")
    return out_dir


@contextmanager
def staged_directory(out_dir: str | Path) -> Iterator[Path]:
    """Yield an empty staging directory; on success move its files into ``out_dir``,
    all of them (a signal waits until they are moved) or, on a failure or a signal
    before, none."""
    out_dir = check_output_dir(out_dir)
    staging = None
    try:
        with _signals_held():
            try:
                staging = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.",
                                                dir=out_dir.absolute().parent))
            except OSError as exc:
                raise OutputError(f"{out_dir}: cannot write here ({exc.strerror})") from None
        yield staging
        with _signals_held():
            out_dir.mkdir(exist_ok=True)
            for f in sorted(staging.iterdir()):
                os.replace(f, out_dir / f.name)
    finally:
        if staging is not None:
            with _signals_held():
                shutil.rmtree(staging, ignore_errors=True)
