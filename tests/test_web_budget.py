"""Each live-viewer client's own message budget: a well-behaved client is never limited, a
flooding one has its excess dropped unread, its socket read no faster than its rate, and is
closed (1008, with the reason) if it goes on, its agent held out of the crowd meanwhile; the
other clients keep their frame rate. And
``/api/bvh`` turns the parser's refusal of an absurd frame time into a 400 with the message."""

from __future__ import annotations

import asyncio
import base64
import contextlib
import json
import os
import socket
import threading
import time

import aiohttp
import pytest

from affectmotion.apps.web import server
from affectmotion.apps.web.server import ClientBudget
from affectmotion.apps.web.session import OUTBOX_FRAMES, Hub
from affectmotion.model.checkpoint import load_checkpoint
from test_web_model import web_model_path
from test_web_server import FPS, collect, hello_of, run, serving, two_clients


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory, data_root):
    return load_checkpoint(web_model_path(tmp_path_factory, data_root))


def test_a_client_within_its_rate_is_never_limited() -> None:
    budget = ClientBudget()
    now = 0.0
    for _ in range(30 * 20):  # the page's ~30 messages a second, for 20 s
        assert budget.take(now) == "ok"
        now += 1 / 30
    for _ in range(server.MESSAGE_BURST):  # and a burst of its size at once
        assert budget.take(now) == "ok"
    assert budget.dropped == 0


def test_a_flooding_client_is_read_at_its_rate_then_closed() -> None:
    budget = ClientBudget()
    now, verdicts = 0.0, []
    while not verdicts or verdicts[-1] != "close":
        verdict = budget.take(now)
        verdicts.append(verdict)
        # the server reads the next message at once, or after the pause a drop asks for
        now += budget.wait_s() if verdict == "drop" else 1e-5
    handled = verdicts.count("ok")
    assert verdicts[: server.MESSAGE_BURST] == ["ok"] * server.MESSAGE_BURST
    assert server.FLOOD_SECONDS < now < server.FLOOD_SECONDS + 0.1
    assert handled <= server.MESSAGE_BURST + server.MESSAGES_PER_SECOND * now + 1
    assert "at most 60 a second" in budget.reason
    # a client that went over once and then slowed down is not closed
    calm = ClientBudget()
    t = 0.0
    for _ in range(200):
        calm.take(t)
    for _ in range(300):
        t += 1 / 30
        assert calm.take(t) in ("ok", "drop")
    assert calm.take(t + 0.5) == "ok" and calm.over_since is None


def test_malformed_messages_have_an_allowance() -> None:
    budget = ClientBudget()
    assert [budget.malformed(0.0) for _ in range(server.MALFORMED_BURST)] == ["reply"] * 30
    assert budget.malformed(0.0) == "drop"
    assert budget.malformed(1.5) == "reply"  # it grows back, one a second
    assert budget.malformed(1.6) == "drop"
    assert budget.malformed(server.FLOOD_SECONDS + 0.1) == "close"
    assert "too many malformed messages" in budget.reason


def test_a_client_is_flooding_until_it_earns_some_of_its_budget_back() -> None:
    rate = ClientBudget()
    assert not rate.flooding(0.0)
    for _ in range(server.MESSAGE_BURST + 10):
        rate.take(0.0)
    assert rate.flooding(0.0) and rate.flooding(0.1)
    assert not rate.flooding(0.5)  # a fifth of a second of its rate back
    junk = ClientBudget()
    for _ in range(server.MALFORMED_BURST + 1):
        junk.malformed(0.0)
    assert junk.flooding(1.0)
    assert not junk.flooding(5.5)  # five malformed messages' allowance back


def test_a_flooders_agent_is_held_out_of_the_crowd_until_it_stops(checkpoint) -> None:
    """While a client floods, the hub steps no agent for it (no seeding, no step, no frames);
    once it stops, its agent rejoins and it gets frames again."""

    async def main() -> None:
        hub = Hub(checkpoint, fps=FPS, seed=6)
        async with serving(hub) as url, aiohttp.ClientSession() as http:
            bystander, flooder = await two_clients(http, url)
            await collect(flooder, 3)
            assert hub.status()["stepping"] == 2
            for i in range(server.MESSAGE_BURST + 60):  # a second of its rate too many
                await flooder.send_str(json.dumps({"type": "ping", "id": i}))
            deadline = time.monotonic() + 5
            while hub.status()["stepping"] != 1 and time.monotonic() < deadline:
                await asyncio.sleep(0.01)
            assert len(hub) == 2 and hub.status()["stepping"] == 1
            frames, _ = await collect(bystander, 10)  # the others stream on
            assert len(frames) == 10
            await asyncio.sleep(2.0)  # it stopped: what it sent is read, its budget grows back
            await flooder.send_str(json.dumps({"type": "ping", "id": -1}))
            deadline = time.monotonic() + 5
            while hub.status()["stepping"] != 2 and time.monotonic() < deadline:
                await asyncio.sleep(0.01)
            assert hub.status()["stepping"] == 2
            # frames again: more than its outbox kept from before it flooded
            frames, _ = await collect(flooder, OUTBOX_FRAMES + 10)
            assert frames[-1][0] - frames[0][0] >= 10
            await flooder.close()
            await bystander.close()

    run(main())


def test_a_burst_flooder_is_closed_with_the_reason_and_others_stream_on(checkpoint) -> None:
    async def main() -> None:
        hub = Hub(checkpoint, fps=FPS, seed=7)
        async with serving(hub) as url, aiohttp.ClientSession() as http:
            bystander, flooder = await two_clients(http, url)
            t0 = time.monotonic()
            with contextlib.suppress(ConnectionError):
                for i in range(1500):  # more than FLOOD_SECONDS of its rate
                    await flooder.send_str(json.dumps({"type": "ping", "id": i}))
            pongs = 0
            while True:
                msg = await flooder.receive(timeout=10)
                if msg.type == aiohttp.WSMsgType.TEXT and json.loads(msg.data)["type"] == "pong":
                    pongs += 1
                if msg.type in (aiohttp.WSMsgType.CLOSE, aiohttp.WSMsgType.CLOSED):
                    break
            elapsed = time.monotonic() - t0
            assert flooder.close_code == aiohttp.WSCloseCode.POLICY_VIOLATION
            assert "too many messages" in (msg.extra or "")
            assert elapsed < server.FLOOD_SECONDS + 3
            assert pongs <= server.MESSAGE_BURST + server.MESSAGES_PER_SECOND * elapsed + 1
            frames, _ = await collect(bystander, 20)
            assert len(frames) == 20
            deadline = time.monotonic() + 5
            while len(hub) > 1 and time.monotonic() < deadline:  # the server's side of the close
                await asyncio.sleep(0.05)
            assert len(hub) == 1
            # a client sending garbage gets its errors, then is closed once past its allowance
            junk = await http.ws_connect(url + "/ws")
            await hello_of(junk)

            async def read_until_close() -> tuple[int, aiohttp.WSMessage]:
                errors = 0
                while True:
                    msg = await junk.receive(timeout=10)
                    if msg.type == aiohttp.WSMsgType.TEXT:
                        errors += json.loads(msg.data)["type"] == "error"
                    if msg.type in (aiohttp.WSMsgType.CLOSE, aiohttp.WSMsgType.CLOSED):
                        return errors, msg

            reader = asyncio.create_task(read_until_close())
            with contextlib.suppress(ConnectionError):  # within its rate: 40 a second
                while not reader.done():
                    await junk.send_str("garbage")
                    await asyncio.sleep(1 / 40)
            errors, msg = await reader
            assert junk.close_code == aiohttp.WSCloseCode.POLICY_VIOLATION
            assert "too many malformed messages" in (msg.extra or "")
            assert server.MALFORMED_BURST <= errors <= server.MALFORMED_BURST + 5
            await bystander.close()

    run(main())


def _raw_flood(port: int, payload: bytes, result: dict, stop: threading.Event) -> None:
    """A WebSocket client on a plain socket (its own thread: blocking sends release the GIL)
    that sends ``payload`` as fast as the server takes it and never reads."""
    sock = socket.create_connection(("127.0.0.1", port), timeout=10)
    key = base64.b64encode(os.urandom(16)).decode()
    sock.sendall(
        f"GET /ws HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\n"
        f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\n"
        "Sec-WebSocket-Version: 13\r\n\r\n".encode()
    )
    head = b""
    while b"\r\n\r\n" not in head:
        head += sock.recv(4096)
    assert b" 101 " in head.split(b"\r\n", 1)[0], head
    mask = os.urandom(4)
    frame = bytes([0x81, 0x80 | len(payload)]) + mask
    frame += bytes(b ^ mask[i % 4] for i, b in enumerate(payload))
    chunk, sent, t0 = frame * 1000, 0, time.monotonic()
    sock.settimeout(8.0)
    try:
        while not stop.is_set():
            sock.sendall(chunk)
            sent += 1000
    except OSError:
        result["closed_after"] = time.monotonic() - t0
    finally:
        result["sent"] = sent
        sock.close()


def test_flooding_clients_do_not_take_frames_from_the_others(checkpoint) -> None:
    """4 clients flooding as fast as they can (plain sockets in threads) and 3 well-behaved
    ones steering 10 times a second: the flooders are closed within a few seconds, the others
    keep (nearly) the full frame rate meanwhile."""

    async def main() -> tuple[list[float], list[dict]]:
        hub = Hub(checkpoint, fps=FPS, seed=8)
        async with serving(hub) as url, aiohttp.ClientSession() as http:
            good = [await http.ws_connect(url + "/ws") for _ in range(3)]
            for ws in good:
                await hello_of(ws)
            await collect(good[0], 10)  # streaming
            port = int(url.rsplit(":", 1)[1])
            stop, results = threading.Event(), [{} for _ in range(4)]
            payloads = [b'{"type": "ping", "id": 1}', b"garbage"] * 2
            threads = [
                threading.Thread(target=_raw_flood, args=(port, p, r, stop), daemon=True)
                for p, r in zip(payloads, results, strict=True)
            ]
            for t in threads:
                t.start()

            async def steer_and_count(ws, k: int) -> float:
                t_end, n = time.monotonic() + 4.0, 0
                first = None
                while time.monotonic() < t_end:
                    v = (k - 1) * 0.5
                    await ws.send_str(json.dumps({"type": "affect", "valence": v, "arousal": 0}))
                    frames, _ = await collect(ws, 3)
                    first = first or frames[0][-1]
                    n += len(frames)
                return (n - 1) / (frames[-1][-1] - first)

            rates = await asyncio.gather(*(steer_and_count(ws, k) for k, ws in enumerate(good)))
            for t in threads:  # flooding on until the server closes them
                await asyncio.to_thread(t.join, server.FLOOD_SECONDS + 5)
            stop.set()
            for ws in good:
                await ws.close()
            return list(rates), results

    rates, results = run(main())
    for r in results:  # each flooder was cut off, after its budget's few seconds
        assert "closed_after" in r and r["closed_after"] < server.FLOOD_SECONDS + 4, r
    # loose: on a small shared machine the flooders' threads and the kernel's copying of
    # their bytes compete with the server for the same cores (benchmarks/bench_serve.py
    # --flooders measures this with the flooders in other processes)
    assert min(rates) >= 0.75 * FPS, rates


def test_an_upload_with_an_absurd_frame_time_is_a_400_naming_it(checkpoint) -> None:
    def bvh(frame_time: str) -> bytes:
        return (
            "HIERARCHY\nROOT hips\n{\n OFFSET 0 0 0\n CHANNELS 6 Xposition Yposition "
            "Zposition Zrotation Xrotation Yrotation\n End Site\n {\n  OFFSET 0 10 0\n }\n}\n"
            f"MOTION\nFrames: 2\nFrame Time: {frame_time}\n0 0 0 0 0 0\n1 0 0 0 0 0\n"
        ).encode()

    async def main() -> list[tuple[int, dict]]:
        hub = Hub(checkpoint, fps=FPS, seed=9)
        out = []
        async with serving(hub) as url, aiohttp.ClientSession() as http:
            for ft in ("1e300", "1e-300", "0.0333333"):
                headers = {"X-Filename": f"ft_{ft}.bvh"}
                r = await http.post(url + "/api/bvh", data=bvh(ft), headers=headers)
                out.append((r.status, await r.json()))
        return out

    (s1, b1), (s2, b2), (s3, b3) = run(main())
    for status, body in ((s1, b1), (s2, b2)):
        assert status == 400 and body["error"] == "bad_bvh", body
        assert "frame time" in body["message"] and ".bvh" in body["message"]
    assert s3 == 200 and b3["frames"] == 2
