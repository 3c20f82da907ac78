"""Where the shared mocap data lives.

``--data`` if given, else ``$AFFECTMOTION_DATA``, else ``../shared/data``.
"""

from __future__ import annotations

import os
from pathlib import Path

from affectmotion.errors import DataNotFoundError


def find_data_root(explicit: str | Path | None = None) -> Path:
    """Return the data root, or raise :class:`DataNotFoundError` saying where it looked."""
    candidates: list[Path] = []
    if explicit is not None:
        candidates.append(Path(explicit))
    elif os.environ.get("AFFECTMOTION_DATA"):
        candidates.append(Path(os.environ["AFFECTMOTION_DATA"]))
    else:
        here = Path.cwd()
        candidates += [here / "../shared/data", here / "shared/data"]
        repo = Path(__file__).resolve().parents[2]
        candidates.append(repo / "../shared/data")
    for c in candidates:
        if c.is_dir():
            return c.resolve()
    raise DataNotFoundError(
        "no mocap data root found (looked in "
        + ", ".join(str(c) for c in candidates)
        + "); pass --data DIR or set AFFECTMOTION_DATA"
    )
