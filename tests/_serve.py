"""What the tests of the live server share: ``affectmotion serve`` started as a subprocess."""

from __future__ import annotations

import contextlib
import os
import re
import subprocess
import sys
import time
from collections.abc import Iterator

import pytest


@contextlib.contextmanager
def serving(model: str, fps: int = 30, seed: int = 7) -> Iterator[str]:
    """``affectmotion serve --model MODEL`` on a free port; yields its page URL
    (``http://127.0.0.1:PORT/``), and stops the server after the block."""
    cmd = [sys.executable, "-m", "affectmotion.cli", "serve", "--model", model]
    cmd += ["--port", "0", "--seed", str(seed), "--fps", str(fps)]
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
            pytest.fail("affectmotion serve did not start:\n" + "".join(lines))
        yield url
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
