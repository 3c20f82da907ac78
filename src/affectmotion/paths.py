"""Where the shared mocap data lives.

The recordings (the Bandai-Namco-Research-Motiondataset and the MoDa fragments, README "Data")
are not part of the package. The data root is, in this order: an explicit argument (``--data``
on the command line, ``data_root`` in Python); else ``$AFFECTMOTION_DATA``; else
``../shared/data`` or ``shared/data`` under the current folder, or ``../shared/data`` next to a
source checkout. The README's placeholder ``../shared/data`` given explicitly counts as no
argument, so that ``AFFECTMOTION_DATA`` still applies to copied examples.
"""

from __future__ import annotations

import os
from pathlib import Path

from affectmotion.errors import DataNotFoundError

#: The environment variable that names the data root.
ENV_VAR = "AFFECTMOTION_DATA"
#: The documented default, relative to the current folder; given explicitly it is no argument.
PLACEHOLDER = "../shared/data"

_HOW = f"set {ENV_VAR}=DIR or pass DIR as data_root (README, 'Data')"


def find_data_root(explicit: str | Path | None = None) -> Path:
    """Return the data root, or raise :class:`DataNotFoundError` saying where it looked.

    ``explicit`` wins when given, unless it is None, empty or the placeholder
    ``../shared/data``: then ``$AFFECTMOTION_DATA`` (when set) comes first.
    """
    given = None if explicit is None else str(explicit)
    env = os.environ.get(ENV_VAR)
    if given and os.path.normpath(given) != os.path.normpath(PLACEHOLDER):
        root = Path(given).expanduser()
        if root.is_dir():
            return root.resolve()
        raise DataNotFoundError(f"{given}: no such data root folder; {_HOW}")
    if env:
        root = Path(env).expanduser()
        if root.is_dir():
            return root.resolve()
        raise DataNotFoundError(f"{ENV_VAR}={env}: no such folder; {_HOW}")
    here = Path.cwd()
    candidates = [here / PLACEHOLDER, here / "shared/data"]
    candidates.append(Path(__file__).resolve().parents[2] / PLACEHOLDER)
    for c in candidates:
        if c.is_dir():
            return c.resolve()
    raise DataNotFoundError(
        "no mocap data root found (looked in "
        + ", ".join(str(c) for c in candidates)
        + f"); the recordings do not come with the package: {_HOW}"
    )
