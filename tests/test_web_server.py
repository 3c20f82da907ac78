"""The live viewer's server on 127.0.0.1 with real WebSocket and HTTP clients (aiohttp).

Frames stream at the hub's rate, several clients get their own agents, steering changes what
is streamed, and nothing a client sends (garbage, NaN, huge values, binary, oversized frames,
abrupt disconnects) takes the server down or disturbs the other clients (floods:
tests/test_web_budget.py).
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import math
import time
from collections.abc import AsyncIterator
from pathlib import Path

import aiohttp
import numpy as np
import pytest
from aiohttp import web

from affectmotion.apps.web import protocol
from affectmotion.apps.web.server import create_app
from affectmotion.apps.web.session import Hub
from affectmotion.mocap.bvh import read_bvh
from affectmotion.model.checkpoint import load_checkpoint
from test_web_model import web_model_path

FPS = 30.0


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory, data_root):
    return load_checkpoint(web_model_path(tmp_path_factory, data_root))


@contextlib.asynccontextmanager
async def serving(hub: Hub, **kwargs) -> AsyncIterator[str]:
    """Run the app on 127.0.0.1 with a free port; yields the base URL."""
    runner = web.AppRunner(create_app(hub, **kwargs), access_log=None, shutdown_timeout=0.5)
    await runner.setup()
    site = web.TCPSite(runner, "127.0.0.1", 0)
    await site.start()
    port = runner.addresses[0][1]
    try:
        yield f"http://127.0.0.1:{port}"
    finally:
        await runner.cleanup()


async def hello_of(ws: aiohttp.ClientWebSocketResponse) -> dict:
    msg = await ws.receive(timeout=10)
    assert msg.type == aiohttp.WSMsgType.TEXT
    hello = json.loads(msg.data)
    assert hello["type"] == "hello"
    return hello


async def two_clients(
    http: aiohttp.ClientSession, url: str
) -> tuple[aiohttp.ClientWebSocketResponse, aiohttp.ClientWebSocketResponse]:
    """A bystander and a second client connected to the live server at ``url``, each past its
    hello."""
    clients = []
    for _ in range(2):
        ws = await http.ws_connect(url + "/ws")
        await hello_of(ws)
        clients.append(ws)
    return clients[0], clients[1]


async def collect(
    ws: aiohttp.ClientWebSocketResponse, n_frames: int, timeout: float = 20.0
) -> tuple[list[tuple], list[dict]]:
    """Read until ``n_frames`` binary frames arrived: (frames, text messages)."""
    frames, texts = [], []
    deadline = time.monotonic() + timeout
    while len(frames) < n_frames:
        msg = await ws.receive(timeout=max(deadline - time.monotonic(), 0.01))
        if msg.type == aiohttp.WSMsgType.BINARY:
            frames.append((*protocol.decode_frame(msg.data), time.monotonic()))
        elif msg.type == aiohttp.WSMsgType.TEXT:
            texts.append(json.loads(msg.data))
        else:
            raise AssertionError(f"connection ended: {msg.type} {msg.data!r}")
    return frames, texts


async def texts_until(ws, pred, timeout: float = 10.0) -> dict:
    """Skip frames until a text message satisfying ``pred`` arrives."""
    deadline = time.monotonic() + timeout
    while True:
        msg = await ws.receive(timeout=max(deadline - time.monotonic(), 0.01))
        if msg.type == aiohttp.WSMsgType.TEXT:
            obj = json.loads(msg.data)
            if pred(obj):
                return obj
        elif msg.type != aiohttp.WSMsgType.BINARY:
            raise AssertionError(f"connection ended: {msg.type}")


def run(coro):
    return asyncio.run(coro)


def test_stream_hello_and_frames(checkpoint) -> None:
    async def main() -> None:
        hub = Hub(checkpoint, fps=FPS, seed=1)
        async with serving(hub) as url, aiohttp.ClientSession() as http:
            async with http.ws_connect(url + "/ws") as ws:
                hello = await hello_of(ws)
                P = len(hello["names"])
                assert len(hello["parents"]) == P and hello["fps"] == FPS
                assert hello["names"][hello["root"]] == "Hips"
                assert hello["hidden"] == [hello["names"].index("joint_Root")]
                frames, _ = await collect(ws, 60)
            status = await (await http.get(url + "/api/status")).json()
        idx = [f[0] for f in frames]
        assert idx == sorted(idx) and len(set(idx)) == len(idx)
        pos = np.stack([f[4] for f in frames])
        assert pos.shape == (60, P, 3) and np.isfinite(pos).all()
        # the figure moves, and its height matches the hello's
        root = pos[:, hello["root"]]
        assert np.linalg.norm(root[-1] - root[0]) > 10.0  # cm in ~2 s of walking
        height = np.ptp(pos[:, :, 1], axis=1).mean()
        assert abs(height - hello["height"]) < 0.25 * hello["height"]
        # received rate: the last 40 frames in about 40 / FPS seconds
        span = frames[-1][5] - frames[-41][5]
        assert 40 / FPS * 0.7 < span < 40 / FPS * 1.5
        assert status["ticks"] > 0 and status["fps"] == FPS

    run(main())


def test_clients_have_their_own_agents_and_steering(checkpoint) -> None:
    async def main() -> None:
        hub = Hub(checkpoint, fps=FPS, seed=2)
        async with serving(hub) as url, aiohttp.ClientSession() as http:
            a = await http.ws_connect(url + "/ws")
            b = await http.ws_connect(url + "/ws")
            ha, hb = await hello_of(a), await hello_of(b)
            assert ha["session"] != hb["session"]
            status = await (await http.get(url + "/api/status")).json()
            assert status["clients"] == 2
            await a.send_str(json.dumps({"type": "affect", "valence": 0.5, "arousal": 9}))
            ack = await texts_until(a, lambda m: m["type"] == "ack")
            assert ack["arousal"] == protocol.AFFECT_LIMIT and ack["clamped"] is True
            fa, _ = await collect(a, 90)
            fb, _ = await collect(b, 10)
            # a's frames come to report the commanded state (ramped), b's stay neutral
            assert fa[-1][1] == pytest.approx(0.5) and fa[-1][2] == pytest.approx(3.0)
            assert fb[-1][1] == 0.0 and fb[-1][2] == 0.0
            assert not np.allclose(fa[-1][4], fb[-1][4])
            # pause stops a's frames, b keeps streaming
            await a.send_str(json.dumps({"type": "pause", "paused": True}))
            await texts_until(a, lambda m: m.get("paused") is True)
            await asyncio.sleep(0.3)
            last = fa[-1]
            while True:  # drain frames sent before the pause took effect
                try:
                    msg = await a.receive(timeout=0.2)
                except TimeoutError:
                    break
                assert msg.type in (aiohttp.WSMsgType.BINARY, aiohttp.WSMsgType.TEXT)
                if msg.type == aiohttp.WSMsgType.BINARY:
                    last = protocol.decode_frame(msg.data)
            fb2, _ = await collect(b, 15)
            with pytest.raises(TimeoutError):
                await a.receive(timeout=0.4)
            assert len(fb2) == 15
            # resume: frames go on from where the figure stood, numbered on
            await a.send_str(json.dumps({"type": "pause", "paused": False}))
            fa2, _ = await collect(a, 3)
            assert fa2[0][0] == last[0] + 1
            root = ha["root"]
            gap = np.linalg.norm(fa2[0][4][root, [0, 2]] - last[4][root, [0, 2]])
            assert gap < 0.25 * ha["height"]
            # reset: a notice, frames continue
            await b.send_str(json.dumps({"type": "reset"}))
            notice = await texts_until(b, lambda m: m["type"] == "notice")
            assert "reset" in notice["message"]
            await collect(b, 5)
            await b.send_str(json.dumps({"type": "ping", "id": "x1"}))
            pong = await texts_until(b, lambda m: m["type"] == "pong")
            assert pong["id"] == "x1" and pong["clients"] == 2
            await a.close()
            await b.close()

    run(main())


MALFORMED_TEXT = [
    "not json at all",
    "{",
    "null",
    "[]",
    "42",
    '{"type": null}',
    '{"type": "affect"}',
    '{"type": "affect", "valence": NaN, "arousal": 0}',
    '{"type": "affect", "valence": Infinity, "arousal": -Infinity}',
    '{"type": "affect", "valence": "high", "arousal": 0}',
    '{"type": "affect", "valence": {"x": 1}, "arousal": 0}',
    '{"type": "affect", "valence": true, "arousal": false}',
    '{"type": "teleport", "x": 1}',
    '{"type": "pause", "paused": 1}',
    "[" * 1500 + "]" * 1500,
    '{"type": "reset", "pad": "' + "x" * 20000 + '"}',  # above the protocol limit
    "\ud7ff\u0000\u0001 control characters",
]


def test_malformed_messages_never_break_the_server(checkpoint) -> None:
    async def main() -> None:
        hub = Hub(checkpoint, fps=FPS, seed=3)
        async with serving(hub) as url, aiohttp.ClientSession() as http:
            bystander, ws = await two_clients(http, url)
            for text in MALFORMED_TEXT:
                await ws.send_str(text)
            await ws.send_bytes(bytes(range(256)) * 4)
            await ws.send_bytes(b"")
            errors = []
            while len(errors) < len(MALFORMED_TEXT) + 2:
                errors.append(await texts_until(ws, lambda m: m["type"] == "error"))
            codes = {e["code"] for e in errors}
            assert {"bad_json", "bad_number", "bad_type", "unknown_type", "binary"} <= codes
            assert "too_large" in codes
            # huge values are clamped, the connection keeps streaming with them
            await ws.send_str('{"type": "affect", "valence": -1e308, "arousal": 1e308}')
            ack = await texts_until(ws, lambda m: m["type"] == "ack")
            assert (ack["valence"], ack["arousal"]) == (-3.0, 3.0)
            frames, _ = await collect(ws, 100)
            assert np.isfinite(np.stack([f[4] for f in frames])).all()
            assert frames[-1][1] == pytest.approx(-3.0) and frames[-1][2] == pytest.approx(3.0)
            # a flood of garbage: answered until the client's allowance of malformed messages
            # is spent, then that connection is closed with the reason (tests/test_web_budget)
            with contextlib.suppress(ConnectionError):
                for _ in range(1500):  # more than FLOOD_SECONDS of its rate
                    await ws.send_str("garbage")
            while not ws.closed:
                await ws.receive(timeout=10)
            assert ws.close_code == aiohttp.WSCloseCode.POLICY_VIOLATION
            await collect(bystander, 10)
            # a frame above the hard limit closes only that connection
            ws = await http.ws_connect(url + "/ws")
            await hello_of(ws)
            await ws.send_str("x" * (2 * 1024 * 1024))
            deadline = time.monotonic() + 10
            while time.monotonic() < deadline:
                msg = await ws.receive(timeout=10)
                if msg.type in (aiohttp.WSMsgType.CLOSE, aiohttp.WSMsgType.CLOSED):
                    break
            assert ws.closed
            assert ws.close_code == aiohttp.WSCloseCode.MESSAGE_TOO_BIG
            frames, _ = await collect(bystander, 30)
            assert len(frames) == 30
            await bystander.close()
            status = await (await http.get(url + "/api/status")).json()
            assert status["clients"] == 0

    run(main())


def test_abrupt_disconnects_and_capacity(checkpoint) -> None:
    async def main() -> None:
        hub = Hub(checkpoint, fps=FPS, seed=4, max_clients=3)
        async with serving(hub) as url:
            for _ in range(3):  # connections dropped without a closing handshake
                http = aiohttp.ClientSession()
                wss = [await http.ws_connect(url + "/ws") for _ in range(3)]
                for w in wss:
                    await hello_of(w)
                await wss[0].send_str('{"type": "affect", "valence": 1, "arousal": 1}')
                for w in wss:
                    transport = w._response.connection.transport  # the raw socket
                    transport.abort()
                await http.close()
            deadline = time.monotonic() + 5
            while len(hub) and time.monotonic() < deadline:
                await asyncio.sleep(0.05)
            assert len(hub) == 0
            async with aiohttp.ClientSession() as http:
                wss = [await http.ws_connect(url + "/ws") for _ in range(3)]
                for w in wss:
                    await hello_of(w)
                extra = await http.ws_connect(url + "/ws")
                msg = await extra.receive(timeout=5)
                assert json.loads(msg.data)["code"] == "full"
                msg = await extra.receive(timeout=5)
                assert msg.type == aiohttp.WSMsgType.CLOSE
                frames, _ = await collect(wss[2], 20)
                assert len(frames) == 20

    run(main())


def test_bvh_upload(checkpoint, data_root: Path) -> None:
    path = data_root / "bandai/dataset-1/data/dataset-1_walk_happy_001.bvh"
    raw = path.read_bytes()

    async def main() -> None:
        hub = Hub(checkpoint, fps=FPS, seed=5)
        async with serving(hub, max_upload=len(raw) + 10) as url, aiohttp.ClientSession() as http:
            r = await http.post(url + "/api/bvh", data=raw, headers={"X-Filename": path.name})
            assert r.status == 200
            body = await r.json()
            bad = await http.post(
                url + "/api/bvh", data=raw[: len(raw) // 3], headers={"X-Filename": "cut.bvh"}
            )
            bad_body = await bad.json()
            garbage = await http.post(url + "/api/bvh", data=b"\x00\x01binary" * 100)
            empty = await http.post(url + "/api/bvh", data=b"")
            big = await http.post(url + "/api/bvh", data=raw + b" " * 100)
            page = await http.get(url + "/")
            js = await http.get(url + "/static/app.js")
            missing = await http.get(url + "/static/secret.py")
            return (
                body,
                bad.status,
                bad_body,
                garbage.status,
                empty.status,
                big.status,
                (
                    page.status,
                    page.headers.get("Content-Security-Policy", ""),
                    await page.text(),
                    js.status,
                    missing.status,
                ),
            )

    body, bad_status, bad_body, garbage, empty, big, pages = run(main())
    import base64

    motion = read_bvh(path)
    pos = np.frombuffer(base64.b64decode(body["positions"]), dtype="<f4")
    pos = pos.reshape(body["frames"], len(body["names"]), 3)
    np.testing.assert_allclose(pos, motion.positions(True), rtol=1e-5, atol=1e-3)
    assert body["name"] == path.stem and math.isclose(body["fps"], 30.0, rel_tol=1e-3)
    assert bad_status == 400 and "cut.bvh" in bad_body["message"]
    assert garbage == 400 and empty == 400 and big == 413
    page_status, csp, html, js_status, missing_status = pages
    assert page_status == 200 and "default-src 'self'" in csp and 'id="pad"' in html
    assert js_status == 200 and missing_status == 404


def test_an_agent_that_leaves_the_models_range_is_reset(checkpoint) -> None:
    """Without the range guard the small test model diverges far outside its training states
    (here +3, +3, where its root flies off within a second); the hub notices, resets that agent,
    and streaming goes on with finite frames back near the origin."""

    async def main() -> None:
        hub = Hub(checkpoint, fps=FPS, seed=6, guard=None)
        async with serving(hub) as url, aiohttp.ClientSession() as http:
            ws = await http.ws_connect(url + "/ws")
            hello = await hello_of(ws)
            await ws.send_str(json.dumps({"type": "affect", "valence": 3, "arousal": 3}))
            notice = await texts_until(ws, lambda m: m["type"] == "notice", timeout=20)
            assert "range" in notice["message"] and notice["code"] == "reset"
            await ws.send_str(json.dumps({"type": "affect", "valence": 0, "arousal": -1}))
            frames, _ = await collect(ws, 10)
            pos = np.stack([f[4] for f in frames])
            assert np.isfinite(pos).all()
            root = pos[:, hello["root"]]
            assert np.abs(root[:, [0, 2]]).max() < 3 * hello["height"]
            assert np.abs(root[:, 1] - hub.root_height).max() < hello["height"]
            await ws.close()

    run(main())


def test_a_tempo_message_to_a_model_without_tempo_is_refused(checkpoint) -> None:
    from affectmotion.apps.web.server import handle_text

    hub = Hub(checkpoint, fps=FPS, seed=1)
    assert not hub.has_tempo
    session = hub.join()
    assert hub.hello(session)["tempo"] is None
    with pytest.raises(protocol.ProtocolError) as info:
        handle_text(session, hub, '{"type": "tempo", "tempo": 1}')
    assert info.value.code == "no_tempo" and session.tempo_target is None


def test_a_movement_model_moves_and_turns_as_a_client_asks() -> None:
    """The shipped bandai-locomotion model served: a client names walk-back, then run, and
    turns; the acks, the hello and the streamed root say so."""
    from affectmotion.pretrained import model_path

    ckpt = load_checkpoint(model_path("bandai-locomotion"))

    def facing_velocity(frames, names) -> tuple[float, float]:
        """(speed along where the hips face, travel heading change in degrees) over frames."""
        pos = np.array([f[4] for f in frames], np.float64)
        l, r = names.index("UpperLeg_L"), names.index("UpperLeg_R")
        across = (pos[:, l] - pos[:, r]).mean(axis=0)
        forward = np.array([-across[2], across[0]]) / np.hypot(across[0], across[2])
        root = pos[:, names.index("Hips")][:, [0, 2]]
        v = np.diff(root, axis=0).mean(axis=0) * FPS
        half = len(root) // 2
        d0, d1 = root[half] - root[0], root[-1] - root[half]
        turned = np.degrees(np.arctan2(d1[0], d1[1]) - np.arctan2(d0[0], d0[1]))
        return float(v @ forward), float((turned + 180) % 360 - 180)

    async def main() -> None:
        hub = Hub(ckpt, fps=FPS, seed=4)
        async with serving(hub) as url, aiohttp.ClientSession() as http:
            ws = await http.ws_connect(url + "/ws")
            hello = await hello_of(ws)
            assert hello["movements"] == list(hub.movements) and "walk-back" in hello["movements"]
            assert hello["movement"] == "walk" and hello["turn"] is None
            assert hello["limits"]["turn"] == protocol.TURN_LIMIT
            names = hello["names"]
            walk, _ = await collect(ws, 60)
            await ws.send_str(json.dumps({"type": "movement", "movement": "walk-back"}))
            ack = await texts_until(ws, lambda m: m["type"] == "ack")
            assert ack == {"type": "ack", "movement": "walk-back"}
            await collect(ws, 45)  # the blend, then the new gait
            back, _ = await collect(ws, 60)
            forward = [facing_velocity(f, names)[0] for f in (walk, back)]
            print(
                f"speed along the hips' facing: walk {forward[0]:.0f}, walk-back {forward[1]:.0f}"
            )
            assert forward[0] > 40 and forward[1] < -30, forward
            await ws.send_str(json.dumps({"type": "movement", "movement": "fly"}))
            err = await texts_until(ws, lambda m: m["type"] == "error")
            assert err["code"] == "bad_movement" and "walk-back" in err["message"]
            await ws.send_str(json.dumps({"type": "movement", "movement": None}))
            ack = await texts_until(ws, lambda m: m["type"] == "ack")
            assert ack["movement"] == "walk"
            await ws.send_str(json.dumps({"type": "turn", "turn": 90}))
            ack = await texts_until(ws, lambda m: m["type"] == "ack")
            assert ack == {"type": "ack", "turn": 90.0, "clamped": False}
            await collect(ws, 45)
            turning, _ = await collect(ws, 60)
            _, turned = facing_velocity(turning, names)
            print(f"travel turned {turned:.0f} degrees in 1 s at 90 degrees/s")
            assert turned > 30, turned  # + turns left: the path bends left (~90 deg in 2 s)
            await ws.close()

    run(main())


def test_a_movement_message_to_a_model_without_movements_is_refused(checkpoint) -> None:
    from affectmotion.apps.web.server import handle_text

    hub = Hub(checkpoint, fps=FPS, seed=1)
    session = hub.join()
    hello = hub.hello(session)
    assert hub.movements == () and hello["movements"] is None and hello["movement"] is None
    with pytest.raises(protocol.ProtocolError) as info:
        handle_text(session, hub, '{"type": "movement", "movement": "run"}')
    assert info.value.code == "no_movement" and session.movement is None
    # every model can be turned
    assert handle_text(session, hub, '{"type": "turn", "turn": -500}')["clamped"] is True
    assert session.turn == -protocol.TURN_LIMIT
