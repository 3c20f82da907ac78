"""The live viewer's web server (aiohttp): the page, a WebSocket per browser, BVH playback.

Routes: ``GET /`` the page, ``GET /static/{app.js,style.css}``, ``GET /ws`` the WebSocket
(protocol in :mod:`affectmotion.apps.web.protocol`), ``POST /api/bvh`` (raw BVH bytes in the body ->
JSON positions for the page to play, parsed by :func:`affectmotion.mocap.bvh.parse_bvh`),
``GET /api/status`` (clients, tick rate, step time). Every connected browser gets its own agent;
one :class:`~affectmotion.apps.web.session.Hub` steps all of them once per tick.

Nothing a client sends can take the server down: malformed messages get an ``error`` reply,
binary messages too, a message above the hard size limit closes only that connection, and a
client that reads too slowly loses frames (the newest are kept), never stalls the others.
Each connection has its own message budget (:class:`ClientBudget`): above
:data:`MESSAGES_PER_SECOND` its messages are dropped unread and its socket is read no faster
than that (the flood waits in the client's own buffers), so a flooding client cannot take
frames from the others; one that keeps flooding, or sends too many malformed messages, is
closed (1008, with the reason). While a client floods, its agent is held out of the hub's
crowd (:attr:`Session.held`): flooders cost the tick nothing. Sockets are read
:data:`WS_READ_BYTES` at a time, so parsing one flooder's buffer never holds up the others.
The page routes, JSON errors, security headers and the serving loop are
:mod:`affectmotion.apps.http`'s.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import socket
from collections.abc import AsyncIterator, Callable
from pathlib import Path
from typing import Any
from urllib.parse import unquote

from aiohttp import WSCloseCode, WSMsgType, web

from affectmotion.apps import http
from affectmotion.apps.http import error, in_thread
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
#: Bytes read from a WebSocket's socket at a time (asyncio's default is 256 KiB): aiohttp
#: parses each read whole, and a flooder's 256 KiB are ~20,000 messages parsed while every
#: other client waits; a tenth of that keeps each pause short.
WS_READ_BYTES = 16 * 1024
#: The kernel's receive buffer for a WebSocket (bytes): what a flooder can push before it blocks.
WS_RCVBUF = 64 * 1024
#: Messages a second one client may send (the page sends at most ~30 affect messages a second
#: and a ping now and then), in bursts of up to MESSAGE_BURST; more are dropped unread.
MESSAGES_PER_SECOND = 60
MESSAGE_BURST = 120
#: A client whose messages are still being dropped after this many seconds is closed. Not
#: sooner: a throttled flood waits in the client's buffers at no cost, while each reconnection
#: of a closed flooder makes the server parse a fresh buffer's worth of messages.
FLOOD_SECONDS = 5.0
#: Malformed messages a client may send, each answered with an error; past that they are
#: dropped silently, and FLOOD_SECONDS later the client is closed. The allowance grows back by
#: one a second.
MALFORMED_BURST = 30
MALFORMED_PER_SECOND = 1.0
#: How long the close frame of a connection closed for its budget may take to be written
#: (the socket is closed right after; its answer is not awaited: a flooder never sends one).
CLOSE_SECONDS = 0.05
CONTENT_SECURITY_POLICY = (
    "default-src 'self'; connect-src 'self'; img-src 'self' data:; frame-ancestors 'none'"
)
#: On Ctrl-C, requests in flight get this long to finish before the server stops.
STOP_SECONDS = 1.0

HUB = web.AppKey("hub", Hub)
UPLOADS = web.AppKey("uploads", asyncio.Semaphore)


async def status(request: web.Request) -> web.StreamResponse:
    return web.json_response(request.app[HUB].status(), headers={"Cache-Control": "no-store"})


async def upload_bvh(request: web.Request) -> web.StreamResponse:
    """Parse an uploaded BVH file (the raw body) and answer with its joint positions."""
    raw_name = request.headers.get("X-Filename", "upload.bvh")
    name = Path(unquote(raw_name)[:200]).name or "upload.bvh"
    try:
        body = await request.read()
    except web.HTTPRequestEntityTooLarge:
        limit = request.app[http.BODY_LIMIT]
        return error(413, "too_large", f"{name}: the file is larger than {limit} bytes")
    if not body:
        return error(400, "empty", "the upload is empty; send the BVH file as the body")
    async with request.app[UPLOADS]:
        try:
            payload = await in_thread(_parse_upload, body, name)
        except AffectMotionError as exc:
            return error(400, "bad_bvh", str(exc))
        except (ValueError, IndexError, MemoryError) as exc:
            return error(400, "bad_bvh", f"{name}: cannot read this file as BVH ({exc})")
    text = await in_thread(json.dumps, payload)
    return web.Response(text=text, content_type="application/json")


def _parse_upload(body: bytes, name: str) -> dict[str, Any]:
    motion = parse_bvh(body, name)
    if motion.n_frames == 0:
        raise ConfigError(f"{name}: the file has no frames")
    return upload_payload(motion, name)


class ClientBudget:
    """One connection's message budget: a token bucket of ``rate`` messages a second in
    bursts of ``burst``, and one of ``malformed_burst`` malformed messages refilled at
    ``malformed_rate`` a second. :meth:`take` says what to do with a message that arrived at
    ``now``: ``"ok"`` handle it; ``"drop"`` drop it unread, then wait :meth:`wait_s` before
    reading on; ``"close"`` close the connection (:attr:`reason` says why); :meth:`malformed`
    the same for a message found malformed. A client still over its rate (or past its
    malformed allowance) ``flood_seconds`` after it went over is closed: not at once, since a
    throttled connection costs nothing while one closed comes back with fresh buffers."""

    def __init__(
        self,
        rate: float = MESSAGES_PER_SECOND,
        burst: float = MESSAGE_BURST,
        flood_seconds: float = FLOOD_SECONDS,
        malformed_burst: float = MALFORMED_BURST,
        malformed_rate: float = MALFORMED_PER_SECOND,
    ) -> None:
        self.rate, self.burst, self.flood_seconds = float(rate), float(burst), flood_seconds
        self.malformed_rate, self.malformed_burst = float(malformed_rate), float(malformed_burst)
        self.tokens, self.malformed_tokens = self.burst, self.malformed_burst
        self.at: float | None = None
        self.over_since: float | None = None  # when it went over its rate (None: it is not)
        self.malformed_since: float | None = None  # when it spent its malformed allowance
        self.dropped = 0
        self.reason = ""

    def _refill(self, now: float) -> None:
        dt = 0.0 if self.at is None else max(now - self.at, 0.0)
        self.at = now
        self.tokens = min(self.burst, self.tokens + dt * self.rate)
        self.malformed_tokens = min(
            self.malformed_burst, self.malformed_tokens + dt * self.malformed_rate
        )

    def take(self, now: float) -> str:
        self._refill(now)
        # it sent slower than its rate for a while (a tenth of its burst back, more than an
        # overslept pause after a drop gives back): it is not flooding
        if self.tokens >= max(self.burst / 10, 2.0):
            self.over_since = None
        if self.over_since is not None and now - self.over_since > self.flood_seconds:
            self.reason = f"too many messages (at most {self.rate:g} a second)"
            return "close"
        if self.tokens >= 1.0 - 1e-9:  # (a wait of wait_s() gives back one, to rounding)
            self.tokens = max(self.tokens - 1.0, 0.0)
            return "ok"
        if self.over_since is None:
            self.over_since = now
        self.dropped += 1
        return "drop"

    def flooding(self, now: float) -> bool:
        """Whether the client is over its rate or past its malformed allowance at ``now``
        (and has not yet earned some of it back)."""
        self._refill(now)
        if self.tokens >= max(self.burst / 10, 2.0):
            self.over_since = None
        if self.malformed_tokens >= 5.0:
            self.malformed_since = None
        return self.over_since is not None or self.malformed_since is not None

    def wait_s(self) -> float:
        """Seconds until the next message could be handled (how long to leave the socket)."""
        return max(1.0 - self.tokens, 0.0) / self.rate

    def malformed(self, now: float) -> str:
        """Count a malformed message: ``"reply"`` answer it with an error; ``"drop"`` its
        allowance is spent, drop it silently; ``"close"`` it has gone on sending malformed
        messages ``flood_seconds`` past its allowance."""
        self._refill(now)
        if self.malformed_tokens >= 5.0:  # some of its allowance back: it is not flooding
            self.malformed_since = None
        if self.malformed_since is not None and now - self.malformed_since > self.flood_seconds:
            self.reason = f"too many malformed messages (at most {self.malformed_burst:g})"
            return "close"
        if self.malformed_tokens >= 1.0:
            self.malformed_tokens -= 1.0
            return "reply"
        if self.malformed_since is None:
            self.malformed_since = now
        return "drop"


async def _refuse(ws: web.WebSocketResponse, request: web.Request, reason: str) -> None:
    """Close a connection that broke its budget: send the close frame (1008 and ``reason``),
    then close the socket at once, without reading on for the client's answer (a flooder's
    answer comes after a socket buffer of messages the server would have to parse); the
    frame gets at most :data:`CLOSE_SECONDS` to be written."""
    closing = asyncio.ensure_future(
        ws.close(code=WSCloseCode.POLICY_VIOLATION, message=reason.encode(), drain=False)
    )
    await asyncio.sleep(0)  # the close frame goes into the socket's write buffer
    transport = request.transport
    if transport is not None:
        transport.pause_reading()
        transport.close()  # sends what is buffered (the close frame), then closes
    with contextlib.suppress(Exception):
        await asyncio.wait_for(closing, CLOSE_SECONDS)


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
    if isinstance(msg, protocol.Movement):
        if not hub.movements:
            raise protocol.ProtocolError(
                "no_movement", "this model has no movement context: it only walks"
            )
        try:
            movement = hub.set_movement(session, msg.movement)
        except ValueError:
            shown = ", ".join(hub.movements)
            raise protocol.ProtocolError(
                "bad_movement", f"unknown movement {msg.movement!r}; choose one of {shown}"
            ) from None
        return {"type": "ack", "movement": movement}
    if isinstance(msg, protocol.Turn):
        session.set_turn(msg.turn)
        return {"type": "ack", "turn": msg.turn, "clamped": msg.clamped}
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
    transport = request.transport
    if transport is not None and hasattr(transport, "max_size"):  # asyncio's socket transport
        transport.max_size = WS_READ_BYTES
    sock = transport.get_extra_info("socket") if transport is not None else None
    if sock is not None:
        with contextlib.suppress(OSError):
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, WS_RCVBUF)
    try:
        session = hub.join()
    except HubFull as exc:
        await ws.send_str(json.dumps({"type": "error", "code": "full", "message": str(exc)}))
        await ws.close(code=1013, message=b"server full")
        return ws
    pump = asyncio.create_task(_pump(ws, session))
    budget = ClientBudget()
    loop = asyncio.get_running_loop()
    # while it floods, its agent stays out of the crowd: no seeding, no step, no frames
    session.held = lambda: budget.flooding(loop.time())
    try:
        session.outbox.put_text(json.dumps(hub.hello(session)))
        async for msg in ws:
            if msg.type not in (WSMsgType.TEXT, WSMsgType.BINARY):
                break  # ERROR (e.g. too large), CLOSE...
            verdict = budget.take(loop.time())
            if verdict == "drop":  # unread; and leave its socket alone meanwhile
                await asyncio.sleep(budget.wait_s())
                continue
            if verdict == "close":
                await _refuse(ws, request, budget.reason)
                break
            reply: dict[str, Any] | None
            try:
                if msg.type == WSMsgType.BINARY:
                    raise protocol.ProtocolError("binary", "this server accepts JSON text only")
                reply = handle_text(session, hub, msg.data)
            except protocol.ProtocolError as exc:
                verdict = budget.malformed(loop.time())
                if verdict == "close":
                    await _refuse(ws, request, budget.reason)
                    break
                reply = exc.reply() if verdict == "reply" else None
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
    app = http.create_app(
        STATIC_DIR,
        STATIC_FILES,
        max_body=max_upload,
        content_security_policy=CONTENT_SECURITY_POLICY,
    )
    app[HUB] = hub
    app[UPLOADS] = asyncio.Semaphore(1)
    app.router.add_get("/ws", websocket)
    app.router.add_post("/api/bvh", upload_bvh)
    app.router.add_get("/api/status", status)

    async def start_hub(app: web.Application) -> AsyncIterator[None]:
        task = asyncio.create_task(hub.run())
        yield
        hub.stop()
        task.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await task

    app.cleanup_ctx.append(start_hub)
    return app


def run_server(
    hub: Hub,
    *,
    host: str = "127.0.0.1",
    port: int = 8766,
    ready: Callable[[str], None] | None = None,
) -> None:
    """Serve the viewer until interrupted (Ctrl-C or SIGTERM); ``ready(url)`` is called once
    it listens (port 0 picks a free port)."""

    def announce(url: str) -> None:
        print(f"serving the live agent on {url}", flush=True)

    app = create_app(hub)
    http.serve(
        app,
        host,
        port,
        ready=ready or announce,
        stop_seconds=STOP_SECONDS,
        stopped="server stopped",
    )
