"""The VDA 5050 test harness: real, independent parts, none of socm's logic.

- ``mosquitto``: a throw-away Mosquitto of the distribution's on a free loopback port
  (``mosquitto_factory`` for more, or one with a password file and an ACL file);
- ``start_agvs``: virtual AGVs, vda-5050-lib's ``AgvController`` with its
  ``VirtualAgvAdapter`` in node (``agvs/agvs.mjs``), online before it returns;
- ``mqtt_probe``: an MQTT client (aiomqtt) that subscribes to topics, keeps every message
  for assertions and publishes raw messages: a test's master control is built on it.

Missing mosquitto, node or the npm packages skip these tests with the reason, and fail
them when ``SOCM_CI`` (or ``CI``) is set: ``.ci/run`` installs them.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import os
import pwd
import shutil
import signal
import socket
import subprocess
import tempfile
import threading
import time
import uuid
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

AGVS_DIR = Path(__file__).parent / "agvs"
AGVS_SCRIPT = AGVS_DIR / "agvs.mjs"
INTERFACE = "uagv"


def _unavailable(reason: str) -> None:
    """Skip with the reason, or fail in CI (which installs what is missing)."""
    if os.environ.get("CI") or os.environ.get("SOCM_CI"):
        pytest.fail(f"{reason} (.ci/run installs it)", pytrace=False)
    pytest.skip(reason)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _accepts(port: int) -> bool:
    try:
        with socket.create_connection(("127.0.0.1", port), timeout=0.5):
            return True
    except OSError:
        return False


# --- the broker -------------------------------------------------------------------------


class Mosquitto:
    """``mosquitto -c CONF`` in a directory of its own: a listener on 127.0.0.1 only,
    persistence off, anonymous clients allowed unless ``users`` (name -> password) is
    given; ``acl`` is the ACL file's text (with ``users`` and none: each user may read
    and write every topic).

    As root, mosquitto drops to its ``mosquitto`` user before it reads the password
    and ACL files, so the directory is a fresh one outside pytest's (root-only) tree,
    owned by that user, and removed at :meth:`stop`.
    """

    def __init__(self, users: dict[str, str] | None = None, acl: str | None = None):
        self.binary = shutil.which("mosquitto") or (
            "/usr/sbin/mosquitto" if Path("/usr/sbin/mosquitto").exists() else None)
        if self.binary is None:
            _unavailable("mosquitto is not installed (Debian package mosquitto)")
        self.users = dict(users or {})
        self.acl = acl
        if acl is not None and not self.users:
            raise ValueError("an ACL needs users")
        self.host = "127.0.0.1"
        self.port = 0
        self.dir: Path | None = None
        self.proc: subprocess.Popen[bytes] | None = None

    @property
    def url(self) -> str:
        return f"mqtt://{self.host}:{self.port}"

    def _owner(self) -> tuple[int, int] | None:
        if os.geteuid() != 0:
            return None
        try:
            user = pwd.getpwnam("mosquitto")
        except KeyError:
            return None
        return user.pw_uid, user.pw_gid

    def _write(self, name: str, text: str) -> Path:
        assert self.dir is not None
        path = self.dir / name
        path.write_text(text)
        path.chmod(0o600)
        owner = self._owner()
        if owner:
            os.chown(path, *owner)
        return path

    def _configure(self) -> Path:
        self.dir = Path(tempfile.mkdtemp(prefix="socm-mosquitto-"))
        owner = self._owner()
        if owner:
            os.chown(self.dir, *owner)
        lines = [
            f"listener {self.port} {self.host}",
            "persistence false",
            "set_tcp_nodelay true",  # (as examples/mosquitto: no Nagle delays)
            f"allow_anonymous {'false' if self.users else 'true'}",
            "log_dest stderr",
            "log_type error",
            "log_type warning",
            "log_type notice",
            "log_type information",
            "connection_messages true",
        ]
        if os.geteuid() == 0 and owner is None:
            lines.append("user root")  # no mosquitto user to drop to
        if self.users:
            passwords = self._write("passwords", "".join(
                f"{name}:{password}\n" for name, password in self.users.items()))
            # -U: hash a file of name:password lines in place
            tool = shutil.which("mosquitto_passwd") or "/usr/bin/mosquitto_passwd"
            subprocess.run([tool, "-U", str(passwords)], check=True,
                           capture_output=True, timeout=30)
            lines.append(f"password_file {passwords}")
            acl = self.acl
            if acl is None:
                acl = "".join(f"user {name}\ntopic readwrite #\n" for name in self.users)
            lines.append(f"acl_file {self._write('acl', acl)}")
        return self._write("mosquitto.conf", "\n".join(lines) + "\n")

    def start(self, timeout: float = 15.0) -> Mosquitto:
        """Start on a free port (or the same one again, after :meth:`stop`) and wait
        until it accepts connections."""
        keep_port = self.port != 0
        deadline = time.monotonic() + timeout
        while True:
            if not keep_port:
                self.port = _free_port()
            if self.dir is None:
                conf = self._configure()
            else:
                conf = self.dir / "mosquitto.conf"
                text = conf.read_text().splitlines()
                text[0] = f"listener {self.port} {self.host}"
                conf.write_text("\n".join(text) + "\n")
            self.log = open(self.dir / "mosquitto.log", "ab")  # noqa: SIM115 (kept open)
            offset = self.log.tell()
            self.proc = subprocess.Popen([self.binary, "-c", str(conf)], stdout=self.log,
                                         stderr=subprocess.STDOUT, start_new_session=True)
            while time.monotonic() < deadline:
                if self.proc.poll() is not None:
                    break
                if _accepts(self.port):
                    return self
                time.sleep(0.02)
            self._reap()
            log = self.read_log(offset)
            # a port taken between _free_port and the bind: try another one
            if "Address already in use" in log and time.monotonic() < deadline:
                if not keep_port:
                    continue
                time.sleep(0.1)
                continue
            raise RuntimeError(f"mosquitto did not start on port {self.port}:\n{log}")

    def read_log(self, since: int = 0) -> str:
        """The broker's log (from byte ``since`` on)."""
        if self.dir is None or not (self.dir / "mosquitto.log").exists():
            return ""
        return (self.dir / "mosquitto.log").read_bytes()[since:].decode(errors="replace")

    def _reap(self) -> None:
        if self.proc is not None:
            if self.proc.poll() is None:
                self.proc.terminate()
                try:
                    self.proc.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    self.proc.kill()
                    self.proc.wait(timeout=10)
            self.log.close()
        self.proc = None

    def restart(self, timeout: float = 15.0) -> Mosquitto:
        """Stop the broker (its clients see the connection close) and start it again on
        the same port; persistence is off, so it forgets every retained message."""
        self._reap()
        return self.start(timeout)

    def stop(self) -> None:
        self._reap()
        if self.dir is not None:
            shutil.rmtree(self.dir, ignore_errors=True)
            self.dir = None


@pytest.fixture
def mosquitto_factory() -> Iterator[Callable[..., Mosquitto]]:
    """``mosquitto_factory(users=None, acl=None)``: start another broker, stopped at
    teardown."""
    brokers: list[Mosquitto] = []

    def start(users: dict[str, str] | None = None, acl: str | None = None) -> Mosquitto:
        broker = Mosquitto(users, acl)
        brokers.append(broker)
        return broker.start()

    yield start
    for broker in brokers:
        broker.stop()


@pytest.fixture
def mosquitto(mosquitto_factory) -> Mosquitto:
    """A running broker of the test's own, anonymous clients allowed."""
    return mosquitto_factory()


# --- the virtual AGVs -------------------------------------------------------------------


def agv(serial: str, x: float = 0.0, y: float = 0.0, *, manufacturer: str = "socm",
        map_id: str = "floor1", theta: float = 0.0, actions: list[Any] | None = None,
        speed: float | None = None, factsheet: dict[str, Any] | None = None) -> dict[str, Any]:
    """One entry of agvs.json (agvs/README.md)."""
    entry: dict[str, Any] = {"manufacturer": manufacturer, "serialNumber": serial,
                             "position": {"x": x, "y": y, "theta": theta, "mapId": map_id}}
    if actions is not None:
        entry["actions"] = actions
    if speed is not None:
        entry["speed"] = speed
    if factsheet is not None:
        entry["factsheet"] = factsheet
    return entry


class VirtualAgvs:
    """``node agvs.mjs`` in a session of its own: N virtual AGVs in one process."""

    def __init__(self, broker: Mosquitto, agvs: list[dict[str, Any]], directory: Path, *,
                 interface: str = INTERFACE, state_interval: float = 30.0,
                 visualization_interval: float = 1.0, username: str | None = None,
                 password: str | None = None):
        node = shutil.which("node")
        if node is None:
            _unavailable("node is not installed (Debian packages nodejs npm)")
        if not (AGVS_DIR / "node_modules" / "vda-5050-lib").is_dir():
            _unavailable(f"vda-5050-lib is not installed: npm ci --prefix {AGVS_DIR}")
        self.agvs = agvs
        self.names = [f"{a['manufacturer']}/{a['serialNumber']}" for a in agvs]
        self.file = directory / f"agvs-{uuid.uuid4().hex[:8]}.json"
        self.file.write_text(json.dumps(agvs, indent=2))
        self.args = [node, str(AGVS_SCRIPT), "--broker", broker.url, "--interface", interface,
                     "--agvs", str(self.file), "--state-interval", str(state_interval),
                     "--visualization-interval", str(visualization_interval)]
        if username is not None:
            self.args += ["--username", username, "--password", password or ""]
        self.proc: subprocess.Popen[str] | None = None
        self.stdout: list[str] = []
        self.stderr: list[str] = []
        self._changed = threading.Condition()
        self._readers: list[threading.Thread] = []
        self._closed = 0  # readers at the end of their stream

    def _read(self, stream: Any, lines: list[str]) -> None:
        for line in stream:
            with self._changed:
                lines.append(line.rstrip("\n"))
                self._changed.notify_all()
        with self._changed:
            self._closed += 1
            self._changed.notify_all()

    def _wait(self, condition: Callable[[], bool], timeout: float, what: str) -> None:
        """Wait until ``condition()``, or until the process has closed its output."""
        with self._changed:
            self._changed.wait_for(lambda: condition() or self._closed == len(self._readers),
                                   timeout)
            if condition():
                return
        code = None
        if self.proc is not None:
            with contextlib.suppress(subprocess.TimeoutExpired):
                code = self.proc.wait(timeout=5)
        raise AssertionError(f"virtual AGVs: {what} (exit code {code})"
                             f"\nstdout:\n" + "\n".join(self.stdout)
                             + "\nstderr:\n" + "\n".join(self.stderr))

    def start(self, timeout: float = 30.0) -> VirtualAgvs:
        """Start the process and wait for each AGV's ``online`` line: it is then
        connected, its connection ONLINE and first state published, and subscribed to
        its order and instantActions topics."""
        self.proc = subprocess.Popen(self.args, cwd=AGVS_DIR, stdout=subprocess.PIPE,
                                     stderr=subprocess.PIPE, text=True, bufsize=1,
                                     start_new_session=True)
        self._readers = [threading.Thread(target=self._read, args=(s, lines), daemon=True)
                         for s, lines in ((self.proc.stdout, self.stdout),
                                          (self.proc.stderr, self.stderr))]
        for reader in self._readers:
            reader.start()
        expected = {f"online {name}" for name in self.names}
        self._wait(lambda: expected <= set(self.stdout), timeout,
                   f"not all of {sorted(self.names)} came online in {timeout} s")
        return self

    def wait_for_stderr(self, text: str, timeout: float = 10.0) -> str:
        """The first line on the process's stderr that contains ``text``."""
        self._wait(lambda: any(text in line for line in self.stderr), timeout,
                   f"no {text!r} on stderr in {timeout} s")
        return next(line for line in self.stderr if text in line)

    @property
    def running(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def kill(self) -> None:
        """SIGKILL: no clean disconnect, so the broker publishes each AGV's last will
        (connection CONNECTIONBROKEN)."""
        self._signal(signal.SIGKILL)

    def terminate(self, timeout: float = 15.0) -> int:
        """SIGTERM: each AGV publishes connection OFFLINE and disconnects; the exit code."""
        return self._signal(signal.SIGTERM, timeout)

    def _signal(self, sig: int, timeout: float = 15.0) -> int:
        assert self.proc is not None, "not started"
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, sig)
        try:
            code = self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait(timeout=10)
            raise AssertionError(f"the virtual AGVs ignored signal {sig} for {timeout} s") from None
        for reader in self._readers:
            reader.join(timeout=10)
        return code

    def stop(self) -> None:
        if self.running:
            with contextlib.suppress(AssertionError):
                self.terminate(timeout=10)


@pytest.fixture
def start_agvs(mosquitto, tmp_path) -> Iterator[Callable[..., VirtualAgvs]]:
    """``start_agvs(agvs, broker=mosquitto, **options)``: start ``node agvs.mjs`` with
    the list of agvs.json entries (see :func:`agv` / the ``agv`` fixture) and return once
    each is online; stopped (SIGTERM) at teardown if still running. Options: interface,
    state_interval, visualization_interval (seconds), username, password."""
    started: list[VirtualAgvs] = []

    def start(agvs: list[dict[str, Any]], broker: Mosquitto | None = None,
              **options: Any) -> VirtualAgvs:
        process = VirtualAgvs(broker or mosquitto, agvs, tmp_path, **options)
        started.append(process)
        return process.start()

    yield start
    for process in started:
        process.stop()


@pytest.fixture(name="agv")
def agv_fixture() -> Callable[..., dict[str, Any]]:
    """:func:`agv`: ``agv("a1", x, y, actions=["openDoor"])`` is one agvs.json entry."""
    return agv


# --- the probe --------------------------------------------------------------------------


@dataclass(frozen=True)
class Message:
    topic: str
    payload: Any  # the JSON, or None when the payload is not JSON
    raw: bytes
    retain: bool
    qos: int
    received: float  # time.monotonic()


def _topic_matches(topic: str, wildcard: str) -> bool:
    t, w = topic.split("/"), wildcard.split("/")
    for i, level in enumerate(w):
        if level == "#":
            return True
        if i >= len(t) or (level != "+" and level != t[i]):
            return False
    return len(t) == len(w)


class Probe:
    """An MQTT client that subscribes to ``topics`` and keeps every message it receives
    (``async with Probe(broker, "uagv/v2/+/+/state") as probe``); it publishes too."""

    def __init__(self, broker: Mosquitto, *topics: str, username: str | None = None,
                 password: str | None = None, qos: int = 0):
        self.broker, self.topics, self.qos = broker, topics, qos
        self.username, self.password = username, password
        self.messages: list[Message] = []
        self._error: BaseException | None = None
        self._changed: asyncio.Condition | None = None
        self._task: asyncio.Task[None] | None = None
        self._stack = contextlib.AsyncExitStack()

    async def __aenter__(self) -> Probe:
        import aiomqtt

        self._changed = asyncio.Condition()
        self.client = aiomqtt.Client(self.broker.host, self.broker.port,
                                     identifier=f"socm-probe-{uuid.uuid4().hex[:12]}",
                                     username=self.username, password=self.password,
                                     timeout=10)
        await self._stack.enter_async_context(self.client)
        self._task = asyncio.create_task(self._collect())
        self._stack.push_async_callback(self._cancel)
        for topic in self.topics:
            await self.client.subscribe(topic, qos=self.qos)
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self._stack.aclose()

    async def _cancel(self) -> None:
        assert self._task is not None
        self._task.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await self._task

    async def _collect(self) -> None:
        assert self._changed is not None
        try:
            async for m in self.client.messages:
                raw = m.payload if isinstance(m.payload, bytes) else str(m.payload).encode()
                try:
                    payload = json.loads(raw)
                except ValueError:
                    payload = None
                async with self._changed:
                    self.messages.append(Message(m.topic.value, payload, raw, bool(m.retain),
                                                 m.qos, time.monotonic()))
                    self._changed.notify_all()
        except Exception as error:  # the broker went away: wake the waiters with it
            async with self._changed:
                self._error = error
                self._changed.notify_all()

    async def publish(self, topic: str, payload: Any, *, qos: int = 0,
                      retain: bool = False) -> None:
        """Publish ``payload``: bytes and str as they are, anything else as JSON."""
        if not isinstance(payload, bytes | str):
            payload = json.dumps(payload)
        await self.client.publish(topic, payload, qos=qos, retain=retain)

    def received(self, topic: str = "#", where: Callable[[Any], bool] | None = None,
                 since: int = 0) -> list[Message]:
        """The messages so far on topics matching the filter ``topic`` (wildcards + #)
        whose JSON payload satisfies ``where``, from index ``since`` on."""
        out = []
        for m in self.messages[since:]:
            if not _topic_matches(m.topic, topic):
                continue
            if where is not None:
                try:
                    if m.payload is None or not where(m.payload):
                        continue
                except (KeyError, IndexError, TypeError, AttributeError):
                    continue
            out.append(m)
        return out

    async def wait_for(self, topic: str = "#", where: Callable[[Any], bool] | None = None, *,
                       timeout: float = 10.0, since: int = 0) -> Message:
        """The first message (already received or still to come) on ``topic`` whose
        payload satisfies ``where``; an AssertionError naming the last messages on that
        topic if none comes within ``timeout`` seconds."""
        assert self._changed is not None, "use the probe in `async with`"

        def found() -> bool:
            return bool(self.received(topic, where, since)) or self._error is not None

        try:
            async with asyncio.timeout(timeout), self._changed:
                await self._changed.wait_for(found)
        except TimeoutError:
            pass
        hits = self.received(topic, where, since)
        if hits:
            return hits[0]
        last = [json.dumps(m.payload)[:400] if m.payload is not None else m.raw[:200]
                for m in self.received(topic, since=since)[-5:]]
        why = f"the probe's connection failed: {self._error!r}" if self._error else \
            f"none in {timeout} s"
        raise AssertionError(f"no matching message on {topic}: {why}; the last ones:\n"
                             + "\n".join(map(str, last)))

    def mark(self) -> int:
        """The index of the next message (a ``since`` for later waits)."""
        return len(self.messages)


@pytest.fixture
def mqtt_probe(mosquitto) -> Callable[..., Probe]:
    """``async with mqtt_probe("uagv/v2/+/+/state", broker=mosquitto, username=None,
    password=None) as probe``."""

    def make(*topics: str, broker: Mosquitto | None = None, **options: Any) -> Probe:
        return Probe(broker or mosquitto, *topics, **options)

    return make


@pytest.fixture
def anyio_backend() -> str:
    return "asyncio"
