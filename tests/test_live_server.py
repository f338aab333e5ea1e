"""The live server: token, message checks, served files; the session parameters."""

from __future__ import annotations

import json

import pytest

from tamerbench.base.errors import UserError
from tamerbench.live import params
from tamerbench.live.server import MAX_BODY, BadMessage, LiveServer, parse_command
from tests.live_helpers import command, make_session, request, serving


@pytest.fixture
def session(tmp_path):
    return make_session(tmp_path)


def _unchanged(session) -> tuple:
    st = session.state
    return (len(session.log.presses()), st.training_enabled, st.status,
            session.started.is_set(), session.stop_requested.is_set())


def test_binds_loopback_with_a_random_token(session):
    a, b = LiveServer(session), LiveServer(session)
    try:
        assert a.server_address[0] == "127.0.0.1"
        assert a.token != b.token and len(a.token) >= 24
        assert a.url.startswith("http://127.0.0.1:") and a.url.endswith(f"?token={a.token}")
    finally:
        a.server_close()
        b.server_close()


@pytest.mark.parametrize("path", ["/", "/static/live.js", "/events", "/api"])
def test_request_without_or_with_a_wrong_token_is_refused(session, path):
    with serving(session) as server:
        method = "POST" if path == "/api" else "GET"
        body = json.dumps({"cmd": "start"}).encode() if method == "POST" else None
        before = _unchanged(session)
        status, data = request(server, method, path, body, token=False)
        assert status == 403 and "token" in data["error"]
        status, data = request(server, method, path + "?token=nope", body, token=False)
        assert status == 403
        assert _unchanged(session) == before


def test_foreign_host_header_is_refused(session):
    with serving(session) as server:
        status, data = request(server, "GET", "/", headers={"Host": "evil.example:80"})
        assert status == 403 and "Host" in data["error"]


def test_serves_only_its_own_files(session):
    with serving(session) as server:
        status, page = request(server, "GET", "/")
        assert status == 200 and "<canvas" in page and server.token in page
        assert "http://" not in page and "https://" not in page  # no network assets
        status, js = request(server, "GET", "/static/live.js")
        assert status == 200 and "EventSource" in js
        for path in ("/static/../session.py", "/static/index.html", "/static/..%2Fserver.py",
                     "/session.py", "/../../etc/passwd", "/static/"):
            status, _ = request(server, "GET", path)
            assert status == 404, path


BAD = [
    (b"not json", 400, "JSON"),
    (b"[1, 2]", 400, "JSON object"),
    (json.dumps({"cmd": "launch"}).encode(), 400, "unknown command"),
    (json.dumps({"value": 1}).encode(), 400, "unknown command"),
    (json.dumps({"cmd": "press", "value": 2}).encode(), 400, "1 or -1"),
    (json.dumps({"cmd": "press", "value": "1"}).encode(), 400, "1 or -1"),
    (json.dumps({"cmd": "press", "value": True}).encode(), 400, "1 or -1"),
    (json.dumps({"cmd": "press", "value": 1, "client_ms": "x"}).encode(), 400, "client_ms"),
    (json.dumps({"cmd": "press", "value": 1, "extra": 0}).encode(), 400, "unknown field"),
    (json.dumps({"cmd": "training", "on": 1}).encode(), 400, "true or false"),
    (json.dumps({"cmd": "press", "value": 1, "pad": "x" * (2 * MAX_BODY)}).encode(), 413,
     "at most"),
    (b"\xff\xfe", 400, "JSON"),
]


@pytest.mark.parametrize(("body", "status", "why"), BAD)
def test_malformed_messages_get_an_error_and_change_nothing(session, body, status, why):
    with serving(session) as server:
        before = _unchanged(session)
        got, data = request(server, "POST", "/api", body)
        assert got == status and why in data["error"]
        assert _unchanged(session) == before
        assert session.state.n_errors == 1 and why in session.state.errors[0]["error"]


def test_wrong_content_type_is_refused(session):
    with serving(session) as server:
        before = _unchanged(session)
        got, data = request(server, "POST", "/api", b'{"cmd": "start"}',
                            headers={"Content-Type": "text/plain"})
        assert got == 400 and "Content-Type" in data["error"]
        assert _unchanged(session) == before


def test_valid_commands_change_the_session(session):
    with serving(session) as server:
        assert command(server, {"cmd": "training", "on": False}) == (200, {"ok": True})
        assert session.state.training_enabled is False
        status, data = command(server, {"cmd": "press", "value": -1, "client_ms": 12.5})
        assert status == 200 and data["press"]["value"] == -1
        assert data["press"]["time"] is None  # not running yet: no simulated time
        assert [p.value for p in session.log.presses()] == [-1]
        assert command(server, {"cmd": "start"})[0] == 200 and session.started.is_set()


def test_parse_command_accepts_the_documented_commands():
    assert parse_command(b'{"cmd": "press", "value": 1, "client_ms": 3}')["value"] == 1
    assert parse_command(b'{"cmd": "stop"}') == {"cmd": "stop"}
    with pytest.raises(BadMessage):
        parse_command(b'{"cmd": "stop", "now": true}')


# --------------------------------------------------------------------------- parameters


def test_session_text_validates_like_a_study(tmp_path):
    with pytest.raises(UserError, match=r"sarsa\.alpha.*out of range"):
        make_session(tmp_path, ["sarsa.alpha=-1"])
    with pytest.raises(UserError, match=r"unknown key"):
        make_session(tmp_path, ["sarsa.alpah=0.1"])
    with pytest.raises(UserError, match="no Ĥ"):
        make_session(tmp_path, ["technique=sarsa"])
    with pytest.raises(UserError, match="trainer of a live session is the person"):
        make_session(tmp_path, ["trainer.preset=typical"])
    with pytest.raises(UserError, match="expected key=value"):
        params.parse_sets(["technique"])
    assert list(tmp_path.iterdir()) == []  # a refused session leaves no folder


def test_session_parameters_from_a_study_file(tmp_path):
    study = tmp_path / "s.toml"
    study.write_text('[study]\nname = "mine"\nseed = 4\nruns = 3\nepisodes = 9\n'
                     '[defaults]\ntechnique = "control_sharing"\ncs = 2.0\n'
                     'mode = "simultaneous"\ntrain_episodes = 4\n'
                     '[defaults.trainer]\npreset = "typical"\n'
                     '[grid]\ncs = [1.0, 2.0]\n')
    header, defaults = params.session_parameters(study, ["cs=1.5", "study.episodes=5"])
    assert header["name"] == "mine" and header["seed"] == 4 and header["episodes"] == 5
    assert defaults == {"technique": "control_sharing", "cs": 1.5, "mode": "simultaneous",
                        "train_episodes": 4}
    assert header["_dropped"] == ["trainer.preset"]
    text = params.study_text(header, defaults)
    assert 'preset = "replay"' in text and f'log = "{params.LOG_NAME}"' in text


def test_completed_text_cuts_the_training_window(tmp_path):
    header, defaults = params.session_parameters(None, ["study.episodes=10",
                                                        "train_start=3", "train_episodes=5"])
    session = make_session(tmp_path, ["study.episodes=10", "train_start=3",
                                      "train_episodes=5"])
    spec = session.spec
    # the window (episodes 3-7) is kept, cut at the last completed episode
    for done, window in ((2, (3, 0)), (4, (3, 2)), (7, (3, 5)), (9, (3, 5))):
        text = params.completed_text(header, defaults, spec, done)
        s = params.parse_study(text, session.folder).specs[0]
        assert (s.episodes, s.train_start, s.train_episodes) == (done, *window)
