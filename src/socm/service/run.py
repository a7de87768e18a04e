"""Starting the service: open the database, then uvicorn with one or more workers.

Each worker process reads its :class:`~socm.service.settings.Settings` from the
``SOCM_*`` environment, which :func:`serve` fills from its own; a process started
by hand is configured the same way::

    SOCM_DB=sqlite:///fleet.db uvicorn --factory socm.service.run:app_from_env
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Callable
from typing import Any

import uvicorn
from fastapi import FastAPI

from ..core.errors import InputError
from .app import create_app
from .settings import Settings
from .store import FleetStore
from .store.locking import Unavailable

__all__ = ["app_from_env", "open_store", "serve"]


def open_store(settings: Settings, say: Callable[[str], None] = print) -> FleetStore:
    """The store at ``settings.db``, migrated and loaded; seeded with ``settings.model``
    when new. Says (once) the admin token of a new database, and which model is served."""
    store = FleetStore(settings.db, settings.heartbeat_timeout, speed=settings.speed)
    model_file = settings.model
    data = model_file.read_bytes() if model_file is not None else None
    try:
        token = store.open(data, label=model_file.name if model_file else "")
    except Unavailable as exc:  # (say which database: a read-only one is refused here)
        url = store.dialect.url
        shown = settings.db if url.password is None else url.render_as_string()  # (***)
        raise Unavailable(f"{shown}: {exc.message}", ("--db",)) from None
    if data is not None and store.model_sha256() != hashlib.sha256(data).hexdigest():
        say(f"socm: the database already serves model {store.model_id}; {model_file} is "
            "not loaded (PUT /model replaces the model)")
    if token is not None:
        say("socm: a new database: its admin token, shown this once:")
        say(token)
    planner = settings.planner
    if planner is not None and planner != store.fleet.planner_name:
        store.write(lambda fleet, now: (None, fleet.use_planner(planner, now, by="socm serve")))
    return store


def transports(settings: Settings, store: FleetStore) -> list[Any]:
    """The transports ``settings`` ask for (the VDA 5050 session with ``--mqtt``), checked
    before anything serves: one clear error for a bad URL or rule file."""
    if settings.mqtt is None:
        return []
    from .vda.capabilities import CapabilityRules
    from .vda.transport import VdaConfig, VdaTransport

    rules = None
    if settings.vda_capabilities is not None:
        try:
            rules = CapabilityRules.load(settings.vda_capabilities,
                                         store.fleet.feature_names)
        except InputError as exc:
            raise exc.located("--vda-capabilities") if not exc.source else exc from None
    config = VdaConfig.parse(settings.mqtt, username=settings.mqtt_username,
                             password_file=settings.mqtt_password_file,
                             interface=settings.vda_interface,
                             version=settings.vda_version, rules=rules)
    return [VdaTransport(store, config)]


def serve(settings: Settings, say: Callable[[str], None] = print) -> None:
    """Serve as ``settings`` say: in this process, or in ``settings.workers`` worker
    processes that read them from the environment."""
    store = open_store(settings, say)
    host, port = settings.host, settings.port
    say(f"socm: serving {settings.db} on http://{host}:{port} with the "
        f"{store.fleet.planner_name} planner (docs at /docs)")
    options: dict[str, Any] = {"host": host, "port": port, "log_level": "info",
                               "access_log": False, "timeout_graceful_shutdown": 3}
    running = transports(settings, store)
    if settings.mqtt is not None:
        say(f"socm: VDA 5050 {settings.vda_version} vehicles over {settings.mqtt} "
            f"(interface {settings.vda_interface})")
    if settings.workers == 1:
        try:
            uvicorn.run(create_app(store, transports=running,
                                   stream_limits=settings.stream_limits()), **options)
        finally:  # (uvicorn raises the signal that stopped it again, once it has stopped)
            store.close()  # SQLite's log checkpointed into the file, and removed
        return
    store.close()  # each worker opens its own, migrated and seeded: no model file to read
    for name, value in settings.model_copy(update={"model": None}).environ().items():
        if value is None:
            os.environ.pop(name, None)
        else:
            os.environ[name] = value
    uvicorn.run("socm.service.run:app_from_env", factory=True, workers=settings.workers,
                **options)


def app_from_env() -> FastAPI:
    """The app of a process configured by ``SOCM_*`` variables: a worker of ``socm serve
    --workers N``, or one started by hand."""
    settings = Settings.load()
    store = open_store(settings)
    return create_app(store, transports=transports(settings, store),
                      stream_limits=settings.stream_limits(), close_store=True)
