"""The study's web questionnaire (aiohttp): consent page, clips in a per-participant random
order rated on a 2-D affect grid, thank-you page; ratings go to SQLite as they are given.

Participants hold a random token (an HttpOnly cookie, or the ``X-Participant`` header the page
sends when the token came in the URL as ``?p=TOKEN``), so a reload continues where they left
off. Only files listed in the manifest (``/media/clip_XXXX.mp4``) and the page's own static
files are served: nothing is looked up on disk from a request path. Admin endpoints (export,
analysis) exist only when an admin token is set and need ``Authorization: Bearer TOKEN``.
The page routes, JSON errors, security headers and the serving loop are
:mod:`affectmotion.apps.http`'s.
"""

from __future__ import annotations

import hmac
import json
import re
import secrets
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from aiohttp import web

from affectmotion.apps import http
from affectmotion.apps.http import error, in_thread
from affectmotion.apps.study.manifest import MEDIA_DIR, StudyManifest, load_manifest
from affectmotion.apps.study.report import ratings_csv
from affectmotion.apps.study.stats import analyze
from affectmotion.apps.study.storage import Progress, RatingRejected, StudyStore, grid_value
from affectmotion.errors import ConfigError

STATIC_DIR = Path(__file__).with_name("static")
STATIC_FILES = {
    "study.js": "application/javascript",
    "study.css": "text/css",
}
MEDIA_TYPES = {".mp4": "video/mp4", ".gif": "image/gif"}
COOKIE = "am_study"
TOKEN_RE = re.compile(r"^[A-Za-z0-9_-]{16,64}$")
MAX_BODY = 4096
#: New participant sessions one remote address may open per minute (in bursts of as many).
SESSIONS_PER_MINUTE = 60
RATING_KEYS = {"clip_id", "valence", "arousal", "plays", "response_ms"}
STATUS_OF = {
    "unknown_participant": 403,
    "unknown_clip": 404,
    "already_rated": 409,
    "out_of_order": 409,
    "outside_grid": 400,
    "bad_value": 400,
}
CONTENT_SECURITY_POLICY = (
    "default-src 'self'; img-src 'self' data:; media-src 'self'; frame-ancestors 'none'"
)
#: On Ctrl-C, requests in flight (a rating being stored takes milliseconds) get this long to
#: finish before the server stops; aiohttp's default would hold the terminal for 60 s.
STOP_SECONDS = 5.0
_SUSPICIOUS = re.compile(r"(\.\.|%2e|%2f|%5c|\\|%00|\x00)", re.IGNORECASE)


@dataclass(frozen=True)
class Settings:
    """What the handlers need besides the store and the manifest."""

    admin_token: str | None
    rng: np.random.Generator  # draws each participant's clip order
    media: dict[str, Path]  # video file name -> its path; nothing else is served as media
    sessions: http.RateLimiter | None  # new sessions per remote address; None: no limit


STORE = web.AppKey("store", StudyStore)
MANIFEST = web.AppKey("manifest", StudyManifest)
SETTINGS = web.AppKey("settings", Settings)


def refuse(request: web.Request) -> web.Response | None:
    """Refuse traversal-looking paths and bodies announced larger than the limit."""
    if _SUSPICIOUS.search(request.raw_path.split("?", 1)[0]):
        return error(400, "bad_path", "request path contains '..', encoded separators or dots")
    limit = request.app[http.BODY_LIMIT]
    if request.content_length is not None and request.content_length > limit:
        return http.too_large(request)
    return None


def participant_token(request: web.Request) -> str | None:
    token = request.headers.get("X-Participant") or request.cookies.get(COOKIE)
    if token and TOKEN_RE.match(token):
        return token
    return None


def _clip_payload(manifest: StudyManifest, clip_id: str) -> dict[str, str]:
    clip = manifest.by_id()[clip_id]
    media = "image" if clip.video.lower().endswith(".gif") else "video"
    return {"id": clip.clip_id, "url": f"/media/{clip.video}", "media": media}


def _state(manifest: StudyManifest, progress: Progress) -> dict[str, Any]:
    nxt = progress.next_clip
    return {
        "total": len(progress.order),
        "done": progress.done,
        "finished": progress.finished,
        "clip": None if nxt is None else _clip_payload(manifest, nxt),
    }


async def read_json(request: web.Request) -> dict[str, Any] | web.Response:
    """The request's JSON object, or an error response saying what is wrong with the body."""
    if request.content_type != "application/json":
        return error(415, "not_json", "send the body as application/json")
    try:
        body = await request.read()
    except web.HTTPRequestEntityTooLarge:
        return http.too_large(request)
    if len(body) > request.app[http.BODY_LIMIT]:
        return http.too_large(request)

    def no_constants(name: str) -> float:
        raise ValueError(f"{name} is not allowed")

    try:
        data = json.loads(body.decode("utf-8"), parse_constant=no_constants)
    except (UnicodeDecodeError, ValueError, RecursionError):
        return error(400, "bad_json", "request body is not valid JSON")
    if not isinstance(data, dict):
        return error(400, "bad_json", "request body must be a JSON object")
    return data


async def media_file(request: web.Request) -> web.StreamResponse:
    path = request.app[SETTINGS].media.get(request.match_info["name"])
    if path is None:
        return error(404, "not_found", "no such clip video")
    return web.FileResponse(
        path,
        headers={
            "Content-Type": MEDIA_TYPES[path.suffix.lower()],
            "Cache-Control": "private, max-age=3600",
        },
    )


async def create_session(request: web.Request) -> web.StreamResponse:
    """Consent given: register a participant (or return the existing one) and set the cookie."""
    data = await read_json(request)
    if isinstance(data, web.Response):
        return data
    if data.get("consent") is not True or set(data) - {"consent"}:
        return error(400, "no_consent", 'send {"consent": true} to take part')
    store = request.app[STORE]
    manifest = request.app[MANIFEST]
    token = participant_token(request)
    progress = await in_thread(store.progress, token) if token else None
    if progress is None:
        limiter = request.app[SETTINGS].sessions
        wait = limiter.wait(request.remote or "", time.monotonic()) if limiter else 0.0
        if wait > 0:
            per_minute = round(limiter.rate * 60)
            return http.too_many(
                f"too many new sessions from this address (at most {per_minute} a minute); "
                f"try again in {wait:.0f} s",
                wait,
            )
        rng = request.app[SETTINGS].rng
        order = [manifest.clips[i].clip_id for i in rng.permutation(len(manifest.clips))]
        user_agent = request.headers.get("User-Agent")
        token = await in_thread(store.create_participant, order, user_agent)
        progress = await in_thread(store.progress, token)
    response = web.json_response({"token": token, **_state(manifest, progress)})
    response.set_cookie(
        COOKIE, token, httponly=True, samesite="Strict", max_age=60 * 86400, path="/"
    )
    return response


async def get_state(request: web.Request) -> web.StreamResponse:
    """The participant's own progress and next clip (never anyone else's ratings)."""
    token = participant_token(request)
    progress = await in_thread(request.app[STORE].progress, token) if token else None
    if progress is None:
        return error(403, "unknown_participant", "unknown participant; start from the first page")
    return web.json_response(_state(request.app[MANIFEST], progress))


def _opt_int(data: dict[str, Any], key: str, hi: int) -> int | str | None:
    value = data.get(key)
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= hi:
        return f"{key} must be an integer in [0, {hi}]"
    return value


async def post_rating(request: web.Request) -> web.StreamResponse:
    """Store one rating ``{"clip_id", "valence", "arousal"[, "plays", "response_ms"]}``."""
    token = participant_token(request)
    if token is None:
        return error(403, "unknown_participant", "unknown participant; start from the first page")
    data = await read_json(request)
    if isinstance(data, web.Response):
        return data
    extra = set(data) - RATING_KEYS
    if extra:
        return error(400, "bad_field", f"unexpected field(s): {', '.join(sorted(extra))}")
    clip_id = data.get("clip_id")
    if not isinstance(clip_id, str):
        return error(400, "bad_field", "clip_id must be a string")
    values = {}
    for key in ("valence", "arousal"):
        try:  # types first: a 500-digit integer or an object is a 400, never a 500
            values[key] = grid_value(key, data.get(key))
        except RatingRejected as exc:
            return error(STATUS_OF[exc.code], exc.code, exc.message)
    plays = _opt_int(data, "plays", 100000)
    response_ms = _opt_int(data, "response_ms", 7 * 86400 * 1000)
    for v in (plays, response_ms):
        if isinstance(v, str):
            return error(400, "bad_field", v)
    try:
        progress = await in_thread(
            request.app[STORE].add_rating,
            token,
            clip_id,
            values["valence"],
            values["arousal"],
            plays,
            response_ms,
        )
    except RatingRejected as exc:
        return error(STATUS_OF.get(exc.code, 400), exc.code, exc.message)
    return web.json_response(_state(request.app[MANIFEST], progress))


def _admin_ok(request: web.Request) -> bool:
    expected = request.app[SETTINGS].admin_token
    got = request.headers.get("Authorization", "")
    if not expected or not got.startswith("Bearer "):
        return False
    return hmac.compare_digest(got[len("Bearer ") :].encode(), expected.encode())


async def admin_export(request: web.Request) -> web.StreamResponse:
    if not _admin_ok(request):
        return error(401, "unauthorized", "admin token required")
    ratings = await in_thread(request.app[STORE].ratings)
    return web.Response(text=ratings_csv(request.app[MANIFEST], ratings), content_type="text/csv")


async def admin_analysis(request: web.Request) -> web.StreamResponse:
    if not _admin_ok(request):
        return error(401, "unauthorized", "admin token required")
    ratings = await in_thread(request.app[STORE].ratings)
    return web.json_response(analyze(request.app[MANIFEST], ratings))


def create_app(
    study_dir: str | Path,
    db_path: str | Path | None = None,
    *,
    admin_token: str | None = None,
    rng: np.random.Generator | None = None,
    max_body: int = MAX_BODY,
    sessions_per_minute: int = SESSIONS_PER_MINUTE,
) -> web.Application:
    """The questionnaire app for ``study_dir``; the database defaults to ``study.sqlite`` there.
    One remote address may open ``sessions_per_minute`` new participant sessions a minute (0:
    no limit); more get a 429 answer with ``Retry-After``. Behind a reverse proxy every
    participant has the proxy's address: raise the limit there (or set it to 0)."""
    study_dir = Path(study_dir)
    if isinstance(sessions_per_minute, bool) or not (
        isinstance(sessions_per_minute, int) and sessions_per_minute >= 0
    ):
        raise ConfigError(
            f"--sessions-per-minute must be a whole number >= 0 (0: no limit), "
            f"got {sessions_per_minute!r}"
        )
    manifest = load_manifest(study_dir)
    if not manifest.clips:
        raise ConfigError(f"{study_dir}: the study has no clips")
    if admin_token is not None and len(admin_token) < 12:
        raise ConfigError("the admin token must be at least 12 characters long")
    db = Path(db_path) if db_path is not None else study_dir / "study.sqlite"
    store = StudyStore(db, [c.clip_id for c in manifest.clips])
    app = http.create_app(
        STATIC_DIR,
        STATIC_FILES,
        max_body=max_body,
        content_security_policy=CONTENT_SECURITY_POLICY,
        refuse=refuse,
        no_store="/api/",
    )
    app[STORE] = store
    app[MANIFEST] = manifest
    app[SETTINGS] = Settings(
        admin_token=admin_token,
        rng=rng if rng is not None else np.random.default_rng(),
        media={c.video: (study_dir / MEDIA_DIR / c.video).resolve() for c in manifest.clips},
        sessions=http.RateLimiter(sessions_per_minute) if sessions_per_minute else None,
    )
    app.router.add_get("/media/{name}", media_file)
    app.router.add_post("/api/session", create_session)
    app.router.add_get("/api/state", get_state)
    app.router.add_post("/api/rating", post_rating)
    if admin_token:
        app.router.add_get("/api/admin/ratings.csv", admin_export)
        app.router.add_get("/api/admin/analysis.json", admin_analysis)

    async def close_store(app: web.Application) -> None:
        store.close()

    app.on_cleanup.append(close_store)
    return app


def run_server(
    study_dir: str | Path,
    db_path: str | Path | None = None,
    *,
    host: str = "127.0.0.1",
    port: int = 8765,
    admin_token: str | None = None,
    seed: int | None = None,
    sessions_per_minute: int = SESSIONS_PER_MINUTE,
) -> None:
    """Serve the questionnaire until interrupted (Ctrl-C, or SIGTERM from a service manager:
    both stop it cleanly, the database closed); port 0 picks a free port, printed at start."""
    if admin_token == "random":
        admin_token = secrets.token_urlsafe(18)
    app = create_app(
        study_dir,
        db_path,
        admin_token=admin_token,
        rng=np.random.default_rng(seed),
        sessions_per_minute=sessions_per_minute,
    )

    def ready(url: str) -> None:
        print(f"serving study ({len(app[MANIFEST].clips)} clips) on {url}", flush=True)
        print(f"database: {app[STORE].path}", flush=True)
        if host not in ("127.0.0.1", "localhost", "::1"):
            print(
                f"note: listening on {host}: anyone who can reach this address can take "
                "part; serve over HTTPS (a reverse proxy) for a public study",
                file=sys.stderr,
            )
        if admin_token:
            print(
                f"admin endpoints: /api/admin/ratings.csv /api/admin/analysis.json "
                f"(Authorization: Bearer {admin_token})",
                flush=True,
            )

    http.serve(
        app, host, port, ready=ready, stop_seconds=STOP_SECONDS, stopped="study server stopped"
    )
