"""The ``socm`` command line: a thin layer over the library, one module per group of
commands (``scenarios``, ``models``, ``research``, ``sim``, ``service``, ``vda``).

Exit codes: 0 success, 2 bad input or usage (one line on stderr), 1 an
unexpected failure (a bug: one line, and the traceback with ``SOCM_DEBUG=1``).
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import traceback
import warnings
from typing import Annotated

import typer

from .. import __version__
from ..core.errors import InputError
from . import models, research, scenarios, service, sim, vda  # noqa: F401 (they register commands)
from ._common import app, err, out

__all__ = ["app", "main"]


def _print_version(value: bool) -> None:
    if value:
        out.print(f"socm {__version__}")
        raise typer.Exit()


@app.callback()
def _options(version: Annotated[bool, typer.Option(
        "--version", callback=_print_version, is_eager=True,
        help="Print the version and exit.")] = False) -> None:
    """The options of ``socm`` itself (before any command)."""


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    err.print(f"socm: warning: {message}")


class _Signalled(BaseException):
    """SIGTERM or SIGINT, raised where the process is, so every ``finally`` (temporary
    files, staging directories) runs before it exits. Not an Exception, and not a
    KeyboardInterrupt, which the option parser would catch and print around."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum


_received: list[int] = []  # the signals this run was sent


def _on_signal(signum, frame) -> None:
    _received.append(signum)
    raise _Signalled(signum)


def _raised_again(hook):
    """``sys.unraisablehook`` for the run: a signal raised where Python drops
    exceptions (a ``__del__``, a callback from C) is raised again a moment later, so
    it lands in the main thread's own code and still ends the run."""
    def unraisable(info) -> None:
        if isinstance(info.exc_value, _Signalled):
            later = threading.Timer(0.05, signal.raise_signal, (info.exc_value.signum,))
            later.daemon = True
            later.start()
            return
        hook(info)
    return unraisable


_SIGNALS = {signal.SIGINT: "interrupted", signal.SIGTERM: "terminated"}


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns (and, from the console script, exits with) the code:
    128 + the signal's number after SIGINT (130) or SIGTERM (143)."""
    # Handlers can only be set from the main thread (an embedding program may run us
    # elsewhere, and keeps its own).
    main_thread = threading.current_thread() is threading.main_thread()
    previous = {s: signal.signal(s, _on_signal) for s in _SIGNALS} if main_thread else {}
    hook = sys.unraisablehook
    if main_thread:
        sys.unraisablehook = _raised_again(hook)
    _received.clear()
    try:
        try:
            return _run(argv)
        finally:
            for s, handler in previous.items():
                signal.signal(s, handler)
            sys.unraisablehook = hook
    except _Signalled as exc:
        err.print(f"socm: {_SIGNALS[signal.Signals(exc.signum)]}")
        return 128 + exc.signum


def _run(argv: list[str] | None) -> int:
    with warnings.catch_warnings():
        warnings.showwarning = _show_warning
        try:
            rv = app(args=argv, prog_name="socm", standalone_mode=False)
            return rv if isinstance(rv, int) else 0
        except typer.TyperException as exc:  # usage errors: bad option, missing argument
            if type(exc).__name__ == "NoArgsIsHelpError":  # bare `socm`: show the help
                out.print(exc.format_message())
                return 0
            ctx = getattr(exc, "ctx", None)
            where = ctx.command_path if ctx is not None else "socm"
            err.print(f"{where}: error: {' '.join(exc.format_message().split())}")
            return exc.exit_code
        except InputError as exc:
            err.print(f"socm: error: {exc}")
            return 2
        except typer.Abort:  # a prompt answered with Ctrl-D
            err.print("socm: aborted")
            return 130
        except MemoryError:
            err.print("socm: error: not enough memory for this run (fewer tasks or "
                      "iterations, or a smaller lattice, would fit)")
            return 2
        except Exception as exc:  # a bug, not bad input
            if _received:  # or what a signal broke where it landed (an import, say)
                raise _Signalled(_received[0]) from exc
            if os.environ.get("SOCM_DEBUG"):
                traceback.print_exc()
            err.print(f"socm: internal error: {exc.__class__.__name__}: {exc} (set "
                      "SOCM_DEBUG=1 for the traceback)")
            return 1
