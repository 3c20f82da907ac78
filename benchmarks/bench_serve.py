"""Does ``affectmotion serve`` keep 30 fps per agent for 8 simultaneous clients?

Starts the real server (``affectmotion serve`` in a subprocess, listening on 127.0.0.1), connects
real WebSocket clients (aiohttp), gives each a different affective state (the zone centres, so
every agent in the batched crowd step has its own context, the costlier case), and measures
for ``--seconds`` per client: frames received per second, inter-arrival times (median, 95th
percentile, worst), and frames the server skipped for that client. The server's own view
(tick count, late ticks, step time of the batched crowd) comes from ``/api/status``.

Without ``--model`` it trains a throwaway checkpoint at the paper's sizes (H=400, F=300, N=6,
the ``paper`` config) for one epoch on four Bandai walks: generation speed does not depend on
how well the model is trained. Frame rates and arrival times are on the wall clock: they are
what a browser sees, so there is no ``--cpu-time`` here.

    python benchmarks/bench_serve.py                    # 8 clients, 10 s, paper sizes
    python benchmarks/bench_serve.py --clients 1 8 16 32 --seconds 10
    python benchmarks/bench_serve.py --model model.npz --blas-threads 0   # OpenBLAS default
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import re
import subprocess
import sys
import tempfile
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
    url: str, state: tuple[float, float], warmup: float, seconds: float, out: dict
) -> None:
    async with aiohttp.ClientSession() as http, http.ws_connect(url + "/ws") as ws:
        hello = json.loads((await ws.receive(timeout=30)).data)
        n_values = len(hello["names"]) * 3
        await ws.send_str(json.dumps({"type": "affect", "valence": state[0], "arousal": state[1]}))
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


async def measure(url: str, n: int, warmup: float, seconds: float) -> list[dict]:
    results = [{} for _ in range(n)]
    states = [ZONE_CENTRES[i % len(ZONE_CENTRES)] for i in range(n)]
    await asyncio.gather(*(client(url, states[i], warmup, seconds, results[i]) for i in range(n)))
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
                results = asyncio.run(measure(url, n, args.warmup, args.seconds))
                all_ok &= report(n, results, args.seconds, args.fps)
            finally:
                proc.terminate()
                proc.wait(timeout=10)
    return 0 if all_ok else 1


if __name__ == "__main__":
    sys.exit(main())
