"""The local HTTP server of a live session (standard library only).

Routes (every request must carry the session's token as ``?token=...``; without it, or
with a wrong one, the answer is 403 and nothing else happens):

- ``GET /``: the page; ``GET /static/<name>``: one of the page's own files (:data:`STATIC`);
  nothing else on disk is reachable;
- ``GET /events``: the session's messages as server-sent events (``data: <json>``);
- ``POST /api``: one command as a JSON object, ``Content-Type: application/json``, at most
  :data:`MAX_BODY` bytes: ``{"cmd": "press", "value": 1 | -1, "client_ms": <number>}``,
  ``{"cmd": "training", "on": true | false}``, ``{"cmd": "start"}``, ``{"cmd": "stop"}``.
  A press is refused (not recorded) with 409 once the session is being saved and with
  429 beyond ``MAX_PRESSES_PER_STEP`` presses in one step.
  A malformed or oversized message, an unknown command or a bad field is answered 400
  (413 when too large) with ``{"error": "..."}``, noted in the session (``session.json``,
  the page's error line, stderr) and changes nothing.

The server binds 127.0.0.1 unless told otherwise; requests whose ``Host`` is not the
address served are refused too (no DNS rebinding from another site).
"""

from __future__ import annotations

import hmac
import json
import math
import secrets
import sys
import threading
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Any
from urllib.parse import parse_qs, urlsplit

from tamerbench.live.session import Refused, Session

PAGE_DIR = Path(__file__).with_name("page")
STATIC = {"live.js": "text/javascript; charset=utf-8", "live.css": "text/css; charset=utf-8"}
"""The page's files besides ``index.html``, with their content types."""
MAX_BODY = 1024
"""Largest accepted command body (bytes)."""
COMMANDS = ("press", "training", "start", "stop")
HEARTBEAT = 10.0
"""Seconds between keep-alive comments on an idle event stream."""


class BadMessage(Exception):
    """A command the server refuses; the message says why."""

    def __init__(self, why: str, status: HTTPStatus = HTTPStatus.BAD_REQUEST) -> None:
        super().__init__(why)
        self.status = status


def parse_command(body: bytes) -> dict[str, Any]:
    """Check one command body; returns it as a dict or raises :class:`BadMessage`."""
    try:
        msg = json.loads(body.decode("utf-8"))
    except (UnicodeDecodeError, ValueError):
        raise BadMessage("not a JSON object: the body must be JSON text") from None
    if not isinstance(msg, dict):
        raise BadMessage(f"expected a JSON object, got {type(msg).__name__}")
    cmd = msg.get("cmd")
    if cmd not in COMMANDS:
        raise BadMessage(f"unknown command {cmd!r}; allowed: {', '.join(COMMANDS)}")
    allowed = {"press": {"cmd", "value", "client_ms"}, "training": {"cmd", "on"}}
    extra = set(msg) - allowed.get(cmd, {"cmd"})
    if extra:
        raise BadMessage(f"{cmd}: unknown field(s) {', '.join(sorted(extra))}")
    if cmd == "press":
        value = msg.get("value")
        if type(value) is not int or value not in (1, -1):
            raise BadMessage(f"press: value must be 1 or -1, got {value!r}")
        ms = msg.get("client_ms", float("nan"))
        if isinstance(ms, bool) or not isinstance(ms, int | float) or math.isinf(ms):
            raise BadMessage(f"press: client_ms must be a finite number, got {ms!r}")
    if cmd == "training" and not isinstance(msg.get("on"), bool):
        raise BadMessage(f"training: on must be true or false, got {msg.get('on')!r}")
    return msg


class LiveServer(ThreadingHTTPServer):
    """A threading HTTP server bound to one session and its token."""

    daemon_threads = True

    def __init__(self, session: Session, host: str = "127.0.0.1", port: int = 0,
                 token: str | None = None) -> None:
        """Bind ``host:port`` (port 0: any free port) for ``session``."""
        self.session = session
        self.token = token or secrets.token_urlsafe(24)
        super().__init__((host, port), Handler)
        self.hosts = _allowed_hosts(host, self.server_address[1])

    @property
    def url(self) -> str:
        """The page's address, with the token."""
        host, port = self.server_address[:2]
        shown = f"[{host}]" if ":" in str(host) else host
        return f"http://{shown}:{port}/?token={self.token}"

    def serve_in_thread(self) -> threading.Thread:
        """Serve until :meth:`shutdown` in a daemon thread."""
        t = threading.Thread(target=self.serve_forever, name="tamerbench-live-http",
                             daemon=True)
        t.start()
        return t


def _allowed_hosts(host: str, port: int) -> set[str] | None:
    """``Host`` header values accepted for a loopback server (``None``: any, when exposed)."""
    if host in ("127.0.0.1", "localhost", "::1"):
        return {f"127.0.0.1:{port}", f"localhost:{port}", f"[::1]:{port}"}
    return None


class Handler(BaseHTTPRequestHandler):
    """Routes of :mod:`tamerbench.live.server` (module docstring)."""

    server: LiveServer
    protocol_version = "HTTP/1.1"

    def log_message(self, format: str, *args: Any) -> None:  # noqa: A002 - base signature
        """Quiet: the session records what matters."""

    # --- checks -------------------------------------------------------------------------------

    def _authorised(self) -> bool:
        """Whether the request carries the token (and a served ``Host``); else answer 403."""
        hosts = self.server.hosts
        if hosts is not None and self.headers.get("Host", "") not in hosts:
            self._send_json(HTTPStatus.FORBIDDEN, {"error": "unexpected Host header"})
            return False
        given = parse_qs(urlsplit(self.path).query).get("token", [""])[0]
        if not hmac.compare_digest(given.encode(), self.server.token.encode()):
            self._send_json(HTTPStatus.FORBIDDEN, {"error": "missing or wrong token"})
            return False
        return True

    def _send(self, status: HTTPStatus, body: bytes, ctype: str, close: bool = False) -> None:
        self.send_response(status)
        self.send_header("Content-Type", ctype)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", "no-store")
        self.send_header("X-Content-Type-Options", "nosniff")
        self.send_header("Content-Security-Policy",
                         "default-src 'self'; connect-src 'self'; img-src 'self' data:")
        if close:
            self.send_header("Connection", "close")
            self.close_connection = True
        self.end_headers()
        self.wfile.write(body)

    def _send_json(self, status: HTTPStatus, data: dict[str, Any], close: bool = False) -> None:
        self._send(status, json.dumps(data).encode(), "application/json", close)

    # --- GET --------------------------------------------------------------------------------

    def do_GET(self) -> None:  # noqa: N802 - http.server's name
        """The page, its files, or the event stream."""
        if not self._authorised():
            return
        route = urlsplit(self.path).path
        if route == "/":
            page = (PAGE_DIR / "index.html").read_text(encoding="utf-8")
            return self._send(HTTPStatus.OK, page.replace("{{TOKEN}}", self.server.token)
                              .encode(), "text/html; charset=utf-8")
        if route.startswith("/static/") and route[8:] in STATIC:
            name = route[8:]
            return self._send(HTTPStatus.OK, (PAGE_DIR / name).read_bytes(), STATIC[name])
        if route == "/events":
            return self._events()
        self._send_json(HTTPStatus.NOT_FOUND, {"error": f"no such page {route!r}"})

    def _events(self) -> None:
        session = self.server.session
        q = session.out.listen()
        self.send_response(HTTPStatus.OK)
        self.send_header("Content-Type", "text/event-stream")
        self.send_header("Cache-Control", "no-store")
        self.send_header("Connection", "close")
        self.end_headers()
        self.close_connection = True
        try:
            self._write_event(session.snapshot())
            while True:
                try:
                    msg = q.get(timeout=HEARTBEAT)
                except Exception:  # queue.Empty: keep the connection alive
                    self.wfile.write(b": keep-alive\n\n")
                    self.wfile.flush()
                    continue
                if msg is None:
                    self._write_event({"type": "end"})
                    return
                self._write_event(msg)
        except (BrokenPipeError, ConnectionResetError):
            return
        finally:
            session.out.forget(q)

    def _write_event(self, msg: dict[str, Any]) -> None:
        self.wfile.write(b"data: " + json.dumps(msg).encode() + b"\n\n")
        self.wfile.flush()

    # --- POST -------------------------------------------------------------------------------

    def do_POST(self) -> None:  # noqa: N802 - http.server's name
        """One command."""
        if not self._authorised():
            return
        if urlsplit(self.path).path != "/api":
            return self._send_json(HTTPStatus.NOT_FOUND, {"error": "POST only to /api"},
                                   close=True)
        try:
            msg = parse_command(self._body())
        except BadMessage as exc:
            return self._reject(exc)
        try:
            reply = self._apply(msg)
        except Refused as exc:
            return self._reject(BadMessage(str(exc), HTTPStatus(exc.status)))
        self._send_json(HTTPStatus.OK, reply)

    def _body(self) -> bytes:
        ctype = self.headers.get("Content-Type", "").split(";")[0].strip().lower()
        if ctype != "application/json":
            raise BadMessage(f"Content-Type must be application/json, got {ctype or 'none'!r}")
        try:
            n = int(self.headers.get("Content-Length", ""))
        except ValueError:
            raise BadMessage("a Content-Length header is required") from None
        if n < 0 or n > MAX_BODY:
            raise BadMessage(f"message of {n} bytes; at most {MAX_BODY} are accepted",
                             HTTPStatus.REQUEST_ENTITY_TOO_LARGE)
        return self.rfile.read(n)

    def _reject(self, exc: BadMessage) -> None:
        """Answer with the reason, note it in the session; the body may be unread: close."""
        why = str(exc)
        self.server.session.error(why, {"status": int(exc.status)})
        print(f"tamerbench live: rejected message: {why}", file=sys.stderr)
        self._send_json(exc.status, {"error": why}, close=True)

    def _apply(self, msg: dict[str, Any]) -> dict[str, Any]:
        session, cmd = self.server.session, msg["cmd"]
        if cmd == "press":
            p = session.press(msg["value"], float(msg.get("client_ms", float("nan"))))
            return {"ok": True, "press": {k: (None if isinstance(v, float) and math.isnan(v)
                                              else v) for k, v in p._asdict().items()}}
        if cmd == "training":
            session.set_training(msg["on"])
        elif cmd == "start":
            session.start()
        else:
            session.stop()
        return {"ok": True}
