"""docs/protocol.md against the real server: ``affectmotion serve`` runs as a subprocess with the
shipped moda-positions model, ``examples/live_client.py`` (the client the page documents) talks
to it, and every message type, error code, hello key and limit the code has is in the page."""

from __future__ import annotations

import contextlib
import json
import math
import re
import subprocess
import sys
from collections.abc import Iterator
from itertools import pairwise
from pathlib import Path

from _serve import serving as serve_subprocess
from affectmotion.apps.web import protocol, session

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "protocol.md"
EXAMPLE = ROOT / "examples" / "live_client.py"
WEB = ROOT / "src" / "affectmotion" / "apps" / "web"


@contextlib.contextmanager
def serving() -> Iterator[str]:
    """``affectmotion serve`` with the shipped moda-positions model; yields its WebSocket URL."""
    with serve_subprocess("moda-positions") as url:
        yield url.replace("http://", "ws://") + "ws"


def test_the_documented_client_runs_against_the_real_server() -> None:
    with serving() as url:
        cmd = [sys.executable, str(EXAMPLE), url, "--frames", "45", "--json"]
        cmd += ["--valence", "0.8", "--arousal", "0.6"]
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    out = json.loads(done.stdout)
    hello = out["hello"]
    assert hello["type"] == "hello" and hello["protocol"] == protocol.PROTOCOL_VERSION
    P = len(hello["names"])
    assert P == 34 and len(hello["parents"]) == P and out["bones"] == 33
    assert all(-1 <= p < j for j, p in enumerate(hello["parents"]))  # parents first
    frames = out["frames"]  # [frame, valence, arousal, step_ms, root x, y, z]
    numbers = [f[0] for f in frames]
    assert len(frames) == 45 and numbers[0] == 0 and numbers == sorted(set(numbers))
    # the header's affect follows the asked one (1.5 units a second) and never overshoots
    v = [f[1] for f in frames]
    assert v[-1] > v[0] and max(v) <= 0.8 + 1e-6 and all(b >= a for a, b in pairwise(v))
    # the root is a world position that walks: about 1.5 s of walking moves it
    walked = math.dist(frames[0][4:7:2], frames[-1][4:7:2])
    assert walked > 0.1 * hello["height"], walked
    assert all(hello["ground"] - 1 <= f[5] <= hello["ground"] + hello["height"] for f in frames)
    acks = [t for t in out["texts"] if t["type"] == "ack"]
    assert acks[0] == {"type": "ack", "valence": 0.8, "arousal": 0.6, "clamped": False}
    pong = next(t for t in out["texts"] if t["type"] == "pong")
    assert pong["id"] == "hello-from-the-example" and pong["clients"] == 1
    assert out["errors"] == ["bad_type"]  # the malformed message, and the connection went on
    doc = DOC.read_text()
    for key in hello:  # every key the server sends is documented
        assert f"`{key}`" in doc, key


def test_the_page_covers_every_message_code_and_limit() -> None:
    doc = DOC.read_text()
    for kind in (*protocol.MESSAGE_TYPES, "hello", "ack", "pong", "notice", "error"):
        assert f'"type": "{kind}"' in doc, kind
    sources = "".join((WEB / name).read_text() for name in ("protocol.py", "server.py"))
    codes = set(re.findall(r'ProtocolError\(\s*"(\w+)"', sources)) | {"full"}
    assert {"bad_json", "bad_type", "unknown_type", "binary", "no_tempo"} <= codes
    for code in sorted(codes):
        assert f"`{code}`" in doc, code
    assert protocol.FRAME_HEADER.format == "<Ifff" and protocol.FRAME_HEADER.size == 16
    assert '"<Ifff"' in doc and "16 + 12 * P" in doc
    limits = {
        "4096 bytes": protocol.MAX_MESSAGE_BYTES == 4096,
        "`[-3, 3]`": protocol.AFFECT_LIMIT == 3.0,
        "`[-4, 4]`": protocol.TEMPO_LIMIT == 4.0,
        "64 characters": protocol.MAX_PING_ID == 64,
        "newest 8": session.OUTBOX_FRAMES == 8,
        "1.5 units a second": session.AFFECT_RATE == 1.5,
    }
    for text, true in limits.items():
        assert text in doc and true, text
