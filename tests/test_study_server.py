"""The questionnaire server over real HTTP (``affectmotion study serve`` in a subprocess, real
SQLite file): bad input refused with nothing stored, no path outside the study served, admin
endpoints behind a token, and 50 concurrent participants with no rating lost or duplicated."""

from __future__ import annotations

import http.client
import json
import threading
from pathlib import Path

import pytest

from test_study_helpers import (
    ADMIN_TOKEN,
    ServerProcess,
    count_ratings,
    db_rows,
    make_study,
    ratings_of,
    request,
)

STATIC = Path(__file__).parents[1] / "src" / "affectmotion" / "apps" / "study" / "static"


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    root = tmp_path_factory.mktemp("study")
    manifest = make_study(root)
    srv = ServerProcess(root, root / "ratings.sqlite")
    srv.manifest = manifest
    srv.root = root
    yield srv
    srv.stop()
    assert srv.proc.returncode == 0, "".join(srv.output)


def raw_get(srv: ServerProcess, path: str) -> tuple[int, bytes]:
    conn = http.client.HTTPConnection(srv.host, srv.port, timeout=10)
    try:
        conn.putrequest("GET", path, skip_host=False, skip_accept_encoding=True)
        conn.endheaders()
        resp = conn.getresponse()
        return resp.status, resp.read()
    finally:
        conn.close()


def new_participant(srv: ServerProcess) -> tuple[str, dict]:
    status, data, headers = request(srv.url + "/api/session", "POST", {"consent": True})
    assert status == 200, data
    assert f"am_study={data['token']}" in headers["Set-Cookie"]
    assert "HttpOnly" in headers["Set-Cookie"]
    return data["token"], data


def test_pages_static_and_media_are_served(server) -> None:
    status, body, headers = request(server.url + "/")
    assert status == 200
    assert b"<canvas" in body and b"study.js" in body
    assert "default-src 'self'" in headers["Content-Security-Policy"]
    for name in ("study.js", "study.css"):
        status, body, _ = request(server.url + "/static/" + name)
        assert (
            status == 200
            and body
            == (
                Path(__file__).parents[1] / "src/affectmotion/apps/study/static" / name
            ).read_bytes()
        )
    clip = server.manifest.clips[0]
    status, body, headers = request(server.url + f"/media/{clip.video}")
    assert status == 200 and headers["Content-Type"] == "video/mp4"
    assert body == (server.root / "media" / clip.video).read_bytes()
    status, part, headers = request(
        server.url + f"/media/{clip.video}", headers={"Range": "bytes=0-99"}
    )
    assert status == 206 and part == body[:100]  # seekable video


def test_session_state_and_resume(server) -> None:
    before = db_rows(server.db, "SELECT COUNT(*) FROM participants")[0][0]
    status, data, _ = request(server.url + "/api/session", "POST", {"consent": False})
    assert status == 400 and data["error"] == "no_consent"
    status, data, _ = request(server.url + "/api/state")
    assert status == 403 and data["error"] == "unknown_participant"
    assert db_rows(server.db, "SELECT COUNT(*) FROM participants")[0][0] == before

    token, first = new_participant(server)
    assert first["total"] == 6 and first["done"] == 0
    clip = first["clip"]
    assert clip["url"] == f"/media/{clip['id']}.mp4" and set(clip) == {"id", "url", "media"}
    status, data, _ = request(
        server.url + "/api/rating",
        "POST",
        {"clip_id": clip["id"], "valence": 0.1, "arousal": 0.2},
        token,
    )
    assert status == 200 and data["done"] == 1 and data["clip"]["id"] != clip["id"]
    # The same participant coming back (cookie / token) continues: no new participant.
    status, again, _ = request(
        server.url + "/api/session",
        "POST",
        {"consent": True},
        headers={"Cookie": f"am_study={token}"},
    )
    assert status == 200 and again["token"] == token and again["done"] == 1
    status, state, _ = request(server.url + "/api/state", headers={"Cookie": f"am_study={token}"})
    assert state == data
    assert db_rows(server.db, "SELECT COUNT(*) FROM participants")[0][0] == before + 1
    # Nothing a participant receives names the source of a clip.
    for payload in (first, data, state):
        text = json.dumps(payload)
        assert "secret" not in text and "recorded" not in text and "generated" not in text


def test_bad_ratings_are_refused_and_nothing_is_stored(server) -> None:
    token, state = new_participant(server)
    other, _ = new_participant(server)
    clip = state["clip"]["id"]
    later = next(c.clip_id for c in server.manifest.clips if c.clip_id != clip)
    url = server.url + "/api/rating"
    n0 = count_ratings(server.db)

    def post(body=None, tok=token, raw=None, ctype="application/json"):
        headers = {"Content-Type": ctype} if raw is not None else None
        return request(url, "POST", body, tok, headers=headers, raw=raw)

    cases = [
        (post({"clip_id": clip, "valence": 1.2, "arousal": 0.0}), 400, "outside_grid"),
        (post({"clip_id": clip, "valence": 0.0, "arousal": -1.0001}), 400, "outside_grid"),
        (post({"clip_id": clip, "valence": "0.5", "arousal": 0.0}), 400, "bad_value"),
        (post({"clip_id": clip, "valence": True, "arousal": 0.0}), 400, "bad_value"),
        (post({"clip_id": clip, "arousal": 0.0}), 400, "bad_value"),
        (
            post(raw=b'{"clip_id": "%s", "valence": NaN, "arousal": 0}' % clip.encode()),
            400,
            "bad_json",
        ),
        (post({"clip_id": clip, "valence": 0, "arousal": 0, "x": 1}), 400, "bad_field"),
        (post({"clip_id": clip, "valence": 0, "arousal": 0, "plays": -1}), 400, "bad_field"),
        (post({"clip_id": 5, "valence": 0, "arousal": 0}), 400, "bad_field"),
        (post({"clip_id": "clip_0000", "valence": 0, "arousal": 0}), 404, "unknown_clip"),
        (post({"clip_id": "../manifest", "valence": 0, "arousal": 0}), 404, "unknown_clip"),
        (post({"clip_id": later, "valence": 0, "arousal": 0}), 409, "out_of_order"),
        (
            post({"clip_id": clip, "valence": 0, "arousal": 0}, tok="A" * 32),
            403,
            "unknown_participant",
        ),
        (post({"clip_id": clip, "valence": 0, "arousal": 0}, tok=None), 403, "unknown_participant"),
        (
            post({"clip_id": clip, "valence": 0, "arousal": 0}, tok="bad token!"),
            403,
            "unknown_participant",
        ),
        (post(raw=b"valence=0.5&arousal=0.1"), 400, "bad_json"),
        (post(raw=b"\xff\xfe\x00garbage"), 400, "bad_json"),
        (post(raw=b"[1, 2, 3]"), 400, "bad_json"),
        (post(raw=b"[" * 3000 + b"]" * 3000), 413, "too_large"),
        (post(raw=b"[" * 2000 + b"]" * 2000), 400, "bad_json"),
        (post(raw=b"{}", ctype="text/plain"), 415, "not_json"),
        (
            post(
                raw=json.dumps(
                    {"clip_id": clip, "valence": 0, "arousal": 0, "pad": "x" * 10000}
                ).encode()
            ),
            413,
            "too_large",
        ),
    ]
    for (status, data, _), want_status, want_code in cases:
        assert (status, data["error"]) == (want_status, want_code), data
        assert data["message"]
    # An oversized body without a Content-Length (chunked) is refused too.
    conn = http.client.HTTPConnection(server.host, server.port, timeout=10)
    conn.request(
        "POST",
        "/api/rating",
        body=iter([b'{"clip_id": "', b"x" * 8000, b'"}']),
        headers={"Content-Type": "application/json", "X-Participant": token},
        encode_chunked=True,
    )
    resp = conn.getresponse()
    assert resp.status == 413 and json.loads(resp.read())["error"] == "too_large"
    conn.close()
    assert count_ratings(server.db) == n0

    # A valid rating is stored once; repeating it is refused.
    good = {"clip_id": clip, "valence": -0.75, "arousal": 0.5}
    assert post(good)[0] == 200
    status, data, _ = post(good)
    assert (status, data["error"]) == (409, "already_rated")
    # Another participant cannot rate on someone else's behalf, nor see their ratings.
    status, data, _ = request(server.url + "/api/state", token=other)
    assert data["done"] == 0
    assert count_ratings(server.db) == n0 + 1
    assert ratings_of(server.db, token) == [(clip, 0, -0.75, 0.5)]


@pytest.mark.parametrize(
    "path",
    [
        "/media/../../etc/passwd",
        "/media/%2e%2e/%2e%2e/etc/passwd",
        "/media/%2E%2E%2F%2E%2E%2Fetc%2Fpasswd",
        "/media/..%2fmanifest.json",
        "/media/..%5cmanifest.json",
        "/static/../server.py",
        "/static/%2e%2e/server.py",
        "/../manifest.json",
        "/media/../ratings.sqlite",
        "/media/manifest.json",
        "/media/ratings.sqlite",
        "/manifest.json",
        "/ratings.sqlite",
        "/static/index.html.bak",
        "/static/",
        "/media/clip_0000.mp4",
        "/media/%00",
        "//etc/passwd",
    ],
)
def test_no_path_reaches_files_outside_the_served_set(server, path) -> None:
    status, body = raw_get(server, path)
    assert status in (400, 404), (path, status)
    assert b"root:" not in body and b"original_path" not in body and b"SQLite" not in body
    assert b"import " not in body


def test_admin_endpoints_need_the_token(server) -> None:
    token, _ = new_participant(server)
    for path in ("/api/admin/ratings.csv", "/api/admin/analysis.json"):
        for headers in (
            {},
            {"Authorization": "Bearer wrong-token-123456"},
            {"Authorization": f"Bearer {token}"},
            {"Authorization": ADMIN_TOKEN},
            {"X-Participant": token},
        ):
            status, data, _ = request(server.url + path, headers=headers)
            assert status == 401 and data["error"] == "unauthorized"
        status, body, _ = request(
            server.url + path, headers={"Authorization": f"Bearer {ADMIN_TOKEN}"}
        )
        assert status == 200
    status, body, _ = request(
        server.url + "/api/admin/ratings.csv", headers={"Authorization": f"Bearer {ADMIN_TOKEN}"}
    )
    lines = body.decode().splitlines()
    assert lines[0].startswith("participant,clip_id,source_kind")
    assert len(lines) - 1 == count_ratings(server.db)
    # There is no participant-facing way to list ratings.
    for path in ("/api/ratings", "/api/rating", "/api/admin/", "/api/participants"):
        status, _, _ = request(server.url + path, token=token)
        assert status in (404, 405)


def test_admin_endpoints_are_absent_without_a_token(tmp_path) -> None:
    make_study(tmp_path, fmt="gif")
    srv = ServerProcess(tmp_path, tmp_path / "db.sqlite", admin=None)
    try:
        status, _, _ = request(
            srv.url + "/api/admin/ratings.csv", headers={"Authorization": f"Bearer {ADMIN_TOKEN}"}
        )
        assert status == 404
        _, state = new_participant(srv)
        assert state["clip"]["media"] == "image" and state["clip"]["url"].endswith(".gif")
        status, _, headers = request(srv.url + state["clip"]["url"])
        assert status == 200 and headers["Content-Type"] == "image/gif"
    finally:
        srv.stop()


def test_fifty_concurrent_participants_lose_and_duplicate_nothing(tmp_path) -> None:
    manifest = make_study(tmp_path)
    n_clips = len(manifest.clips)
    srv = ServerProcess(tmp_path, tmp_path / "db.sqlite", seed=5)
    n = 50
    barrier = threading.Barrier(n)
    sent: dict[str, list[tuple[str, float, float]]] = {}
    problems: list[str] = []
    lock = threading.Lock()

    def participant(i: int) -> None:
        try:
            barrier.wait(timeout=60)
            token, state = new_participant(srv)
            mine = []
            for k in range(n_clips + 1):  # bounded: one more round than there are clips
                if state["finished"]:
                    break
                clip = state["clip"]["id"]
                v = round(((i * 7 + k * 3) % 21) / 10 - 1, 4)
                a = round(((i * 5 + k * 11) % 21) / 10 - 1, 4)
                body = {"clip_id": clip, "valence": v, "arousal": a, "plays": 1}
                status, state, _ = request(srv.url + "/api/rating", "POST", body, token)
                if status != 200:
                    raise AssertionError(f"participant {i}: {status} {state}")
                mine.append((clip, v, a))
                # an immediate repeat (a double click) must be refused
                status, dup, _ = request(srv.url + "/api/rating", "POST", body, token)
                if status != 409:
                    raise AssertionError(f"participant {i}: repeat gave {status} {dup}")
            with lock:
                sent[token] = mine
        except Exception as exc:  # collected and reported below
            with lock:
                problems.append(repr(exc))

    threads = [threading.Thread(target=participant, args=(i,)) for i in range(n)]
    try:
        for t in threads:
            t.start()
        for t in threads:
            t.join(timeout=180)
    finally:
        srv.stop()
    assert not problems, problems[:3]
    assert len(sent) == n
    assert count_ratings(srv.db) == n * n_clips
    dupes = db_rows(
        srv.db,
        "SELECT participant_id, clip_id, COUNT(*) c FROM ratings "
        "GROUP BY participant_id, clip_id HAVING c > 1",
    )
    assert dupes == []
    orders = set()
    for token, mine in sent.items():
        stored = ratings_of(srv.db, token)
        assert [(c, v, a) for c, _, v, a in stored] == mine
        assert [pos for _, pos, _, _ in stored] == list(range(n_clips))
        assert sorted(c for c, _, _ in mine) == sorted(c.clip_id for c in manifest.clips)
        orders.add(tuple(c for c, _, _ in mine))
    assert len(orders) > 10  # orders are randomised per participant
    finished = db_rows(srv.db, "SELECT COUNT(*) FROM participants WHERE finished_utc IS NOT NULL")
    assert finished[0][0] == n


def test_malformed_numbers_get_a_400_never_a_500(server) -> None:
    """A rating number that is no grid number (a 500-digit integer: ``OverflowError`` in a
    float; 1e999; a string, bool, object, list, null) is a 400 with a JSON error, nothing
    stored, and the server goes on."""
    token, state = new_participant(server)
    clip = state["clip"]["id"]
    n0 = count_ratings(server.db)
    big = "9" * 500
    cases = {
        big: "outside_grid",
        "-" + big: "outside_grid",
        "1e999": "bad_value",  # JSON's float: inf
        "-1e999": "bad_value",
        "NaN": "bad_json",
        "Infinity": "bad_json",
        '"0.5"': "bad_value",
        "true": "bad_value",
        "null": "bad_value",
        '{"v": 0.5}': "bad_value",
        "[0.5]": "bad_value",
        "2": "outside_grid",
    }
    for text, code in cases.items():
        for key in ("valence", "arousal"):
            other = "arousal" if key == "valence" else "valence"
            raw = f'{{"clip_id": "{clip}", "{key}": {text}, "{other}": 0}}'.encode()
            status, data, headers = request(
                server.url + "/api/rating",
                "POST",
                token=token,
                raw=raw,
                headers={"Content-Type": "application/json"},
            )
            assert headers["Content-Type"].startswith("application/json"), (text, data)
            assert (status, data["error"]) == (400, code), (key, text, data)
            assert key in data["message"] or code == "bad_json"
    assert count_ratings(server.db) == n0
    good = {"clip_id": clip, "valence": 0.25, "arousal": -0.5}
    assert request(server.url + "/api/rating", "POST", good, token)[0] == 200


def test_new_sessions_are_limited_per_address(tmp_path) -> None:
    """3,000 anonymous sessions in a few seconds are not possible: one address gets
    ``--sessions-per-minute`` (default 60) new ones, then 429 with ``Retry-After``; a
    participant who already has a session continues as before."""
    make_study(tmp_path)
    srv = ServerProcess(tmp_path, tmp_path / "db.sqlite")
    try:
        answers = [request(srv.url + "/api/session", "POST", {"consent": True}) for _ in range(90)]
    finally:
        srv.stop()
    ok = [data["token"] for status, data, _ in answers if status == 200]
    refused = [(data, headers) for status, data, headers in answers if status == 429]
    assert 60 <= len(ok) <= 66 and len(ok) + len(refused) == 90
    assert db_rows(srv.db, "SELECT COUNT(*) FROM participants")[0][0] == len(ok)
    data, headers = refused[-1]
    assert data["error"] == "too_many_requests" and "60 a minute" in data["message"]
    assert int(headers["Retry-After"]) >= 1

    srv = ServerProcess(tmp_path, tmp_path / "db2.sqlite", extra=("--sessions-per-minute", "3"))
    try:
        first = [request(srv.url + "/api/session", "POST", {"consent": True}) for _ in range(4)]
        token = first[0][1]["token"]
        again = request(srv.url + "/api/session", "POST", {"consent": True}, token)
        state = request(srv.url + "/api/state", token=token)
    finally:
        srv.stop()
    assert [status for status, _, _ in first] == [200, 200, 200, 429]
    assert 15 <= int(first[3][2]["Retry-After"]) <= 20  # one new session every 20 s
    assert again[0] == 200 and again[1]["token"] == token  # the same participant goes on
    assert state[0] == 200


def test_a_bad_session_limit_is_a_one_line_error(tmp_path, capsys) -> None:
    from affectmotion.cli.main import main

    make_study(tmp_path)
    assert main(["study", "serve", str(tmp_path), "--sessions-per-minute", "-1"]) == 2
    assert "--sessions-per-minute must be a whole number >= 0" in capsys.readouterr().err
