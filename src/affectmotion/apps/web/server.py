"""The live viewer's web server (aiohttp): the page, a WebSocket per browser, BVH playback.

Routes: ``GET /`` the page, ``GET /static/{app.js,style.css}``, ``GET /ws`` the WebSocket
(protocol in :mod:`affectmotion.apps.web.protocol`), ``POST /api/bvh`` (raw BVH bytes in the body ->
JSON positions for the page to play, parsed by :func:`affectmotion.mocap.bvh.parse_bvh`),
``GET /api/status`` (clients, tick rate, step time). Every connected browser gets its own agent;
one :class:`~affectmotion.apps.web.session.Hub` steps all of them once per tick.

Nothing a client sends can take the server down: malformed messages get an ``error`` reply,
binary messages too, a message above the hard size limit closes only that connection, and a
client that reads too slowly loses frames (the newest are kept), never stalls the others.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import sys
from collections.abc import Awaitable, Callable
from pathlib import Path
from typing import Any
from urllib.parse import unquote

from aiohttp import WSMsgType, web

from affectmotion.apps.web import protocol
from affectmotion.apps.web.figure import upload_payload
from affectmotion.apps.web.session import Hub, HubFull, Session
from affectmotion.errors import AffectMotionError, ConfigError
from affectmotion.mocap.bvh import parse_bvh

STATIC_DIR = Path(__file__).with_name("static")
STATIC_FILES = {
    "app.js": "application/javascript",
    "style.css": "text/css",
}
#: Largest BVH upload (bytes).
MAX_UPLOAD = 64 * 1024 * 1024
#: WebSocket messages above this close the connection (aiohttp's own check); messages between
#: protocol.MAX_MESSAGE_BYTES and this get an error reply.
WS_HARD_LIMIT = 1024 * 1024
#: Error replies per second a client may provoke before further ones are dropped silently.
ERROR_REPLIES_PER_SECOND = 20

HUB = web.AppKey("hub", Hub)
UPLOADS = web.AppKey("uploads", asyncio.Semaphore)
UPLOAD_LIMIT = web.AppKey("upload_limit", int)

Handler = Callable[[web.Request], Awaitable[web.StreamResponse]]


def error(status: int, code: str, message: str) -> web.Response:
    """A JSON error response ``{"error": code, "message": message}``."""
    return web.json_response({"error": code, "message": message}, status=status)


@web.middleware
async def guard(request: web.Request, handler: Handler) -> web.StreamResponse:
    """JSON errors for HTTP failures, and security headers on every response."""
    try:
        response = await handler(request)
    except web.HTTPRequestEntityTooLarge:
        limit = request.app[UPLOAD_LIMIT]
        return error(413, "too_large", f"request body larger than {limit} bytes")
    except web.HTTPException as exc:
        if exc.status >= 400:
            return error(exc.status, "http_error", exc.reason)
        raise
    if not response.prepared:
        response.headers.setdefault("X-Content-Type-Options", "nosniff")
        response.headers.setdefault("Referrer-Policy", "no-referrer")
        response.headers.setdefault(
            "Content-Security-Policy",
            "default-src 'self'; connect-src 'self'; img-src 'self' data:; frame-ancestors 'none'",
        )
    return response


async def index(request: web.Request) -> web.StreamResponse:
    return web.FileResponse(STATIC_DIR / "index.html", headers={"Cache-Control": "no-cache"})


async def static_file(request: web.Request) -> web.StreamResponse:
    name = request.match_info["name"]
    if name not in STATIC_FILES:
        return error(404, "not_found", "no such file")
    return web.FileResponse(
        STATIC_DIR / name, headers={"Content-Type": STATIC_FILES[name], "Cache-Control": "no-cache"}
    )


async def status(request: web.Request) -> web.StreamResponse:
    return web.json_response(request.app[HUB].status(), headers={"Cache-Control": "no-store"})


async def upload_bvh(request: web.Request) -> web.StreamResponse:
    """Parse an uploaded BVH file (the raw body) and answer with its joint positions."""
    raw_name = request.headers.get("X-Filename", "upload.bvh")
    name = Path(unquote(raw_name)[:200]).name or "upload.bvh"
    try:
        body = await request.read()
    except web.HTTPRequestEntityTooLarge:
        limit = request.app[UPLOAD_LIMIT]
        return error(413, "too_large", f"{name}: the file is larger than {limit} bytes")
    if not body:
        return error(400, "empty", "the upload is empty; send the BVH file as the body")
    loop = asyncio.get_running_loop()
    async with request.app[UPLOADS]:
        try:
            payload = await loop.run_in_executor(None, _parse_upload, body, name)
        except AffectMotionError as exc:
            return error(400, "bad_bvh", str(exc))
        except (ValueError, IndexError, MemoryError) as exc:
            return error(400, "bad_bvh", f"{name}: cannot read this file as BVH ({exc})")
    text = await loop.run_in_executor(None, json.dumps, payload)
    return web.Response(text=text, content_type="application/json")


def _parse_upload(body: bytes, name: str) -> dict[str, Any]:
    motion = parse_bvh(body, name)
    if motion.n_frames == 0:
        raise ConfigError(f"{name}: the file has no frames")
    return upload_payload(motion, name)


class _ErrorBudget:
    """At most ``rate`` error replies per second per connection."""

    def __init__(self, rate: int) -> None:
        self.rate = rate
        self.window = 0.0
        self.count = 0

    def allow(self, now: float) -> bool:
        if now - self.window >= 1.0:
            self.window, self.count = now, 0
        self.count += 1
        return self.count <= self.rate


async def _pump(ws: web.WebSocketResponse, session: Session) -> None:
    """Send what the hub queued for one session until the connection closes."""
    outbox = session.outbox
    while not ws.closed:
        batch = await outbox.take()
        if batch is None:
            return
        texts, frames = batch
        try:
            for t in texts:
                await ws.send_str(t)
            for f in frames:
                await ws.send_bytes(f)
        except (ConnectionResetError, RuntimeError, ConnectionError):
            return  # the peer went away; the reader notices and cleans up


def handle_text(session: Session, hub: Hub, data: str) -> dict[str, Any] | None:
    """Act on one text message; the reply to send, if any (errors raise ProtocolError)."""
    msg = protocol.parse_message(data)
    if isinstance(msg, protocol.Affect):
        session.set_affect(msg.valence, msg.arousal)
        return {
            "type": "ack",
            "valence": msg.valence,
            "arousal": msg.arousal,
            "clamped": msg.clamped,
        }
    if isinstance(msg, protocol.Tempo):
        if not hub.has_tempo:
            raise protocol.ProtocolError(
                "no_tempo", "this model has no tempo context: its pace follows the affect"
            )
        session.set_tempo(msg.tempo)
        return {"type": "ack", "tempo": msg.tempo, "clamped": msg.clamped}
    if isinstance(msg, protocol.Reset):
        session.request_reset()
        return None
    if isinstance(msg, protocol.Pause):
        session.paused = msg.paused
        return {"type": "ack", "paused": msg.paused}
    if isinstance(msg, protocol.Ping):
        return {"type": "pong", "id": msg.id, "frame": session.frame, "clients": len(hub)}
    return None  # pragma: no cover - parse_message returns one of the above


async def websocket(request: web.Request) -> web.StreamResponse:
    hub = request.app[HUB]
    ws = web.WebSocketResponse(max_msg_size=WS_HARD_LIMIT, heartbeat=30.0, compress=False)
    await ws.prepare(request)
    try:
        session = hub.join()
    except HubFull as exc:
        await ws.send_str(json.dumps({"type": "error", "code": "full", "message": str(exc)}))
        await ws.close(code=1013, message=b"server full")
        return ws
    pump = asyncio.create_task(_pump(ws, session))
    budget = _ErrorBudget(ERROR_REPLIES_PER_SECOND)
    loop = asyncio.get_running_loop()
    try:
        session.outbox.put_text(json.dumps(hub.hello(session)))
        async for msg in ws:
            reply: dict[str, Any] | None
            if msg.type == WSMsgType.TEXT:
                try:
                    reply = handle_text(session, hub, msg.data)
                except protocol.ProtocolError as exc:
                    reply = exc.reply() if budget.allow(loop.time()) else None
            elif msg.type == WSMsgType.BINARY:
                exc = protocol.ProtocolError("binary", "this server accepts JSON text only")
                reply = exc.reply() if budget.allow(loop.time()) else None
            else:  # ERROR (e.g. too large), CLOSE...
                break
            if reply is not None:
                session.outbox.put_text(json.dumps(reply))
    except (ConnectionResetError, ConnectionError, asyncio.CancelledError):
        pass
    finally:
        hub.leave(session)
        session.outbox.close()
        pump.cancel()
        with contextlib.suppress(asyncio.CancelledError, Exception):
            await pump
        if not ws.closed:
            with contextlib.suppress(Exception):
                await ws.close()
    return ws


def create_app(hub: Hub, max_upload: int = MAX_UPLOAD) -> web.Application:
    """The viewer app around ``hub``; the hub's tick loop runs while the app does. BVH uploads
    above ``max_upload`` bytes are refused (413)."""
    app = web.Application(middlewares=[guard], client_max_size=max_upload)
    app[HUB] = hub
    app[UPLOADS] = asyncio.Semaphore(1)
    app[UPLOAD_LIMIT] = int(max_upload)
    app.router.add_get("/", index)
    app.router.add_get("/static/{name}", static_file)
    app.router.add_get("/ws", websocket)
    app.router.add_post("/api/bvh", upload_bvh)
    app.router.add_get("/api/status", status)

    async def start_hub(app: web.Application) -> Any:
        task = asyncio.create_task(hub.run())
        yield
        hub.stop()
        task.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await task

    app.cleanup_ctx.append(start_hub)
    return app


async def _serve(app: web.Application, host: str, port: int, ready: Callable[[str], None]) -> None:
    runner = web.AppRunner(app, access_log=None, shutdown_timeout=1.0)
    await runner.setup()
    site = web.TCPSite(runner, host, port)
    try:
        await site.start()
    except OSError as exc:
        await runner.cleanup()
        raise ConfigError(f"cannot listen on {host}:{port}: {exc.strerror or exc}") from None
    try:
        bound = runner.addresses[0][1] if runner.addresses else port
        ready(f"http://{host}:{bound}/")
        while True:
            await asyncio.sleep(3600)
    finally:
        await runner.cleanup()


def run_server(
    hub: Hub,
    *,
    host: str = "127.0.0.1",
    port: int = 8766,
    ready: Callable[[str], None] | None = None,
) -> None:
    """Serve the viewer until interrupted; ``ready(url)`` is called once it listens (port 0
    picks a free port)."""

    def announce(url: str) -> None:
        print(f"serving the live agent on {url}", flush=True)

    app = create_app(hub)
    try:
        asyncio.run(_serve(app, host, port, ready or announce))
    except KeyboardInterrupt:
        print("server stopped", file=sys.stderr)
