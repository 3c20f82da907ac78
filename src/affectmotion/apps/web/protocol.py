"""The live viewer's WebSocket protocol: parsing what browsers send, encoding what they get.

Client -> server: JSON text messages of at most :data:`MAX_MESSAGE_BYTES` bytes, each an object
with a ``type``:

- ``{"type": "affect", "valence": v, "arousal": a}``: steer the agent. Numbers only (no
  booleans, strings, NaN or infinities); values are clamped to ``[-AFFECT_LIMIT, AFFECT_LIMIT]``.
- ``{"type": "tempo", "tempo": t}``: for a model with a tempo context, walk at tempo ``t``
  (standard deviations of the training clips' speeds, clamped to ``[-TEMPO_LIMIT,
  TEMPO_LIMIT]``) instead of the affect's; ``"tempo": null`` gives the pace back to the affect.
- ``{"type": "movement", "movement": m}``: for a model with a movement context, move in
  movement type ``m`` (a name the ``hello``'s ``movements`` lists; a change blends into it);
  ``"movement": null`` goes back to the model's default type (walk).
- ``{"type": "turn", "turn": w}``: turn the agent's path and heading at ``w`` degrees/s beyond
  what the model does (+ turns left; clamped to ``[-TURN_LIMIT, TURN_LIMIT]``; 0 walks on
  straight).
- ``{"type": "reset"}``: restart the agent from a fresh seed window.
- ``{"type": "pause", "paused": true|false}``: stop or resume stepping this client's agent.
- ``{"type": "ping", "id": x}``: answered by ``{"type": "pong", "id": x, ...}``.

Anything else is answered with ``{"type": "error", "code": ..., "message": ...}``; the
connection stays open (only a message larger than the server's hard limit closes it).

Server -> client: a ``hello`` JSON text message once at connect (joint names, parents, fps, the
figure's height and ground level, the session id, the affect limits, and for a tempo model
``tempo``: the training range ``lo``/``hi``, the speed scale ``mean``/``std`` and the tempo
the session has set, ``value`` (null: the affect's); else null),
``ack`` replies to ``affect`` and ``tempo`` messages, ``notice`` messages (e.g. the agent was
reset), and one binary message per frame: a 16-byte little-endian header ``uint32 frame,
float32 valence, float32 arousal, float32 step_ms`` followed by ``P * 3`` float32 joint world
positions (x, y, z per point).
"""

from __future__ import annotations

import json
import math
import struct
from dataclasses import dataclass
from typing import Any

import numpy as np

PROTOCOL_VERSION = 1
#: Largest text message a client may send that is still answered (bytes).
MAX_MESSAGE_BYTES = 4096
#: Affect values are clamped to this range (the pad itself spans +-PAD_LIMIT).
AFFECT_LIMIT = 3.0
#: Tempo values are clamped to this range (standard deviations of the training speeds).
TEMPO_LIMIT = 4.0
#: Turn rates are clamped to this range (degrees per second).
TURN_LIMIT = 120.0
#: Longest movement name a client may send (characters).
MAX_MOVEMENT_NAME = 32
#: The affect pad's extent in the page: [-1, 1] plus room for exaggeration.
PAD_LIMIT = 1.5
#: Longest ping id echoed back (characters of its JSON form).
MAX_PING_ID = 64

FRAME_HEADER = struct.Struct("<Ifff")

MESSAGE_TYPES = ("affect", "tempo", "movement", "turn", "reset", "pause", "ping")


class ProtocolError(ValueError):
    """A client message that cannot be acted on; ``code`` is sent back to the client."""

    def __init__(self, code: str, message: str) -> None:
        super().__init__(message)
        self.code = code
        self.message = message

    def reply(self) -> dict[str, str]:
        return {"type": "error", "code": self.code, "message": self.message}


@dataclass(frozen=True)
class Affect:
    valence: float
    arousal: float
    clamped: bool = False


@dataclass(frozen=True)
class Tempo:
    tempo: float | None  # None: the tempo implied by the affect
    clamped: bool = False


@dataclass(frozen=True)
class Movement:
    movement: str | None  # None: the model's default type


@dataclass(frozen=True)
class Turn:
    turn: float  # degrees per second, + turns left
    clamped: bool = False


@dataclass(frozen=True)
class Reset:
    pass


@dataclass(frozen=True)
class Pause:
    paused: bool


@dataclass(frozen=True)
class Ping:
    id: Any


ClientMessage = Affect | Tempo | Movement | Turn | Reset | Pause | Ping


def _reject_constant(name: str) -> float:
    raise ProtocolError("bad_number", f"{name} is not a number this protocol accepts")


def clamp(x: float, limit: float = AFFECT_LIMIT) -> float:
    """``x`` limited to ``[-limit, limit]`` (by default the affect's; ``TEMPO_LIMIT`` for a
    tempo)."""
    return min(max(float(x), -limit), limit)


def _number(obj: dict, key: str, limit: float = AFFECT_LIMIT) -> tuple[float, bool]:
    if key not in obj:
        raise ProtocolError("missing_field", f"{obj['type']} message without {key!r}")
    x = obj[key]
    if isinstance(x, bool) or not isinstance(x, int | float):
        raise ProtocolError("bad_type", f"{key} must be a number, got {type(x).__name__}")
    try:
        x = float(x)
    except OverflowError:  # an integer too large for a float
        x = math.inf if obj[key] > 0 else -math.inf
    if math.isnan(x):
        raise ProtocolError("bad_number", f"{key} is NaN")
    c = clamp(x, limit)
    return c, c != x


def parse_message(data: str | bytes) -> ClientMessage:
    """One client message -> a message object; ProtocolError for anything malformed."""
    if isinstance(data, bytes | bytearray):
        raise ProtocolError("binary", "this server accepts JSON text messages only")
    if len(data) > MAX_MESSAGE_BYTES or len(data.encode("utf-8", "replace")) > MAX_MESSAGE_BYTES:
        raise ProtocolError("too_large", f"message longer than {MAX_MESSAGE_BYTES} bytes")
    try:
        obj = json.loads(data, parse_constant=_reject_constant)
    except ProtocolError:
        raise
    except (ValueError, RecursionError) as exc:
        raise ProtocolError("bad_json", f"not valid JSON: {exc}") from None
    if not isinstance(obj, dict):
        raise ProtocolError("bad_message", f"expected a JSON object, got {type(obj).__name__}")
    kind = obj.get("type")
    if not isinstance(kind, str):
        raise ProtocolError("missing_type", "message has no string 'type'")
    if kind == "affect":
        v, cv = _number(obj, "valence")
        a, ca = _number(obj, "arousal")
        return Affect(v, a, cv or ca)
    if kind == "tempo":
        if obj.get("tempo", 0) is None:
            return Tempo(None)
        t, clamped = _number(obj, "tempo", TEMPO_LIMIT)
        return Tempo(t, clamped)
    if kind == "movement":
        if "movement" not in obj:
            raise ProtocolError("missing_field", "movement message without 'movement'")
        m = obj["movement"]
        if m is not None and not isinstance(m, str):
            raise ProtocolError("bad_type", "movement must be a movement name or null")
        if m is not None and len(m) > MAX_MOVEMENT_NAME:
            raise ProtocolError("too_large", f"movement name longer than {MAX_MOVEMENT_NAME}")
        return Movement(m)
    if kind == "turn":
        t, clamped = _number(obj, "turn", TURN_LIMIT)
        return Turn(t, clamped)
    if kind == "reset":
        return Reset()
    if kind == "pause":
        p = obj.get("paused")
        if not isinstance(p, bool):
            raise ProtocolError("bad_type", "pause needs 'paused': true or false")
        return Pause(p)
    if kind == "ping":
        pid = obj.get("id")
        if pid is not None and len(json.dumps(pid)) > MAX_PING_ID:
            raise ProtocolError("too_large", f"ping id longer than {MAX_PING_ID} characters")
        return Ping(pid)
    shown = kind if len(kind) <= 32 else kind[:32] + "..."
    raise ProtocolError(
        "unknown_type",
        f"unknown message type {shown!r}; expected one of {', '.join(MESSAGE_TYPES)}",
    )


def encode_frame(
    frame: int, valence: float, arousal: float, step_ms: float, positions: np.ndarray
) -> bytes:
    """The binary message of one frame: header then ``(P, 3)`` positions as float32."""
    pos = np.ascontiguousarray(positions, dtype="<f4").reshape(-1)
    return FRAME_HEADER.pack(frame & 0xFFFFFFFF, valence, arousal, step_ms) + pos.tobytes()


def decode_frame(data: bytes) -> tuple[int, float, float, float, np.ndarray]:
    """Inverse of :func:`encode_frame`: (frame, valence, arousal, step_ms, positions (P, 3))."""
    if len(data) < FRAME_HEADER.size or (len(data) - FRAME_HEADER.size) % 12:
        raise ValueError(f"a frame message of {len(data)} bytes is not header + P*3 float32")
    frame, v, a, ms = FRAME_HEADER.unpack_from(data)
    pos = np.frombuffer(data, dtype="<f4", offset=FRAME_HEADER.size).reshape(-1, 3)
    return frame, v, a, ms, pos
