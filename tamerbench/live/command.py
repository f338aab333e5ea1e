"""``tamerbench live``: start a session and its server, print (and maybe open) the page."""

from __future__ import annotations

import os
import sys
import webbrowser
from pathlib import Path
from typing import Any

from tamerbench.base.errors import UserError
from tamerbench.live.params import session_parameters
from tamerbench.live.server import LiveServer
from tamerbench.live.session import Config, Session, run_until_stopped

LOOPBACK = ("127.0.0.1", "localhost", "::1")


def can_open_browser() -> bool:
    """Whether to open the page: never under CI or without a display (Linux)."""
    if os.environ.get("CI") or os.environ.get("TAMERBENCH_NO_BROWSER"):
        return False
    if sys.platform.startswith("linux"):
        return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    return True


def cli_live(args: Any) -> int:
    """Run one live session until the page's stop button, Ctrl-C or the last episode."""
    if args.step_seconds is not None and not args.step_seconds > 0:
        raise UserError(f"--step-seconds must be positive, got {args.step_seconds}")
    if not 0 <= args.port <= 65535:
        raise UserError(f"--port must be in 0..65535, got {args.port}")
    header, defaults = session_parameters(args.study, args.set or [])
    session = Session(Config(header, defaults, Path(args.out), args.step_seconds))
    try:
        server = LiveServer(session, args.host, args.port)
    except OSError as exc:
        raise UserError(f"cannot listen on {args.host}:{args.port}: {exc}") from None
    server.serve_in_thread()
    if args.host not in LOOPBACK:
        print(f"tamerbench live: warning: listening on {args.host}, reachable from other "
              "machines; anyone with the URL can train", file=sys.stderr)
    for key in header.get("_dropped", []):
        print(f"tamerbench live: note: ignoring {key} of the study file (the trainer is you)",
              file=sys.stderr)

    def ready() -> None:
        print(f"session {session.name}: open {server.url}", flush=True)
        print(f"  (saving to {session.folder}; end with the page's button or Ctrl-C)", flush=True)
        if not args.no_browser and can_open_browser():
            webbrowser.open(server.url)

    try:
        run_until_stopped(session, ready)
    finally:
        server.shutdown()
        server.server_close()
    print(f"saved {session.folder} ({session.ended_by}); report: tamerbench report "
          f"{session.folder}; replay: tamerbench run {session.folder / 'study.toml'}")
    return 0
