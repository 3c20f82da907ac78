"""Helpers for the study tests: tiny real studies (real MP4/GIF files written with imageio)
and a real study server, run as the ``affectmotion study serve`` command in a subprocess.
"""

from __future__ import annotations

import json
import os
import queue
import signal
import sqlite3
import subprocess
import sys
import threading
import urllib.error
import urllib.request
from pathlib import Path
from typing import Any

import imageio.v2 as imageio
import numpy as np

from affectmotion.apps.study.manifest import MEDIA_DIR, StudyClip, StudyManifest, save_manifest
from affectmotion.apps.study.storage import hash_token

ADMIN_TOKEN = "test-admin-token-0123456789"


def tiny_frames(seed: int, n: int = 6, size: int = 32) -> list[np.ndarray]:
    """A few frames of a moving square (real pixels, so the videos decode to something)."""
    rng = np.random.default_rng(seed)
    colour = rng.integers(40, 255, size=3, dtype=np.uint8)
    frames = []
    for k in range(n):
        img = np.full((size, size, 3), 255, np.uint8)
        x = (4 * k) % (size - 8)
        img[10:18, x : x + 8] = colour
        frames.append(img)
    return frames


def write_tiny_video(path: Path, seed: int) -> Path:
    frames = tiny_frames(seed)
    if path.suffix == ".gif":
        imageio.mimsave(path, frames, duration=0.1, loop=0)
    else:
        imageio.mimsave(
            path, frames, fps=10, codec="libx264", pixelformat="yuv420p", macro_block_size=16
        )
    return path


def make_study(
    root: Path,
    levels: list[tuple[str, float, float]] | None = None,
    fmt: str = "mp4",
) -> StudyManifest:
    """A study folder with one tiny real video per (kind, valence, arousal) in ``levels``."""
    if levels is None:
        levels = [
            ("recorded", 1.0, 1.0),
            ("recorded", -1.0, -1.0),
            ("recorded", 0.0, 0.0),
            ("generated", 1.0, 1.0),
            ("generated", -1.0, -1.0),
            ("generated", 0.0, 0.0),
        ]
    media = root / MEDIA_DIR
    media.mkdir(parents=True, exist_ok=True)
    ids = [f"clip_{n:04d}" for n in np.random.default_rng(7).choice(10000, len(levels), False)]
    clips = []
    for k, ((kind, v, a), cid) in enumerate(zip(levels, ids, strict=True)):
        video = f"{cid}.{fmt}"
        write_tiny_video(media / video, seed=k)
        clips.append(StudyClip(cid, video, kind, v, a, f"/data/secret/{kind}_{k}.bvh"))
    manifest = StudyManifest(clips=sorted(clips, key=lambda c: c.clip_id))
    save_manifest(root, manifest)
    return manifest


class ServerProcess:
    """``affectmotion study serve STUDY --port 0`` on 127.0.0.1 in a subprocess."""

    def __init__(
        self,
        study_dir: Path,
        db: Path,
        seed: int = 1,
        admin: str | None = ADMIN_TOKEN,
        extra: tuple[str, ...] = (),
    ):
        cmd = [
            sys.executable,
            "-m",
            "affectmotion.cli",
            "study",
            "serve",
            str(study_dir),
            "--db",
            str(db),
            "--host",
            "127.0.0.1",
            "--port",
            "0",
            "--seed",
            str(seed),
        ]
        if admin:
            cmd += ["--admin-token", admin]
        cmd += list(extra)
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        self.db = db
        self.proc = subprocess.Popen(
            cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env
        )
        lines: queue.Queue[str] = queue.Queue()

        def pump() -> None:
            assert self.proc.stdout is not None
            for line in self.proc.stdout:
                lines.put(line)

        threading.Thread(target=pump, daemon=True).start()
        self.output: list[str] = []
        self.url = ""
        for _ in range(200):  # bounded wait for the "serving ... on http://..." line
            try:
                line = lines.get(timeout=0.25)
            except queue.Empty:
                if self.proc.poll() is not None:
                    break
                continue
            self.output.append(line)
            if line.startswith("serving study"):
                self.url = line.rsplit(" ", 1)[-1].strip().rstrip("/")
                break
        if not self.url:
            self.stop()
            raise RuntimeError("study server did not start:\n" + "".join(self.output))
        self.host, port = self.url.removeprefix("http://").split(":")
        self.port = int(port)

    def stop(self) -> None:
        # SIGTERM, not SIGINT: a test run started in the background (``cmd &`` in a script)
        # passes SIGINT on ignored, and the server would never see it
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=10)


def request(
    url: str,
    method: str = "GET",
    body: Any = None,
    token: str | None = None,
    headers: dict[str, str] | None = None,
    raw: bytes | None = None,
) -> tuple[int, Any, dict[str, str]]:
    """One real HTTP request with urllib; returns (status, parsed JSON or bytes, headers)."""
    h = dict(headers or {})
    data = raw
    if body is not None:
        data = json.dumps(body).encode()
        h.setdefault("Content-Type", "application/json")
    if token:
        h["X-Participant"] = token
    req = urllib.request.Request(url, data=data, method=method, headers=h)
    try:
        with urllib.request.urlopen(req, timeout=30) as resp:
            status, payload, hdrs = resp.status, resp.read(), dict(resp.headers)
    except urllib.error.HTTPError as exc:
        status, payload, hdrs = exc.code, exc.read(), dict(exc.headers)
    if hdrs.get("Content-Type", "").startswith("application/json"):
        return status, json.loads(payload), hdrs
    return status, payload, hdrs


def db_rows(db: Path, sql: str, args: tuple = ()) -> list[tuple]:
    con = sqlite3.connect(db, timeout=10)
    try:
        return con.execute(sql, args).fetchall()
    finally:
        con.close()


def ratings_of(db: Path, token: str) -> list[tuple[str, int, float, float]]:
    """(clip_id, position, valence, arousal) of the participant holding ``token``."""
    return db_rows(
        db,
        "SELECT r.clip_id, r.position, r.valence, r.arousal FROM ratings r "
        "JOIN participants p ON p.id = r.participant_id WHERE p.token_hash = ? "
        "ORDER BY r.position",
        (hash_token(token),),
    )


def count_ratings(db: Path) -> int:
    return db_rows(db, "SELECT COUNT(*) FROM ratings")[0][0]


def prepare_argv(
    clips: list[Path], labels: Path, out: Path, max_seconds: str, seed: int
) -> list[str]:
    """``affectmotion study prepare`` of ``clips`` with a label CSV, cut to ``max_seconds``."""
    argv = ["study", "prepare", "--clips", *map(str, clips), "--labels", str(labels)]
    return [*argv, "--out", str(out), "--max-seconds", max_seconds, "--seed", str(seed)]
