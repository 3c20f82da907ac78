"""The viewer's web server (aiohttp): ``affectmotion view``'s page for a fixed set of files.

Routes: ``GET /`` the page, ``GET /static/{viewer.js,viewer.css}``, ``GET /vendor/three.js``
(:func:`~affectmotion.apps.viewer.assets.vendor_script`) and ``GET /data/motions.js`` (the
files, read once before serving). Nothing is uploaded: the page only reads. The page routes,
JSON errors, security headers and the serving loop are :mod:`affectmotion.apps.http`'s.
"""

from __future__ import annotations

import webbrowser
from collections.abc import Callable, Sequence
from typing import Any

from aiohttp import web

from affectmotion.apps import http
from affectmotion.apps.viewer.assets import STATIC_DIR, motions_script, vendor_script

#: scripts from the server and the ``blob:`` modules viewer.js makes of three.js; ``data:`` for
#: the buffers a .gltf embeds; nothing else
CONTENT_SECURITY_POLICY = (
    "default-src 'self'; script-src 'self' blob:; img-src 'self' data: blob:; "
    "connect-src 'self' data:; frame-ancestors 'none'"
)
STATIC_FILES = {
    "viewer.js": "text/javascript; charset=utf-8",
    "viewer.css": "text/css; charset=utf-8",
}
#: On Ctrl-C, requests in flight get this long to finish before the server stops.
STOP_SECONDS = 1.0
DEFAULT_PORT = 8767


def create_app(entries: Sequence[dict[str, Any]]) -> web.Application:
    """The viewer's app for the motions ``entries``
    (:func:`~affectmotion.apps.viewer.assets.motion_entry`)."""
    app = http.create_app(
        STATIC_DIR,
        STATIC_FILES,
        max_body=1024,
        content_security_policy=CONTENT_SECURITY_POLICY,
    )
    motions = motions_script(entries)

    def script(text: str) -> Callable[[web.Request], Any]:
        async def handler(request: web.Request) -> web.Response:
            return web.Response(
                text=text,
                content_type="text/javascript",
                charset="utf-8",
                headers={"Cache-Control": "no-cache"},
            )

        return handler

    app.router.add_get("/vendor/three.js", script(vendor_script()))
    app.router.add_get("/data/motions.js", script(motions))
    return app


def run_viewer(
    entries: Sequence[dict[str, Any]],
    *,
    host: str = "127.0.0.1",
    port: int = DEFAULT_PORT,
    open_browser: bool = True,
) -> None:
    """Serve the viewer for ``entries`` until Ctrl-C or SIGTERM, printing its address (and
    opening it in the default browser with ``open_browser``); port 0 picks a free port."""

    def ready(url: str) -> None:
        print(f"viewing {len(entries)} file(s) on {url} (Ctrl-C stops)", flush=True)
        if open_browser and not webbrowser.open(url):
            print("no browser found here: open the address in one", flush=True)

    http.serve(
        create_app(entries),
        host,
        port,
        ready=ready,
        stop_seconds=STOP_SECONDS,
        stopped="viewer stopped",
    )
