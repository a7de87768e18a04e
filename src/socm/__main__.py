"""``python -m socm`` and the ``socm`` command.

A signal that comes while the command line is still loading (typer and rich
take a moment to import on a busy machine) is noted, not raised (an exception
raised in the middle of an import may be dropped), and ends the run as soon as
it has loaded, as one that comes later does: one line, exit 128 + the signal's
number, no traceback. (Python imports the package itself, ``import socm``,
before any of this runs.)
"""

import signal
import sys
import threading

_NAMES = {signal.SIGINT: "interrupted", signal.SIGTERM: "terminated"}


def run() -> int:
    """The ``socm`` command (:func:`socm.cli.main` once it has loaded)."""
    noted: list[int] = []
    if threading.current_thread() is threading.main_thread():
        for signum in _NAMES:
            signal.signal(signum, lambda signum, frame: noted.append(signum))
    from .cli import main

    if noted:
        sys.stderr.write(f"socm: {_NAMES[signal.Signals(noted[0])]}\n")
        return 128 + noted[0]
    return main()


if __name__ == "__main__":
    sys.exit(run())
