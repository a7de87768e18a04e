"""Helpers of the service tests: a paper model file, a store on a clock the test moves,
an app and its tokens, and a real ``socm serve`` in a subprocess."""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx

PAPER_ROBOTS = ("Robot #1", "Robot #2", "Robot #3")


class Clock:
    """A clock for a store: ``now`` moves only when a test says."""

    def __init__(self, start: float = 1_800_000_000.0):
        self.now = start

    def __call__(self) -> float:
        return self.now

    def advance(self, seconds: float) -> None:
        self.now += seconds


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Server:
    """``socm serve`` in a subprocess of its own session (so a kill takes it whole)."""

    def __init__(self, model: Path, db: str, cwd: Path, *args: str):
        self.model, self.db, self.cwd, self.args = model, db, cwd, args
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.proc: subprocess.Popen | None = None
        self.token: str | None = None

    def start(self, timeout: float = 60.0) -> Server:
        env = {**os.environ, "PYTHONUNBUFFERED": "1"}
        self.log = open(self.cwd / f"serve-{self.port}.log", "ab")  # noqa: SIM115 (kept open)
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "socm", "serve", str(self.model), "--db", self.db,
             "--port", str(self.port), *self.args],
            cwd=self.cwd, stdout=subprocess.PIPE, stderr=self.log, env=env,
            start_new_session=True)
        lines = []
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            line = self.proc.stdout.readline().decode()
            if not line:
                raise RuntimeError(f"socm serve exited: {''.join(lines)}"
                                   f"{(self.cwd / f'serve-{self.port}.log').read_text()}")
            lines.append(line)
            if line.startswith("socm_"):
                self.token = line.strip()
            if line.startswith("socm: serving"):
                break
        while time.monotonic() < deadline:
            try:
                if httpx.get(f"{self.url}/health", timeout=1).status_code == 200:
                    return self
            except httpx.TransportError:
                time.sleep(0.05)
        raise RuntimeError("socm serve did not answer /health")

    def kill(self, sig: int = signal.SIGKILL) -> None:
        if self.proc is not None and self.proc.poll() is None:
            os.killpg(self.proc.pid, sig)
            self.proc.wait(timeout=30)
        if self.proc is not None:
            self.proc.stdout.close()
            self.log.close()
        self.proc = None


def _pg_bin() -> Path | None:
    found = sorted(Path("/usr/lib/postgresql").glob("*/bin/pg_ctl"))
    if found:
        return found[-1].parent
    which = shutil.which("pg_ctl")
    return Path(which).parent if which else None


class Postgres:
    """A throw-away PostgreSQL cluster from the distribution's binaries (as the
    ``postgres`` user when we are root: initdb refuses root)."""

    def __init__(self):
        self.bin = _pg_bin()
        self.dir: Path | None = None

    def _run(self, *args: str) -> None:
        prefix = []
        if os.geteuid() == 0:
            prefix = ["setpriv", "--reuid=postgres", "--regid=postgres", "--init-groups", "--"]
        subprocess.run([*prefix, *args], check=True, capture_output=True, timeout=120)

    def start(self) -> str:
        self.dir = Path(tempfile.mkdtemp(prefix="socm-pg-"))
        if os.geteuid() == 0:
            shutil.chown(self.dir, "postgres", "postgres")
        data = self.dir / "data"
        self.port = free_port()
        self._run(str(self.bin / "initdb"), "-D", str(data), "-U", "socm", "--auth=trust",
                  "-E", "UTF8", "--no-sync")
        self._run(str(self.bin / "pg_ctl"), "-D", str(data), "-w", "-l",
                  str(self.dir / "log"), "-o", f"-p {self.port} -k {self.dir} "
                  "-c listen_addresses=127.0.0.1 -c max_connections=200", "start")
        return self.database("fleet")

    def database(self, name: str) -> str:
        """Create the database ``name`` (empty) and return its URL."""
        import psycopg

        with psycopg.connect(f"host=127.0.0.1 port={self.port} user=socm dbname=postgres",
                             autocommit=True) as conn:
            conn.execute(f'CREATE DATABASE "{name}"')
        return self.url(name)

    def url(self, db: str) -> str:
        return f"postgresql+psycopg://socm@127.0.0.1:{self.port}/{db}"

    def stop(self) -> None:
        if self.dir is not None:
            try:
                self._run(str(self.bin / "pg_ctl"), "-D", str(self.dir / "data"), "-m",
                          "immediate", "stop")
            finally:
                shutil.rmtree(self.dir, ignore_errors=True)
                self.dir = None


def check_no_double_dispatch(events: list[dict]) -> dict[str, str]:
    """Replay ``events`` and assert that no robot ever holds two open tasks and no open
    task is dispatched twice; returns each open task's status."""
    status: dict[str, str] = {}
    holder: dict[str, str] = {}  # robot -> open task
    crew: dict[str, list[str]] = {}
    seqs = [e["seq"] for e in events]
    assert seqs == sorted(set(seqs)), "seq must increase strictly"
    for e in events:
        kind, task = e["type"], e["task"]
        if kind == "task_submitted":
            status[task] = "queued"
        elif kind == "task_dispatched":
            assert status[task] == "queued", f"{task} dispatched while {status[task]}"
            for robot in e["data"]["robots"]:
                assert robot not in holder, f"{robot} holds {holder.get(robot)} and {task}"
                holder[robot] = task
            crew[task] = list(e["data"]["robots"])
            status[task] = "dispatched"
        elif kind == "task_started":
            status[task] = "underway"
        elif kind in ("task_requeued", "task_completed", "task_failed", "task_canceled"):
            for robot in crew.pop(task, []):
                assert holder.pop(robot) == task
            status[task] = "queued" if kind == "task_requeued" else kind[5:]
    return status


def until(what: str, check, timeout: float = 30.0, seen=None):
    """``check()``'s first true value, polled every 50 ms; an AssertionError naming
    ``what`` (and ``seen()``, what there was instead) after ``timeout`` seconds."""
    deadline = time.monotonic() + timeout
    while True:
        found = check()
        if found:
            return found
        if time.monotonic() > deadline:
            extra = "" if seen is None else f"\n{seen()}"
            raise AssertionError(f"{what}: not within {timeout} s{extra}")
        time.sleep(0.05)
