"""The aiohttp helpers both servers are built on (:mod:`affectmotion.apps.http`), served for real
on 127.0.0.1: the page and its static files, JSON errors and security headers, a stop on
SIGTERM that runs the app's cleanup, and a clear error for a port that is taken."""

from __future__ import annotations

import json
import os
import signal
import socket
import threading
import urllib.error
import urllib.request
from pathlib import Path

import pytest
from aiohttp import web

from affectmotion.apps import http
from affectmotion.errors import ConfigError

CSP = "default-src 'self'"


def get(url: str) -> tuple[int, bytes, dict[str, str]]:
    try:
        with urllib.request.urlopen(url, timeout=10) as resp:
            return resp.status, resp.read(), dict(resp.headers)
    except urllib.error.HTTPError as exc:
        return exc.code, exc.read(), dict(exc.headers)


def small_app(tmp_path: Path, cleaned: list[str]) -> web.Application:
    (tmp_path / "index.html").write_text("<p>page</p>")
    (tmp_path / "app.js").write_text("1;")
    (tmp_path / "secret.txt").write_text("not listed")
    app = http.create_app(
        tmp_path, {"app.js": "application/javascript"}, max_body=16, content_security_policy=CSP
    )

    async def fail(request: web.Request) -> web.StreamResponse:
        raise web.HTTPForbidden(reason="no entry")

    async def echo(request: web.Request) -> web.StreamResponse:
        return web.Response(body=await request.read())

    async def count(request: web.Request) -> web.StreamResponse:
        return web.json_response(await http.in_thread(len, "four"))

    async def cleanup(app: web.Application) -> None:
        cleaned.append("cleaned")

    app.router.add_get("/fail", fail)
    app.router.add_post("/echo", echo)
    app.router.add_get("/count", count)
    app.on_cleanup.append(cleanup)
    return app


def test_serve_answers_then_stops_on_sigterm(tmp_path: Path, capsys) -> None:
    cleaned: list[str] = []
    answers: dict[str, tuple[int, bytes, dict[str, str]]] = {}

    def client(url: str) -> None:
        for path in ("", "static/app.js", "static/secret.txt", "fail", "count"):
            answers[path] = get(url + path)
        big = urllib.request.Request(url + "echo", data=b"x" * 100, method="POST")
        try:
            urllib.request.urlopen(big, timeout=10)
        except urllib.error.HTTPError as exc:
            answers["echo"] = (exc.code, exc.read(), dict(exc.headers))
        os.kill(os.getpid(), signal.SIGTERM)

    def ready(url: str) -> None:
        threading.Thread(target=client, args=(url,), daemon=True).start()

    before = signal.getsignal(signal.SIGTERM)
    app = small_app(tmp_path, cleaned)
    http.serve(app, "127.0.0.1", 0, ready=ready, stop_seconds=0.5, stopped="test stopped")
    assert signal.getsignal(signal.SIGTERM) is before  # the handler is given back
    assert cleaned == ["cleaned"] and "test stopped" in capsys.readouterr().err

    status, body, headers = answers[""]
    assert status == 200 and body == b"<p>page</p>" and headers["Cache-Control"] == "no-cache"
    assert headers["Content-Security-Policy"] == CSP
    assert headers["X-Content-Type-Options"] == "nosniff"
    status, body, headers = answers["static/app.js"]
    assert status == 200 and headers["Content-Type"].startswith("application/javascript")
    status, body, _ = answers["static/secret.txt"]  # only the files named are served
    assert status == 404 and json.loads(body)["error"] == "not_found"
    status, body, _ = answers["fail"]
    assert status == 403 and json.loads(body) == {"error": "http_error", "message": "no entry"}
    status, body, _ = answers["echo"]
    assert status == 413 and "16 bytes" in json.loads(body)["message"]
    assert json.loads(answers["count"][1]) == 4


def test_a_port_in_use_is_a_config_error(tmp_path: Path) -> None:
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        app = small_app(tmp_path, [])
        with pytest.raises(ConfigError, match=f"cannot listen on 127.0.0.1:{port}"):
            http.serve(app, "127.0.0.1", port, ready=print, stop_seconds=0.1, stopped="")
