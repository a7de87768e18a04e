"""The event streams' bounds and the service's stop: a WebSocket that presents no token is
closed after a deadline, sockets waiting for one and open streams (per token, in all)
are capped with 429 / close 4429 while ``/health`` answers, and SIGTERM with open
followers ends the process within 2 s, with no traceback and SQLite checkpointed."""

from __future__ import annotations

import asyncio
import os
import signal
import time

import httpx
import pytest
from fastapi.testclient import TestClient
from service_helpers import Server
from starlette.websockets import WebSocketDisconnect

from socm.service import FleetStore, create_app
from socm.service.streams import StreamLimits

websockets = pytest.importorskip("websockets")


# -- in process ----------------------------------------------------------------------------
class App:
    """An app with small stream bounds, and a token per role."""

    def __init__(self, db: str, model_file, limits: StreamLimits):
        self.store = FleetStore(db)
        self.tokens = {"admin": self.store.open(model_file.read_bytes(), "paper.npz")}
        for role in ("viewer", "operator"):
            self.tokens[role] = self.store.create_token(role)
        self.app = create_app(self.store, sweep_every=3600, stream_limits=limits)
        self.http = TestClient(self.app)
        self.http.__enter__()

    def auth(self, who: str) -> dict:
        return {"Authorization": f"Bearer {self.tokens[who]}"}

    def close(self) -> None:
        self.http.__exit__(None, None, None)
        self.store.close()


@pytest.fixture
def small(tmp_path, paper_file):
    app = App(f"sqlite:///{tmp_path / 'fleet.db'}", paper_file,
              StreamLimits(auth_timeout=0.3, max_unauthenticated=2, max_per_token=2,
                           max_streams=3))
    yield app
    app.close()


def closed_with(ws) -> tuple[dict, int]:
    """The error message a socket is sent, and the code it is then closed with."""
    body = ws.receive_json()
    with pytest.raises(WebSocketDisconnect) as info:
        ws.receive_json()
    return body, info.value.code


def test_a_websocket_that_presents_no_token_in_time_is_closed(small):
    started = time.monotonic()
    with small.http.websocket_connect("/events") as ws:
        body, code = closed_with(ws)
    assert time.monotonic() - started < 2
    assert (code, body["code"], body["loc"]) == (4408, "unauthorized", ["token"])
    assert "no token within 0.3 s" in body["message"]
    assert small.app.state.streams.unauthenticated == 0


def test_sockets_waiting_for_a_token_are_capped_and_a_header_token_is_not(small):
    with small.http.websocket_connect("/events") as one, \
            small.http.websocket_connect("/events") as two:
        time.sleep(0.05)  # (both wait for their token now)
        with small.http.websocket_connect("/events") as third:
            body, code = closed_with(third)
        assert (code, body["code"]) == (4429, "too_many_requests")
        assert set(body) == {"code", "loc", "message"}
        # a socket with its token in the header waits for nothing: it is not refused
        with small.http.websocket_connect("/events", headers=small.auth("viewer")) as ws:
            assert ws.receive_json()["seq"] == 1
        assert small.http.get("/health").json() == {"status": "ok"}
        for ws in (one, two):  # then the deadline closes them
            assert closed_with(ws)[1] == 4408
    with small.http.websocket_connect("/events") as ws:  # room again
        ws.send_json({"token": small.tokens["viewer"]})
        assert ws.receive_json()["seq"] == 1


def test_open_streams_are_capped_per_token_and_in_all_sse_and_websocket_alike(small):
    def follow(who: str):
        return small.http.websocket_connect("/events", headers=small.auth(who))

    def sse(who: str) -> dict:
        return {**small.auth(who), "Accept": "text/event-stream"}

    with follow("admin") as a1, follow("admin") as a2:
        for ws in (a1, a2):
            assert ws.receive_json()["seq"] == 1
        with follow("admin") as a3:  # a third of one token
            body, code = closed_with(a3)
        assert (code, body["code"], body["loc"]) == (4429, "too_many_requests",
                                                     ["authorization"])
        r = small.http.get("/events?follow=false", headers=sse("admin"))
        assert r.status_code == 429 and r.json()["code"] == "too_many_requests"
        assert set(r.json()) == {"code", "loc", "message"}
        with follow("viewer") as v1:  # another token: room, up to the bound in all
            assert v1.receive_json()["seq"] == 1
            r = small.http.get("/events?follow=false", headers=sse("operator"))
            assert r.status_code == 429 and r.json()["loc"] == ["events"]
            # (a JSON page is no stream: it takes no place)
            assert small.http.get("/events", headers=small.auth("operator")).status_code == 200
            with small.http.websocket_connect("/events") as late:  # by message, too
                late.send_json({"token": small.tokens["operator"]})
                assert closed_with(late) == (r.json(), 4429)
        # one left: its place is free at once (the socket is read, not only written)
        r = small.http.get("/events?follow=false", headers=sse("operator"))
        assert r.status_code == 200 and "event: model_changed" in r.text
    streams = small.app.state.streams
    assert (streams.open, streams.unauthenticated) == (0, 0)
    # an SSE stream that ended (follow=false) holds no place either
    for _ in range(5):
        assert small.http.get("/events?follow=false",
                              headers=sse("admin")).status_code == 200


def test_a_stopping_service_closes_its_sockets_going_away(small):
    with small.http.websocket_connect("/events", headers=small.auth("viewer")) as ws, \
            small.http.websocket_connect("/events") as waiting:
        assert ws.receive_json()["seq"] == 1
        time.sleep(0.05)  # (the second waits for its token)
        small.http.portal.call(_set, small.app.state.stopping)
        with pytest.raises(WebSocketDisconnect) as info:
            waiting.receive_json()
        assert info.value.code == 1001
        while True:  # the events sent before, then the close
            try:
                ws.receive_json()
            except WebSocketDisconnect as exc:
                assert exc.code == 1001
                break


async def _set(event: asyncio.Event) -> None:
    event.set()


# -- a real socm serve ---------------------------------------------------------------------
def ws_url(server: Server) -> str:
    return server.url.replace("http://", "ws://") + "/events"


async def refusal(ws) -> tuple[dict, int]:
    """What a socket is sent before the service closes it, and the close code."""
    import json

    body = json.loads(await asyncio.wait_for(ws.recv(), 5))
    with pytest.raises(websockets.ConnectionClosed) as info:
        await asyncio.wait_for(ws.recv(), 5)
    return body, info.value.rcvd.code


@pytest.mark.slow
def test_many_sockets_that_never_authenticate_leave_the_service_answering(
        paper_file, tmp_path, monkeypatch):
    monkeypatch.setenv("SOCM_STREAM_AUTH_TIMEOUT", "1.5")
    monkeypatch.setenv("SOCM_MAX_UNAUTHENTICATED_SOCKETS", "20")
    server = Server(paper_file, f"sqlite:///{tmp_path / 'fleet.db'}", tmp_path).start()

    async def run() -> None:
        waiting = [await websockets.connect(ws_url(server)) for _ in range(20)]
        await asyncio.sleep(0.1)
        started = time.monotonic()
        refused = [await websockets.connect(ws_url(server)) for _ in range(200)]
        for ws in refused:  # past the bound: closed at once, their descriptors freed
            body, code = await refusal(ws)
            assert (code, body["code"]) == (4429, "too_many_requests")
        async with httpx.AsyncClient(base_url=server.url) as http:
            assert (await http.get("/health", timeout=2)).json() == {"status": "ok"}
        for ws in waiting:  # and those that wait are closed at the deadline
            body, code = await refusal(ws)
            assert (code, body["code"]) == (4408, "unauthorized")
        assert time.monotonic() - started < 5
        async with websockets.connect(ws_url(server)) as ws:  # room again
            await ws.send(f'{{"token": "{server.token}"}}')
            assert '"seq":1' in await asyncio.wait_for(ws.recv(), 5)

    try:
        asyncio.run(run())
    finally:
        server.kill(signal.SIGTERM)


@pytest.mark.slow
def test_sse_streams_are_capped_and_a_closed_one_frees_its_place(paper_file, tmp_path,
                                                                 monkeypatch):
    monkeypatch.setenv("SOCM_MAX_STREAMS_PER_TOKEN", "2")
    monkeypatch.setenv("SOCM_MAX_STREAMS", "3")
    db = f"sqlite:///{tmp_path / 'fleet.db'}"
    server = Server(paper_file, db, tmp_path).start()
    store = FleetStore(db)
    viewer = store.create_token("viewer")
    store.close()

    async def run() -> None:
        async with httpx.AsyncClient(base_url=server.url, timeout=5) as http:
            reading = []  # (a line iterator let go closes its stream)

            async def follow(token: str) -> httpx.Response:
                r = await http.send(http.build_request(
                    "GET", "/events", headers={"Authorization": f"Bearer {token}",
                                               "Accept": "text/event-stream"}),
                    stream=True)
                if r.status_code == 200:
                    reading.append(r.aiter_lines())
                    assert (await anext(reading[-1])).startswith("id: 1")
                return r

            held = [await follow(server.token), await follow(server.token)]
            third = await follow(server.token)
            assert third.status_code == 429
            assert (await third.aread()) and third.json()["code"] == "too_many_requests"
            held.append(await follow(viewer))
            assert held[-1].status_code == 200
            late = await follow(viewer)  # the viewer's second: past the bound in all
            assert late.status_code == 429 and (await late.aread()) \
                and late.json()["loc"] == ["events"]
            async with websockets.connect(ws_url(server), additional_headers={
                    "Authorization": f"Bearer {viewer}"}) as ws:
                assert (await refusal(ws))[1] == 4429
            await held.pop(0).aclose()  # a client leaves: its place frees
            deadline = time.monotonic() + 2
            while (again := await follow(server.token)).status_code == 429:
                await again.aread()
                assert time.monotonic() < deadline
                await asyncio.sleep(0.05)
            held.append(again)
            assert (await http.get("/health")).json() == {"status": "ok"}
            for r in held:
                await r.aclose()

    try:
        asyncio.run(run())
    finally:
        server.kill(signal.SIGTERM)


@pytest.mark.slow
@pytest.mark.parametrize("workers", [1, 2])
def test_sigterm_with_open_followers_stops_at_once_cleanly_and_checkpointed(
        paper_file, tmp_path, workers):
    server = Server(paper_file, f"sqlite:///{tmp_path / 'fleet.db'}", tmp_path,
                    "--workers", str(workers)).start()
    log = tmp_path / f"serve-{server.port}.log"
    deadline = time.monotonic() + 60  # every worker up (the first answers /health alone)
    while log.read_text().count("Application startup complete") < workers:
        assert time.monotonic() < deadline, log.read_text()
        time.sleep(0.05)

    async def run() -> None:
        ws = await websockets.connect(ws_url(server), additional_headers={
            "Authorization": f"Bearer {server.token}"})
        assert '"seq":1' in await asyncio.wait_for(ws.recv(), 5)
        async with httpx.AsyncClient(base_url=server.url, timeout=10) as http:
            sse = await http.send(http.build_request(
                "GET", "/events", headers={"Authorization": f"Bearer {server.token}",
                                           "Accept": "text/event-stream"}),
                stream=True)
            lines = sse.aiter_lines()
            assert (await anext(lines)).startswith("id: 1")
            started = time.monotonic()
            os.killpg(server.proc.pid, signal.SIGTERM)  # as the service manager would
            while server.proc.poll() is None and time.monotonic() - started < 10:
                await asyncio.sleep(0.01)
            assert time.monotonic() - started < 2, log.read_text()
            assert server.proc.returncode in (0, 128 + signal.SIGTERM)
            async for _ in lines:  # the stream ended (the rest of what was sent, then EOF)
                pass
        with pytest.raises(websockets.ConnectionClosed) as info:
            while True:
                await asyncio.wait_for(ws.recv(), 5)
        assert info.value.rcvd is not None and info.value.rcvd.code in (1001, 1012)

    try:
        asyncio.run(run())
    finally:
        server.kill()
    text = log.read_text()
    assert "Traceback" not in text and "ERROR" not in text, text
    assert sorted(p.name for p in tmp_path.glob("fleet.db*")) == ["fleet.db"]
