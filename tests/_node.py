"""What the client-playback tests share: a script of tests/js run under node, with the npm
packages it needs checked first (``.ci/run`` installs them: ``npm install --prefix tests/js``).
"""

from __future__ import annotations

import json
import shutil
import subprocess
from collections.abc import Mapping, Sequence
from pathlib import Path

import pytest

JS = Path(__file__).resolve().parent / "js"


def run_node(script: str, paths: Sequence[Path], packages: Mapping[str, str], what: str) -> list:
    """``node tests/js/SCRIPT PATHS...``'s JSON output; fails the test (never skips) where node
    or one of ``packages`` (name -> exact version) is missing. ``what`` says what node is for."""
    if shutil.which("node") is None:
        pytest.fail(f"node is needed to {what} (.ci/run installs it)")
    for package, version in packages.items():
        pkg = JS / "node_modules" / package / "package.json"
        if not pkg.is_file() or json.loads(pkg.read_text())["version"] != version:
            pytest.fail(
                f"{package} {version} is not installed in {JS}: run "
                "`npm install --prefix tests/js` (as .ci/run does)",
                pytrace=False,
            )
    res = subprocess.run(
        ["node", str(JS / script), *map(str, paths)],
        cwd=JS, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    return json.loads(res.stdout)
