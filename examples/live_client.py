"""A minimal client of ``affectmotion serve``'s live WebSocket protocol (docs/protocol.md).

What a game-engine integration does, in plain Python with aiohttp's WebSocket client and the
standard library only: connect, read the ``hello`` (the skeleton: point names and parents, the
frame rate, the figure's height), steer the agent with an ``affect`` message, decode the binary
frames (a 16-byte header, then x, y, z float32 per point) and drive a skeleton with them.

    affectmotion serve --port 8766 &
    python examples/live_client.py ws://127.0.0.1:8766/ws --valence 0.8 --arousal 0.6

It prints one line per frame (frame number, the affect the agent walks at, the root point's
position); ``--json`` prints one JSON summary at the end instead, which the project's test of
this document reads.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import math
import struct
import sys

import aiohttp

#: The binary frame: little-endian uint32 frame, float32 valence, arousal, step_ms ...
HEADER = struct.Struct("<Ifff")
#: ... then one x, y, z float32 triple per point, in the order of hello["names"].
POINT = struct.Struct("<3f")


def decode_frame(data: bytes, n_points: int) -> tuple[int, float, float, float, list[tuple]]:
    """One binary message -> (frame, valence, arousal, step_ms, [(x, y, z), ...])."""
    if len(data) != HEADER.size + n_points * POINT.size:
        raise ValueError(f"a frame of {len(data)} bytes, expected {n_points} points")
    frame, valence, arousal, step_ms = HEADER.unpack_from(data)
    points = list(POINT.iter_unpack(data[HEADER.size :]))
    return frame, valence, arousal, step_ms, points


def bones(hello: dict) -> list[tuple[str, str]]:
    """(parent, child) name pairs to draw or to map onto an engine's bones; hidden points (a
    static BVH root at the origin) are not part of the figure."""
    names, parents, hidden = hello["names"], hello["parents"], set(hello["hidden"])
    return [
        (names[p], names[j])
        for j, p in enumerate(parents)
        if p >= 0 and j not in hidden and p not in hidden
    ]


async def run(url: str, frames: int, valence: float, arousal: float, quiet: bool) -> dict:
    summary: dict = {"frames": [], "texts": [], "errors": []}
    async with aiohttp.ClientSession() as http, http.ws_connect(url) as ws:
        # 1. the hello: the skeleton and the frame rate, once, before any frame
        hello = json.loads(await ws.receive_str(timeout=30))
        assert hello["type"] == "hello", hello
        n_points = len(hello["names"])
        summary["hello"] = hello
        summary["bones"] = len(bones(hello))
        # 2. steer: valence and arousal in [-1, 1] (beyond exaggerates, clamped at +-3)
        await ws.send_str(json.dumps({"type": "affect", "valence": valence, "arousal": arousal}))
        await ws.send_str(json.dumps({"type": "ping", "id": "hello-from-the-example"}))
        # a malformed message is answered with an error; the connection stays open
        await ws.send_str(json.dumps({"type": "affect", "valence": "high", "arousal": 0}))
        # 3. frames: one binary message per tick (1 / fps seconds)
        while len(summary["frames"]) < frames:
            msg = await ws.receive(timeout=30)
            if msg.type == aiohttp.WSMsgType.BINARY:
                frame, v, a, step_ms, points = decode_frame(msg.data, n_points)
                root = points[hello["root"]]
                summary["frames"].append([frame, v, a, step_ms, *root])
                if not all(math.isfinite(c) for p in points for c in p):
                    raise RuntimeError(f"frame {frame} has non-finite positions")
                if not quiet:
                    print(f"frame {frame:5d}  v={v:+.2f} a={a:+.2f}  root {root}")
                # a game engine sets its bones from `points` here (see docs/protocol.md)
            elif msg.type == aiohttp.WSMsgType.TEXT:
                reply = json.loads(msg.data)
                summary["texts"].append(reply)
                if reply["type"] == "error":
                    summary["errors"].append(reply["code"])
                if not quiet:
                    print(f"server: {msg.data}")
            else:  # CLOSE, CLOSED, ERROR: the server ended the connection
                raise RuntimeError(f"connection ended: {msg.type.name} {msg.data} {msg.extra}")
    return summary


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("url", help="the server's WebSocket, e.g. ws://127.0.0.1:8766/ws")
    p.add_argument("--frames", type=int, default=90, help="frames to read (90)")
    p.add_argument("--valence", type=float, default=0.8)
    p.add_argument("--arousal", type=float, default=0.6)
    p.add_argument("--json", action="store_true", help="print one JSON summary, not each frame")
    args = p.parse_args(argv)
    summary = asyncio.run(run(args.url, args.frames, args.valence, args.arousal, args.json))
    if args.json:
        json.dump(summary, sys.stdout)
        print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
