"""What the server tests share: ``affectmotion serve`` and ``view`` started as subprocesses."""

from __future__ import annotations

import contextlib
import os
import re
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest


@contextlib.contextmanager
def running(args: list[str], what: str) -> Iterator[str]:
    """``affectmotion ARGS`` as a subprocess that prints its page URL when it listens; yields
    the URL (``http://127.0.0.1:PORT/``), and stops the process after the block. ``what``
    names it when it does not start."""
    cmd = [sys.executable, "-m", "affectmotion.cli", *args]
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env
    )
    url, lines = None, []
    deadline = time.monotonic() + 60
    while url is None and time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        lines.append(line)
        m = re.search(r"(http://127\.0\.0\.1:\d+/)", line)
        url = m.group(1) if m else None
    try:
        if url is None:
            pytest.fail(f"{what} did not start:\n" + "".join(lines))
        yield url
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def serving(model: str, fps: int = 30, seed: int = 7) -> contextlib.AbstractContextManager[str]:
    """``affectmotion serve --model MODEL`` on a free port (see :func:`running`)."""
    args = ["serve", "--model", model, "--port", "0", "--seed", str(seed), "--fps", str(fps)]
    return running(args, "affectmotion serve")


def viewing(*files: Path) -> contextlib.AbstractContextManager[str]:
    """``affectmotion view FILES --port 0 --no-browser`` (see :func:`running`)."""
    return running(["view", *map(str, files), "--port", "0", "--no-browser"], "affectmotion view")
