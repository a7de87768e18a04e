"""The fleet service (``socm serve``): the fleet core over HTTP, state in a database.

:class:`~socm.service.store.FleetStore` commits the fleet's events to SQLite
or PostgreSQL; :class:`~socm.service.settings.Settings` is what a service
process is configured with; :func:`~socm.service.app.create_app` puts a FastAPI
application over the store; :func:`~socm.service.run.serve` runs it under
uvicorn. Needs the ``service`` extra.

Importing this package loads none of them: the store, the settings and the
tables import without the HTTP stack (FastAPI, uvicorn), which loads only with
the app, so another transport can use the store alone.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from .app import create_app
    from .settings import Settings
    from .store import FleetStore

__all__ = ["FleetStore", "Settings", "create_app"]

_HOME = {"FleetStore": ".store", "Settings": ".settings", "create_app": ".app"}


def __getattr__(name: str) -> Any:
    if name not in _HOME:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(_HOME[name], __name__), name)
