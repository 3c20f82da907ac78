"""Does ``affectmotion serve`` keep 30 fps per agent for 8 simultaneous clients?

Starts the real server (``affectmotion serve`` in a subprocess, listening on 127.0.0.1), connects
real WebSocket clients (aiohttp), gives each a different affective state (the zone centres, so
every agent in the batched crowd step has its own context, the costlier case), and measures
for ``--seconds`` per client: frames received per second, inter-arrival times (median, 95th
percentile, worst), and frames the server skipped for that client. The server's own view
(tick count, late ticks, step time of the batched crowd) comes from ``/api/status``.

With ``--steer`` every client also names a movement type (a model with a movement context:
its types in turn, client ``i`` the ``i``-th) and a turn rate (15-30 degrees/s, left and right
in turn), so the crowd steps with the switch and the steering of every agent: the live agent
with movement and steering (``--model bandai-locomotion``).

With ``--flooders K`` K more clients flood the server meanwhile (plain sockets in threads of
another process, each sending ``--flood-rate`` malformed messages a second, 2000 by default,
and reconnecting whenever they are closed): the well-behaved clients' rates show whether a
flood takes frames from them.

Without ``--model`` it trains a throwaway checkpoint at the paper's sizes (H=400, F=300, N=6,
the ``paper`` config) for one epoch on four Bandai walks: generation speed does not depend on
how well the model is trained. Frame rates and arrival times are on the wall clock: they are
what a browser sees, so there is no ``--cpu-time`` here.

    python benchmarks/bench_serve.py                    # 8 clients, 10 s, paper sizes
    python benchmarks/bench_serve.py --clients 1 8 16 32 --seconds 10
    python benchmarks/bench_serve.py --model model.npz --blas-threads 0   # OpenBLAS default
    python benchmarks/bench_serve.py --model bandai-walk --clients 20 --flooders 10
    python benchmarks/bench_serve.py --model bandai-locomotion --clients 30 --steer
"""

from __future__ import annotations

import argparse
import asyncio
import base64
import json
import multiprocessing
import os
import re
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import aiohttp
import numpy as np

from affectmotion.affect import ZONES, zone_centre
from affectmotion.paths import find_data_root

ZONE_CENTRES = [zone_centre(z) for z in ZONES]


def train_throwaway(out: Path, data: Path) -> Path:
    """One epoch at the paper's sizes on four Bandai walks (only the sizes matter here)."""
    folder = data / "bandai" / "dataset-1" / "data"
    lines = ["path,valence,arousal"]
    for style, (v, a) in {
        "tired": (0, -1),
        "active": (0, 1),
        "happy": (1, 1),
        "sad": (-1, -1),
    }.items():
        lines.append(f"{folder / f'dataset-1_walk_{style}_001.bvh'},{v},{a}")
    manifest = out.with_suffix(".csv")
    manifest.write_text("\n".join(lines) + "\n", encoding="utf-8")
    cmd = [sys.executable, "-m", "affectmotion.cli", "train", "--corpus", str(manifest)]
    cmd += ["--out", str(out), "--config", "paper", "--epochs", "1", "--holdout", "none"]
    cmd += ["--allow-outside-paths"]  # the manifest (in a temporary folder) lists the data's
    cmd += ["--eval-every", "0", "--quiet", "--force"]
    print("training a throwaway paper-size checkpoint:", " ".join(cmd[3:]), flush=True)
    subprocess.run(cmd, check=True)
    return out


def start_server(model: Path, fps: float, blas_threads: int) -> tuple[subprocess.Popen, str]:
    cmd = [sys.executable, "-m", "affectmotion.cli", "serve", "--model", str(model)]
    cmd += ["--port", "0", "--fps", str(fps), "--max-clients", "256", "--seed", "0"]
    cmd += ["--blas-threads", str(blas_threads)]
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env
    )
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        print("  server:", line.rstrip(), flush=True)
        m = re.search(r"(http://127\.0\.0\.1:\d+)/", line)
        if m:
            return proc, m.group(1)
    proc.kill()
    raise SystemExit("the server did not start")


async def client(
    url: str,
    state: tuple[float, float],
    warmup: float,
    seconds: float,
    out: dict,
    steer: int | None = None,
) -> None:
    async with aiohttp.ClientSession() as http, http.ws_connect(url + "/ws") as ws:
        hello = json.loads((await ws.receive(timeout=30)).data)
        n_values = len(hello["names"]) * 3
        await ws.send_str(json.dumps({"type": "affect", "valence": state[0], "arousal": state[1]}))
        if steer is not None:  # client `steer`'s movement type and turn rate
            types = hello.get("movements")
            if types:
                move = types[steer % len(types)]
                await ws.send_str(json.dumps({"type": "movement", "movement": move}))
            turn = (15.0 + 5.0 * (steer % 4)) * (1 if steer % 2 else -1)
            await ws.send_str(json.dumps({"type": "turn", "turn": turn}))
        t_start = time.monotonic() + warmup
        t_end = t_start + seconds
        arrivals, indices = [], []
        while True:
            msg = await ws.receive(timeout=10)
            now = time.monotonic()
            if msg.type == aiohttp.WSMsgType.BINARY:
                if now >= t_end:
                    break
                if now >= t_start:
                    arrivals.append(now)
                    indices.append(int.from_bytes(msg.data[:4], "little"))
                    assert len(msg.data) == 16 + 4 * n_values
            elif msg.type != aiohttp.WSMsgType.TEXT:
                raise RuntimeError(f"connection ended: {msg.type}")
        out["arrivals"] = np.array(arrivals)
        out["indices"] = np.array(indices)


def flood(url: str, rate: float, stop, counts: dict) -> None:
    """Send malformed messages over a plain-socket WebSocket, ``rate`` a second (in batches of
    100) or as fast as the server takes them if slower, never reading; reconnect whenever the
    server closes the connection, until ``stop``."""
    host, port = url.removeprefix("http://").split(":")
    payload, mask = b"garbage", os.urandom(4)
    frame = bytes([0x81, 0x80 | len(payload)]) + mask
    frame += bytes(b ^ mask[i % 4] for i, b in enumerate(payload))
    chunk = frame * 100
    while not stop.is_set():
        try:
            sock = socket.create_connection((host, int(port)), timeout=10)
        except OSError:
            time.sleep(0.05)
            continue
        counts["connections"] = counts.get("connections", 0) + 1
        try:
            key = base64.b64encode(os.urandom(16)).decode()
            sock.sendall(
                f"GET /ws HTTP/1.1\r\nHost: {host}:{port}\r\nUpgrade: websocket\r\n"
                f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\n"
                "Sec-WebSocket-Version: 13\r\n\r\n".encode()
            )
            head = b""
            while b"\r\n\r\n" not in head:
                head += sock.recv(4096) or b"\r\n\r\n"
            sock.settimeout(30.0)  # a throttled send waits; only a close makes it reconnect
            next_t = time.monotonic()
            while not stop.is_set():
                sock.sendall(chunk)
                counts["messages"] = counts.get("messages", 0) + 100
                next_t += 100 / rate
                time.sleep(max(next_t - time.monotonic(), 0.0))
        except OSError:
            pass  # closed by the server (or a send timed out): connect again
        finally:
            sock.close()


def flood_process(url: str, n: int, rate: float, stop, queue) -> None:
    """``n`` flooders in threads of their own process (apart from the measuring clients)."""
    counts = [{} for _ in range(n)]
    threads = [
        threading.Thread(target=flood, args=(url, rate, stop, c), daemon=True) for c in counts
    ]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    conns = sum(c.get("connections", 0) for c in counts)
    queue.put((conns, sum(c.get("messages", 0) for c in counts)))


async def measure(
    url: str,
    n: int,
    warmup: float,
    seconds: float,
    flooders: int = 0,
    rate: float = 2000.0,
    steer: bool = False,
) -> list[dict]:
    results = [{} for _ in range(n)]
    states = [ZONE_CENTRES[i % len(ZONE_CENTRES)] for i in range(n)]
    ctx = multiprocessing.get_context("spawn")
    stop, queue = ctx.Event(), ctx.Queue()
    proc = ctx.Process(target=flood_process, args=(url, flooders, rate, stop, queue))
    if flooders:
        proc.start()
    try:
        await asyncio.gather(
            *(
                client(url, states[i], warmup, seconds, results[i], i if steer else None)
                for i in range(n)
            )
        )
    finally:
        stop.set()
    if flooders:
        conns, sent = await asyncio.to_thread(queue.get, True, 30)
        await asyncio.to_thread(proc.join, 10)
        print(
            f"  {flooders} flooders at {rate:g} messages/s each: {conns} connections, "
            f"{sent} malformed messages sent",
            flush=True,
        )
    async with aiohttp.ClientSession() as http:
        status = await (await http.get(url + "/api/status")).json()
    for r in results:
        r["status"] = status
    return results


def report(n: int, results: list[dict], seconds: float, fps: float) -> bool:
    rates, p50, p95, worst, skipped = [], [], [], [], []
    for r in results:
        a, idx = r["arrivals"], r["indices"]
        rates.append(len(a) / seconds)
        gaps = np.diff(a) * 1000.0
        p50.append(np.percentile(gaps, 50))
        p95.append(np.percentile(gaps, 95))
        worst.append(gaps.max())
        skipped.append(int(np.sum(np.diff(idx) - 1)))
    st = results[0]["status"]
    ok = min(rates) >= 0.97 * fps
    print(
        f"{n:3d} clients: received fps per client min {min(rates):5.1f} mean {np.mean(rates):5.1f} "
        f"max {max(rates):5.1f} | inter-arrival ms p50 {np.median(p50):5.1f} "
        f"p95 {np.max(p95):5.1f} worst {np.max(worst):6.1f} | skipped frames {sum(skipped)} | "
        f"server step ms mean {st['step_ms_mean']:.2f} max {st['step_ms_max']:.2f}, "
        f"late ticks {st['late_ticks']} -> {'PASS' if ok else 'FAIL'} (>= {0.97 * fps:.1f} fps)",
        flush=True,
    )
    return ok


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--model", help="checkpoint (default: train a throwaway paper-size one)")
    ap.add_argument("--data", help="data root (default ../shared/data or $AFFECTMOTION_DATA)")
    ap.add_argument("--clients", type=int, nargs="+", default=[8], help="client counts to run")
    ap.add_argument("--seconds", type=float, default=10.0, help="measuring time per run")
    ap.add_argument("--warmup", type=float, default=2.0, help="seconds before measuring")
    ap.add_argument("--fps", type=float, default=30.0)
    ap.add_argument(
        "--flooders", type=int, default=0, help="clients flooding malformed messages meanwhile"
    )
    ap.add_argument(
        "--flood-rate", type=float, default=2000.0, help="messages a second per flooder"
    )
    ap.add_argument(
        "--steer", action="store_true", help="every client names a movement type and turns"
    )
    ap.add_argument(
        "--blas-threads",
        type=int,
        default=1,
        help="the server's --blas-threads (0: library default)",
    )
    args = ap.parse_args()

    print("timing: wall clock (what the browsers see)", flush=True)
    with tempfile.TemporaryDirectory(prefix="bench-serve-") as tmp:
        model = (
            Path(args.model)
            if args.model
            else train_throwaway(Path(tmp) / "paper.npz", find_data_root(args.data))
        )
        all_ok = True
        for n in args.clients:
            proc, url = start_server(model, args.fps, args.blas_threads)  # a fresh server per run
            try:
                results = asyncio.run(
                    measure(
                        url,
                        n,
                        args.warmup,
                        args.seconds,
                        args.flooders,
                        args.flood_rate,
                        args.steer,
                    )
                )
                all_ok &= report(n, results, args.seconds, args.fps)
            finally:
                proc.terminate()
                proc.wait(timeout=10)
    return 0 if all_ok else 1


if __name__ == "__main__":
    sys.exit(main())
