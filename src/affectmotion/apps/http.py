"""What the two aiohttp apps (the study questionnaire, the live viewer) share.

:func:`create_app` builds an application with the guard middleware (HTTP failures become JSON
error answers, :func:`error`; every response gets the security headers) and the page routes
(``GET /`` the page's ``index.html``, ``GET /static/{name}`` only the files named); each app
adds its own routes. :func:`in_thread` runs a blocking call in the default thread pool, and
:func:`serve` serves an app until Ctrl-C or SIGTERM (a service manager's stop), cleaning up.
:class:`RateLimiter` limits how often one client (a remote address) may do something costly.
"""

from __future__ import annotations

import asyncio
import functools
import math
import signal
import sys
import threading
from collections.abc import Awaitable, Callable, Mapping
from pathlib import Path
from types import FrameType
from typing import TypeVar

from aiohttp import web

from affectmotion.errors import ConfigError

Handler = Callable[[web.Request], Awaitable[web.StreamResponse]]
Middleware = Callable[[web.Request, Handler], Awaitable[web.StreamResponse]]
#: A check run before every handler: a response refuses the request, None lets it through.
Refusal = Callable[[web.Request], web.StreamResponse | None]
T = TypeVar("T")

#: The largest request body an app accepts (bytes); larger ones get a 413 answer.
BODY_LIMIT = web.AppKey("body_limit", int)


def error(status: int, code: str, message: str) -> web.Response:
    """A JSON error response ``{"error": code, "message": message}``."""
    return web.json_response({"error": code, "message": message}, status=status)


class RateLimiter:
    """A token bucket per client key (a remote address): ``per_minute`` events a minute, in
    bursts of up to ``burst`` (default ``per_minute``). :meth:`wait` takes one event and says
    how long the caller must wait before the next would be allowed (0: allowed now)."""

    #: Keys remembered at most; past this, buckets that are full again are forgotten.
    MAX_KEYS = 10000

    def __init__(self, per_minute: float, burst: float | None = None) -> None:
        if not (per_minute > 0 and (burst is None or burst >= 1)):
            raise ValueError(f"a rate limit needs per_minute > 0, burst >= 1: {per_minute}")
        self.rate = per_minute / 60.0
        self.burst = float(per_minute if burst is None else burst)
        self._buckets: dict[str, tuple[float, float]] = {}  # key -> (tokens, at)

    def wait(self, key: str, now: float) -> float:
        """Take one event for ``key`` at time ``now`` (seconds): 0.0 if allowed, else the
        seconds until one is (nothing is taken then)."""
        tokens, at = self._buckets.get(key, (self.burst, now))
        tokens = min(self.burst, tokens + (now - at) * self.rate)
        if tokens < 1.0:
            self._buckets[key] = (tokens, now)
            return (1.0 - tokens) / self.rate
        if len(self._buckets) >= self.MAX_KEYS and key not in self._buckets:
            self._forget_full(now)
        self._buckets[key] = (tokens - 1.0, now)
        return 0.0

    def _forget_full(self, now: float) -> None:
        full = [
            k for k, (t, at) in self._buckets.items() if t + (now - at) * self.rate >= self.burst
        ]
        for k in full:
            del self._buckets[k]


def too_many(message: str, retry_after: float) -> web.Response:
    """The 429 answer, with ``Retry-After`` (whole seconds, at least 1)."""
    response = error(429, "too_many_requests", message)
    response.headers["Retry-After"] = str(max(1, math.ceil(retry_after)))
    return response


def too_large(request: web.Request) -> web.Response:
    """The 413 answer to a body above the app's :data:`BODY_LIMIT`."""
    return error(413, "too_large", f"request body larger than {request.app[BODY_LIMIT]} bytes")


def guard(
    content_security_policy: str, *, refuse: Refusal | None = None, no_store: str | None = None
) -> Middleware:
    """The middleware: ``refuse`` first (when given), then the handler; HTTP failures become
    JSON errors, and responses not yet sent (a WebSocket's is) get ``nosniff``, no referrer,
    ``content_security_policy`` and, under the path prefix ``no_store``, no caching."""

    @web.middleware
    async def middleware(request: web.Request, handler: Handler) -> web.StreamResponse:
        refusal = refuse(request) if refuse is not None else None
        if refusal is not None:
            return refusal
        try:
            response = await handler(request)
        except web.HTTPRequestEntityTooLarge:
            return too_large(request)
        except web.HTTPException as exc:
            if exc.status >= 400:
                return error(exc.status, "http_error", exc.reason)
            raise
        if not response.prepared:
            headers = response.headers
            headers.setdefault("X-Content-Type-Options", "nosniff")
            headers.setdefault("Referrer-Policy", "no-referrer")
            headers.setdefault("Content-Security-Policy", content_security_policy)
            if no_store is not None and request.path.startswith(no_store):
                headers.setdefault("Cache-Control", "no-store")
        return response

    return middleware


def create_app(
    static_dir: Path,
    static_files: Mapping[str, str],
    *,
    max_body: int,
    content_security_policy: str,
    refuse: Refusal | None = None,
    no_store: str | None = None,
) -> web.Application:
    """An app with the :func:`guard` middleware, serving ``static_dir/index.html`` at ``/`` and
    the files of ``static_files`` (name -> content type) at ``/static/{name}``."""
    middleware = guard(content_security_policy, refuse=refuse, no_store=no_store)
    app = web.Application(middlewares=[middleware], client_max_size=max_body)
    app[BODY_LIMIT] = int(max_body)
    types = dict(static_files)

    async def index(request: web.Request) -> web.StreamResponse:
        return web.FileResponse(static_dir / "index.html", headers={"Cache-Control": "no-cache"})

    async def static_file(request: web.Request) -> web.StreamResponse:
        name = request.match_info["name"]
        if name not in types:
            return error(404, "not_found", "no such file")
        headers = {"Content-Type": types[name], "Cache-Control": "no-cache"}
        return web.FileResponse(static_dir / name, headers=headers)

    app.router.add_get("/", index)
    app.router.add_get("/static/{name}", static_file)
    return app


async def in_thread(fn: Callable[..., T], *args: object) -> T:
    """``fn(*args)`` in the default thread pool, so the event loop keeps answering meanwhile."""
    loop = asyncio.get_running_loop()
    return await loop.run_in_executor(None, functools.partial(fn, *args))


async def _serve(
    app: web.Application, host: str, port: int, ready: Callable[[str], None], stop_seconds: float
) -> None:
    runner = web.AppRunner(app, access_log=None, shutdown_timeout=stop_seconds)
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


def _interrupt(signum: int, frame: FrameType | None) -> None:
    raise KeyboardInterrupt


def serve(
    app: web.Application,
    host: str,
    port: int,
    *,
    ready: Callable[[str], None],
    stop_seconds: float,
    stopped: str,
) -> None:
    """Serve ``app`` on ``host:port`` until Ctrl-C or SIGTERM; ``ready(url)`` is called once it
    listens (port 0 picks a free port). On stopping, requests in flight get ``stop_seconds`` to
    finish, the app's cleanup runs and ``stopped`` is printed on stderr. A port that cannot be
    bound is a :class:`ConfigError`."""
    main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, _interrupt) if main_thread else None
    try:
        asyncio.run(_serve(app, host, port, ready, stop_seconds))
    except KeyboardInterrupt:
        print(stopped, file=sys.stderr)
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
