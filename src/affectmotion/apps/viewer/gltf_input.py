"""glTF 2.0 files (``.glb``, ``.gltf``) as the viewer's data: checked here, played by three.js.

The project reads no glTF into a :class:`~affectmotion.mocap.skeleton.Motion` (it writes it,
:mod:`affectmotion.mocap.gltf`); the viewer hands the file itself to three.js's ``GLTFLoader``
in the page, which poses its skin with an ``AnimationMixer``. What the page could not load is
refused here first, as a :class:`MocapFormatError` naming the file: not glTF 2.0, truncated,
buffers or images in other files (the page gets one file), or no animation to play.
"""

from __future__ import annotations

import base64
import json
import struct
from pathlib import Path
from typing import Any

from affectmotion.errors import MocapFormatError

GLTF_SUFFIXES = (".glb", ".gltf")
_GLB_MAGIC = b"glTF"
_JSON_CHUNK = 0x4E4F534A


def _glb_json(path: Path, data: bytes) -> bytes:
    if len(data) < 20 or data[:4] != _GLB_MAGIC:
        raise MocapFormatError(path, "not a binary glTF (.glb): no 'glTF' header")
    version, length, chunk_length, chunk_type = struct.unpack_from("<IIII", data, 4)
    if version != 2:
        raise MocapFormatError(path, f"glTF version {version}: only glTF 2.0 is played")
    if length != len(data):
        raise MocapFormatError(path, f"truncated: the header says {length} bytes, {len(data)} read")
    if chunk_type != _JSON_CHUNK or 20 + chunk_length > length:
        raise MocapFormatError(path, "the first chunk is not the glTF JSON")
    return data[20 : 20 + chunk_length]


def check_gltf(path: Path, data: bytes) -> dict[str, Any]:
    """The glTF JSON of ``data`` (the bytes of ``path``), checked to be playable in the page."""
    text = _glb_json(path, data) if path.suffix.lower() == ".glb" else data
    try:
        doc = json.loads(text)
    except (UnicodeDecodeError, ValueError) as exc:
        raise MocapFormatError(path, f"not glTF: its JSON does not parse ({exc})") from None
    version = str(doc.get("asset", {}).get("version", "")) if isinstance(doc, dict) else ""
    if not version.startswith("2."):
        raise MocapFormatError(path, f"not glTF 2.0 (asset.version {version or 'missing'})")
    for kind in ("buffers", "images"):
        for i, item in enumerate(doc.get(kind) or []):
            uri = item.get("uri") if isinstance(item, dict) else None
            if uri is not None and not str(uri).startswith("data:"):
                raise MocapFormatError(
                    path,
                    f"{kind} {i} is another file ({uri}): the viewer plays one self-contained "
                    "file (a .glb, or a .gltf with embedded data: URIs)",
                )
    if not doc.get("animations"):
        raise MocapFormatError(path, "has no animation to play")
    return doc


def gltf_entry(path: str | Path, name: str | None = None) -> dict[str, Any]:
    """A glTF file as the viewer's data: ``kind`` ``"gltf"``, ``name`` and the file's bytes
    (``gltf``, base64). Raises :class:`MocapFormatError` for a file the page could not play."""
    path = Path(path)
    if path.is_dir():
        raise MocapFormatError(path, "is a folder, not a motion file")
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise MocapFormatError(path, "no such file") from None
    except OSError as exc:
        raise MocapFormatError(path, f"cannot be read ({exc.strerror or exc})") from None
    check_gltf(path, data)
    return {
        "kind": "gltf",
        "name": name or path.name,
        "gltf": base64.b64encode(data).decode("ascii"),
    }
