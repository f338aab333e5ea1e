"""Helpers of the live-session tests: a session and its server in this process, HTTP calls."""

from __future__ import annotations

import http.client
import json
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

from tamerbench.live.params import session_parameters
from tamerbench.live.server import LiveServer
from tamerbench.live.session import Config, Session

#: A small, quick session: mountain car, simultaneous action biasing, 3 episodes capped at
#: 60 steps, training in episodes 1-2.
SMALL = ["study.episodes=3", "max_steps=60", "train_episodes=2", "study.seed=7"]


def make_session(tmp: Path, sets: list[str] | None = None, wall: float = 0.01) -> Session:
    header, defaults = session_parameters(None, SMALL + (sets or []))
    return Session(Config(header, defaults, tmp, wall))


@contextmanager
def serving(session: Session, launch: bool = False) -> Iterator[LiveServer]:
    server = LiveServer(session)
    server.serve_in_thread()
    if launch:
        session.launch()
    try:
        yield server
    finally:
        if launch:
            session.stop("test over")
            session.join(120)
        server.shutdown()
        server.server_close()


def request(server: LiveServer, method: str, path: str, body: bytes | None = None,
            headers: dict[str, str] | None = None, token: bool = True
            ) -> tuple[int, dict[str, Any] | str]:
    """One HTTP request; returns (status, JSON body or text)."""
    host, port = server.server_address[:2]
    conn = http.client.HTTPConnection(host, port, timeout=10)
    sep = "&" if "?" in path else "?"
    url = f"{path}{sep}token={server.token}" if token else path
    hdrs = {"Content-Type": "application/json"} if body is not None else {}
    hdrs.update(headers or {})
    conn.request(method, url, body=body, headers=hdrs)
    res = conn.getresponse()
    data = res.read().decode("utf-8", "replace")
    conn.close()
    try:
        return res.status, json.loads(data)
    except ValueError:
        return res.status, data


def command(server: LiveServer, msg: Any, **kw: Any) -> tuple[int, Any]:
    return request(server, "POST", "/api", json.dumps(msg).encode(), **kw)


def page_url(server: LiveServer) -> str:
    parts = urlsplit(server.url)
    return f"http://{parts.netloc}/?{parts.query}"
