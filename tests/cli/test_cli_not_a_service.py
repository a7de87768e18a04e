"""The command line against a URL that is not a socm service: an HTML page, a redirect,
JSON of another shape, an error body of another shape. Each is one line naming the URL
and what came back, exit 2, nothing on stdout."""

from __future__ import annotations

import http.server
import threading

import pytest
from cli_helpers import error_line, run

ANSWERS = {
    "an HTML page": (200, "text/html", b"<html><body>router login</body></html>", {}),
    "a redirect": (302, "text/html", b"", {"Location": "https://portal.example/login"}),
    "JSON of another shape": (200, "application/json", b'{"hello": "world"}', {}),
    "a list of something else": (200, "application/json", b'[{"id": 1}]', {}),
    "an error of another shape": (500, "application/json", b'{"detail": "boom"}', {}),
    "text that is not JSON": (200, "application/json", b"{not json", {}),
}


class Other(http.server.BaseHTTPRequestHandler):
    """A server that is not socm's: it answers every request alike."""

    answer = ANSWERS["an HTML page"]

    def _answer(self):
        status, kind, body, headers = self.answer
        self.send_response(status)
        self.send_header("Content-Type", kind)
        self.send_header("Content-Length", str(len(body)))
        for key, value in headers.items():
            self.send_header(key, value)
        self.end_headers()
        self.wfile.write(body)

    do_GET = do_POST = do_PUT = _answer

    def log_message(self, *args):
        pass


@pytest.fixture(scope="module")
def other():
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Other)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    yield f"http://127.0.0.1:{server.server_address[1]}"
    server.shutdown()


COMMANDS = {
    "task list": ["task", "list"],
    "task submit": ["task", "submit", "Door"],
    "robot report": ["robot", "report", "Robot #1", "--status", "idle"],
    "robot list": ["robot", "list"],
    "events": ["events"],
}


@pytest.mark.parametrize("answer", list(ANSWERS))
@pytest.mark.parametrize("command", list(COMMANDS))
def test_a_url_that_is_not_a_socm_service_is_one_line_and_exit_2(capsys, other, answer,
                                                                 command):
    Other.answer = ANSWERS[answer]
    code, out, err = run(capsys, *COMMANDS[command], "--url", other, "--token", "socm_x")
    assert code == 2 and out == "", (out, err)
    line = error_line(err)
    assert line.startswith(f"socm: error: --url: {other}/"), line
    assert "is a socm service at this URL?" in line
    if answer == "a redirect":
        assert "a redirect to https://portal.example/login" in line
