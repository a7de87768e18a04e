"""``socm serve``, ``socm token create|list|revoke``, and the commands over a running service:
``socm task submit|list|show|cancel``, ``socm robot list|show|report``, ``socm events``.

The service's own modules load only when one of these runs (``socm --help`` and
the research commands stay light).
"""

from __future__ import annotations

import importlib
from collections.abc import Iterator
from contextlib import contextmanager
from enum import StrEnum
from pathlib import Path
from types import ModuleType
from typing import Annotated, Any

import typer
from rich.table import Table

from ..core.errors import InputError
from ..fleet import ROBOT_STATUSES
from ..planners import DEFAULT, live_planners, make_planner
from ._common import (
    CueOpt,
    JsonOpt,
    Policy,
    RequiresOpt,
    SymbolOpt,
    app,
    out,
    print_json,
    query_of,
    same_choices,
    share,
    weights_text,
)

DEFAULT_DB = "sqlite:///socm-fleet.db"
DEFAULT_URL = "http://127.0.0.1:8750"


class Role(StrEnum):
    viewer = "viewer"
    operator = "operator"
    admin = "admin"
    robot = "robot"


class RobotStatus(StrEnum):
    idle = "idle"
    working = "working"
    charging = "charging"
    error = "error"
    offline = "offline"


same_choices(RobotStatus, ROBOT_STATUSES)


class VdaVersion(StrEnum):
    v2_0_0 = "2.0.0"
    v2_1_0 = "2.1.0"

DbOpt = Annotated[str, typer.Option("--db", help="Database URL: sqlite:///PATH or "
                                                 "postgresql+psycopg://USER@HOST/DB.")]
UrlOpt = Annotated[str, typer.Option("--url", envvar="SOCM_URL", help=(
    "The service's URL; several, comma-separated (processes of one fleet), are tried "
    "in turn when one cannot be reached."))]
TokenOpt = Annotated[str | None, typer.Option("--token", envvar="SOCM_TOKEN", show_default=False,
                                              help="A bearer token (socm token create).")]

token_app = typer.Typer(no_args_is_help=True, help="Tokens of the fleet service.")
task_app = typer.Typer(no_args_is_help=True, help="Tasks of a running fleet service.")
robot_app = typer.Typer(no_args_is_help=True, help="Robots of a running fleet service.")
db_app = typer.Typer(no_args_is_help=True, help="The fleet service's database.")
app.add_typer(token_app, name="token")
app.add_typer(db_app, name="db")
app.add_typer(task_app, name="task")
app.add_typer(robot_app, name="robot")


def _extra(module: str) -> ModuleType:
    """``module``, or one clear error when the service's extra is not installed."""
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise InputError(f"the fleet service needs its extra: pip install 'socm[service]' "
                         f"({exc.name} is missing)", code="invalid_input") from None


def _client(url: str, token: str | None):
    """A client of ``url``, or of each of its comma-separated URLs (processes of one
    fleet: the next is tried when one cannot be reached)."""
    urls = [u.strip() for u in url.split(",") if u.strip()]
    return _extra("socm.client").FleetClient(urls=urls or [url], token=token)


@app.command("serve")
def serve_cmd(
    ctx: typer.Context,
    model: Annotated[Path, typer.Argument(help="Model file (.npz) to allocate with; its "
                                               "robots are the initial fleet, offline until "
                                               "they report.")],
    db: DbOpt = DEFAULT_DB,
    host: Annotated[str, typer.Option(help="Address to listen on.")] = "127.0.0.1",
    port: Annotated[int, typer.Option(min=1, max=65535)] = 8750,
    heartbeat_timeout: Annotated[float, typer.Option(
        min=0.1, help="Seconds without a report after which a robot is stale.")] = 30.0,
    workers: Annotated[int, typer.Option(min=1, max=64, help="Service processes.")] = 1,
    planner: Annotated[str | None, typer.Option(
        help=f"The planner that decides: {', '.join(live_planners())} (a new database: "
             f"{DEFAULT}); given, the fleet switches to it.")] = None,
    speed: Annotated[float, typer.Option(
        min=1e-6, max=1e6, help="Robots' speed in m/s, for the planners' travel times.")
                     ] = 1.0,
    mqtt: Annotated[str | None, typer.Option(
        help="mqtt://HOST[:PORT]: be the VDA 5050 master control of the vehicles on this "
             "broker.")] = None,
    mqtt_username: Annotated[str | None, typer.Option(help="socm's MQTT user.")] = None,
    mqtt_password_file: Annotated[Path | None, typer.Option(
        help="A file holding that user's password.")] = None,
    vda_interface: Annotated[str, typer.Option(help="The topics' interfaceName.")] = "uagv",
    vda_version: Annotated[VdaVersion, typer.Option(help="VDA 5050's version.")
                           ] = VdaVersion.v2_0_0,
    vda_capabilities: Annotated[Path | None, typer.Option(
        help="Rules that onboard a vehicle no robot is, by its factsheet (YAML or JSON; "
             "see the README).")] = None,
) -> None:
    """Run the fleet service (prints a new database's admin token once)."""
    from ..io import load_model

    served = load_model(model)  # one clear error for a bad file, before any database
    if planner is not None:
        make_planner(planner, live=True, loc=("--planner",))
    if mqtt is not None:
        vda = _extra("socm.service.vda.transport")
        rules = None
        if vda_capabilities is not None:
            rules = _extra("socm.service.vda.capabilities").CapabilityRules.load(
                vda_capabilities, served.scenario_.feature_names)
        vda.VdaConfig.parse(mqtt, password_file=mqtt_password_file, rules=rules)
    # the options are the settings' fields, by name (a setting with no option: SOCM_*)
    settings = _extra("socm.service.settings").Settings.load(**ctx.params)
    _extra("socm.service.run").serve(settings, say=lambda line: out.print(line))


@token_app.command("create")
def token_create_cmd(
    role: Annotated[Role, typer.Option(help="viewer < operator < admin, or robot.")],
    db: DbOpt = DEFAULT_DB,
    robot: Annotated[str | None, typer.Option(help="The robot a robot token speaks for (a "
                                                   "robot of the fleet).")] = None,
    name: Annotated[str, typer.Option(help="Who holds it (shown as a task's requester).")
                    ] = "",
    expires: Annotated[str | None, typer.Option(
        help="Refused after this long: 30d, 12h, 15m (s, m, h, d or w). Default: never.")
                       ] = None,
    init: Annotated[bool, typer.Option(
        "--init", help="Make the database if there is none (else a missing one is an "
                       "error).")] = False,
) -> None:
    """Print a new token (its last line of output); the database keeps only its hash."""
    tokens = _extra("socm.service.store.tokens")
    with _at_options():
        if (robot is None) == (role.value == "robot"):
            raise InputError("--robot goes with --role robot, and only with it",
                             ("robot",), code="invalid_input")
        lifetime = None if expires is None else tokens.parse_duration(expires)
        with _token_store(db, create=init) as store:
            out.print(store.create_token(role.value, robot, name, expires=lifetime))


@token_app.command("list")
def token_list_cmd(db: DbOpt = DEFAULT_DB, json: JsonOpt = False) -> None:
    """The tokens: holder, role, robot, prefix, when made, last used (to the minute),
    expiry, state. Never a token nor its hash."""
    stamp = _extra("socm.service.store.tokens").stamp
    with _at_options(), _token_store(db) as store:
        rows = store.list_tokens()
    times = ("created", "last_used", "expires", "revoked")
    if json:
        print_json([{k: (None if v is None else stamp(v)) if k in times else v
                     for k, v in row.items()} for row in rows])
        return
    table = Table(title=f"{len(rows)} token(s), times in UTC")
    widths = {"role": 8, "state": 7, "created": 10, "last used": 10, "expires": 10}
    for column in ("name", "role", "robot", "prefix", "created", "last used", "expires",
                   "state"):
        table.add_column(column, no_wrap=column == "prefix", overflow="fold",  # never cut
                         min_width=widths.get(column, len(column)))  # (times: 2 lines)
    for r in rows:
        when = {k: "-" if r[k] is None else stamp(r[k], short=True) for k in times}
        table.add_row(r["name"], r["role"], r["robot"] or "-", r["prefix"] or "-",
                      when["created"], when["last_used"], when["expires"], r["state"])
    out.print(table)


@token_app.command("revoke")
def token_revoke_cmd(
    which: Annotated[str, typer.Argument(
        metavar="NAME|PREFIX", help="The token's holder, or its prefix as socm token list "
                                    "shows it (socm_ and 8 characters).")],
    db: DbOpt = DEFAULT_DB,
    every: Annotated[bool, typer.Option("--all", help="Revoke every token of that name.")
                     ] = False,
) -> None:
    """Revoke a token: every service process refuses it within a second."""
    with _at_options(), _token_store(db) as store:
        revoked = store.revoke_tokens(which, every)
    for r in revoked:
        out.print(f"revoked {r['role']} token '{r['name']}' ({r['prefix'] or 'no prefix'})")


@db_app.command("snapshot")
def db_snapshot_cmd(db: DbOpt = DEFAULT_DB) -> None:
    """Write a snapshot of the fleet now (the service writes one every 100,000 events or
    10 minutes by itself): start-up replays only the events after the latest."""
    with _at_options(), _token_store(db) as store:
        store.open()
        seq = store.save_snapshot()
    out.print(f"snapshot of the fleet as of event {seq}")


@db_app.command("compact")
def db_compact_cmd(
    keep: Annotated[str, typer.Option(help="Keep the events of this long ago and since: "
                                           "30d, 12h (s, m, h, d or w).")],
    db: DbOpt = DEFAULT_DB,
) -> None:
    """Delete the events older than --keep that the latest snapshot holds (a snapshot is
    written first): never those after it. Tasks whose events go are no longer found
    once the service no longer holds them (the latest 1,000 ended, and all open ones,
    it does); streams resume from the oldest event kept."""
    tokens = _extra("socm.service.store.tokens")
    with _at_options():
        seconds = tokens.parse_duration(keep, ("keep",), "--keep")
        with _token_store(db) as store:
            store.open()
            gone = store.compact(seconds)
    out.print(f"deleted {gone['events']} event(s) and {gone['snapshots']} older "
              "snapshot(s)")


_TOKEN_LOCS = {"db": "--db", "robot": "--robot", "name": "--name", "expires": "--expires",
               "token": "NAME|PREFIX", "keep": "--keep"}


@contextmanager
def _at_options() -> Iterator[None]:
    """The library's errors about the token commands' inputs, located at their options."""
    try:
        yield
    except InputError as exc:
        if not exc.loc or exc.loc[0] not in _TOKEN_LOCS:
            raise
        raise type(exc)(exc.message, (_TOKEN_LOCS[str(exc.loc[0])], *exc.loc[1:]),
                        code=exc.code) from None


@contextmanager
def _token_store(url: str, create: bool = False) -> Iterator[Any]:
    """The store at ``url``, which must hold a fleet (unless it is to be ``create``-d)."""
    store = _extra("socm.service.store").FleetStore(url)
    try:
        store.check_database(create)
        yield store
    finally:
        store.close()


@task_app.command("submit")
def task_submit_cmd(
    task: Annotated[str | None, typer.Argument(help="A learned task id.")] = None,
    symbol: SymbolOpt = None, requires: RequiresOpt = None, cue: CueOpt = None,
    priority: Annotated[int, typer.Option(min=-1_000_000, max=1_000_000,
                                          help="Higher goes first.")] = 0,
    policy: Annotated[Policy, typer.Option(help="allocate, refuse or coalition.")
                      ] = Policy.allocate,
    label: Annotated[list[str] | None, typer.Option(help="A label (repeatable).")] = None,
    request_id: Annotated[str | None, typer.Option(
        help="The submission's id (default: a new one, printed). Submitting again with "
             "the same id and task returns the first task and books nothing.")] = None,
    url: UrlOpt = DEFAULT_URL, token: TokenOpt = None, json: JsonOpt = False,
) -> None:
    """Submit a task; prints where it went, and its request id: a retry with
    --request-id ID after an error is safe (the client itself retries a timeout)."""
    query = query_of(task, symbol, requires, cue)
    client_module = _extra("socm.client")
    rid = request_id if request_id is not None else client_module.new_request_id()
    with _client(url, token) as client:
        try:
            made = client.submit_task(**query.to_dict(), priority=priority,
                                      policy=policy.value, labels=label or [],
                                      request_id=rid)
        except client_module.ServiceError as exc:
            if exc.code != "unreachable":
                raise
            raise client_module.ServiceError(
                f"{exc.message}; the task may have been made: to retry safely, submit "
                f"again with --request-id {rid}", exc.loc, code=exc.code) from None
    _print_task(made, json)
    if not json:
        out.print(f"  request_id: {rid}")


@task_app.command("list")
def task_list_cmd(
    status: Annotated[list[str] | None, typer.Option(help="Only tasks in this status "
                                                          "(repeatable).")] = None,
    limit: Annotated[int, typer.Option(min=1, max=1000)] = 100,
    url: UrlOpt = DEFAULT_URL, token: TokenOpt = None, json: JsonOpt = False,
) -> None:
    """Tasks, oldest first."""
    with _client(url, token) as client:
        tasks = client.list_tasks(status, limit=limit)
    if json:
        print_json(tasks)
        return
    table = Table(title=f"{len(tasks)} task(s)")
    for column in ("id", "status", "assigned to", "coverage", "query", "reason"):
        table.add_column(column)
    for t in tasks:
        table.add_row(t["booking"]["id"], t["status"], ", ".join(t["assigned_to"]) or "-",
                      "-" if t["coverage"] is None else f"{t['coverage']:.2f}",
                      _query_text(t["query"]), t["reason"])
    out.print(table)


@task_app.command("show")
def task_show_cmd(task_id: str, url: UrlOpt = DEFAULT_URL, token: TokenOpt = None,
                  json: JsonOpt = False) -> None:
    """One task."""
    with _client(url, token) as client:
        _print_task(client.get_task(task_id), json)


@task_app.command("cancel")
def task_cancel_cmd(task_id: str, url: UrlOpt = DEFAULT_URL, token: TokenOpt = None,
                    json: JsonOpt = False) -> None:
    """Cancel a task; its robots are free again."""
    with _client(url, token) as client:
        _print_task(client.cancel_task(task_id), json)


@robot_app.command("list")
def robot_list_cmd(url: UrlOpt = DEFAULT_URL, token: TokenOpt = None,
                   json: JsonOpt = False) -> None:
    """The fleet's robots."""
    with _client(url, token) as client:
        robots = client.list_robots()
    _print_robots(robots, json, f"{len(robots)} robot(s)")


def _print_robots(robots: list[dict], as_json: bool, title: str | None = None) -> None:
    """Robots as a table (as JSON with ``as_json``: one robot as an object)."""
    if as_json:
        print_json(robots if title is not None else robots[0])
        return
    table = Table(title=title)
    for column in ("name", "state", "task", "battery", "capabilities"):
        table.add_column(column)
    for r in robots:
        table.add_row(r["name"], r["state"], r["task_id"] or "-",
                      "-" if r["battery"] is None else f"{r['battery']:.0%}",
                      weights_text(r["capabilities"]))
    out.print(table)


@robot_app.command("show")
def robot_show_cmd(name: str, url: UrlOpt = DEFAULT_URL, token: TokenOpt = None,
                   json: JsonOpt = False) -> None:
    """One robot."""
    with _client(url, token) as client:
        _print_robots([client.get_robot(name)], json)


@robot_app.command("report")
def robot_report_cmd(
    name: str,
    status: Annotated[RobotStatus, typer.Option(help="The robot's status now.")],
    battery: Annotated[float | None, typer.Option(callback=share, help="In [0, 1].")] = None,
    url: UrlOpt = DEFAULT_URL, token: TokenOpt = None, json: JsonOpt = False,
) -> None:
    """Report a robot's state (what the robot itself sends, at least every heartbeat
    timeout); prints the robot."""
    with _client(url, token) as client:
        _print_robots([client.report_state(name, status.value, battery=battery)], json)


@app.command("events")
def events_cmd(
    after: Annotated[int, typer.Option(min=0, help="Only events after this seq.")] = 0,
    follow: Annotated[bool, typer.Option(help="Keep waiting for new events.")] = False,
    url: UrlOpt = DEFAULT_URL, token: TokenOpt = None,
) -> None:
    """The service's event log, one JSON object per line."""
    with _client(url, token) as client:
        for event in client.events(after, follow=follow):
            print_json(event)


def _query_text(query: dict) -> str:
    ((kind, value),) = query.items()
    if kind == "task":
        return value
    return f"{kind}: {weights_text(value) if isinstance(value, dict) else value}"


def _print_task(task: dict, as_json: bool) -> None:
    if as_json:
        print_json(task)
        return
    who = ", ".join(task["assigned_to"]) or "nobody yet"
    cover = "" if task["coverage"] is None else f" (coverage {task['coverage']:.2f})"
    out.print(f"{task['booking']['id']}: {task['status']}, {who}{cover}")
    if task["missing"]:
        out.print(f"  missing: {', '.join(task['missing'])}")
