"""The live viewer's message parsing, clamping and frame encoding; figure description of BVHs."""

from __future__ import annotations

import base64
import json

import numpy as np
import pytest

from affectmotion.apps.web import protocol
from affectmotion.apps.web.figure import mover_of, upload_payload
from affectmotion.apps.web.protocol import AFFECT_LIMIT, ProtocolError, parse_message
from affectmotion.errors import MocapFormatError
from affectmotion.mocap.bvh import parse_bvh, read_bvh


def test_affect_message_parsed_and_clamped() -> None:
    m = parse_message('{"type": "affect", "valence": 0.25, "arousal": -1}')
    assert m == protocol.Affect(0.25, -1.0, False)
    big = parse_message('{"type": "affect", "valence": 1e300, "arousal": -99}')
    assert big.valence == AFFECT_LIMIT and big.arousal == -AFFECT_LIMIT and big.clamped
    # a float literal too large for a double parses as inf and is clamped too
    inf = parse_message('{"type": "affect", "valence": 1e999, "arousal": 0}')
    assert inf.valence == AFFECT_LIMIT
    huge_int = parse_message('{"type": "affect", "valence": ' + "9" * 400 + ', "arousal": 0}')
    assert huge_int.valence == AFFECT_LIMIT


@pytest.mark.parametrize(
    ("text", "code"),
    [
        ("not json", "bad_json"),
        ('{"type": "affect", "valence": NaN, "arousal": 0}', "bad_number"),
        ('{"type": "affect", "valence": Infinity, "arousal": 0}', "bad_number"),
        ('{"type": "affect", "valence": -Infinity, "arousal": 0}', "bad_number"),
        ('{"type": "affect", "valence": "0.5", "arousal": 0}', "bad_type"),
        ('{"type": "affect", "valence": true, "arousal": 0}', "bad_type"),
        ('{"type": "affect", "valence": null, "arousal": 0}', "bad_type"),
        ('{"type": "affect", "valence": [1], "arousal": 0}', "bad_type"),
        ('{"type": "affect", "valence": 0}', "missing_field"),
        ("[1, 2, 3]", "bad_message"),
        ('"affect"', "bad_message"),
        ("{}", "missing_type"),
        ('{"type": 5}', "missing_type"),
        ('{"type": "dance"}', "unknown_type"),
        ('{"type": "pause", "paused": "yes"}', "bad_type"),
        ('{"type": "tempo"}', "missing_field"),
        ('{"type": "tempo", "tempo": "fast"}', "bad_type"),
        ('{"type": "tempo", "tempo": false}', "bad_type"),
        ('{"type": "tempo", "tempo": NaN}', "bad_number"),
        ('{"type": "ping", "id": "' + "x" * 100 + '"}', "too_large"),
        ('{"type": "movement"}', "missing_field"),
        ('{"type": "movement", "movement": 3}', "bad_type"),
        ('{"type": "movement", "movement": ["run"]}', "bad_type"),
        ('{"type": "movement", "movement": "' + "r" * 40 + '"}', "too_large"),
        ('{"type": "turn"}', "missing_field"),
        ('{"type": "turn", "turn": "left"}', "bad_type"),
        ('{"type": "turn", "turn": NaN}', "bad_number"),
        ("[" * 3000 + "]" * 3000, "too_large"),
        ("[" * 2000 + "]" * 2000, "bad_json"),
    ],
)
def test_malformed_messages_raise_protocol_errors(text: str, code: str) -> None:
    with pytest.raises(ProtocolError) as info:
        parse_message(text)
    assert info.value.code == code
    reply = info.value.reply()
    assert reply["type"] == "error" and reply["code"] == code and reply["message"]
    json.dumps(reply)  # the reply itself is sendable


def test_tempo_message_parsed_clamped_or_given_back_to_the_affect() -> None:
    assert parse_message('{"type": "tempo", "tempo": -1.5}') == protocol.Tempo(-1.5, False)
    far = parse_message('{"type": "tempo", "tempo": 1e9}')
    assert far == protocol.Tempo(protocol.TEMPO_LIMIT, True)
    assert parse_message('{"type": "tempo", "tempo": null}') == protocol.Tempo(None)


def test_movement_and_turn_messages_parsed_and_clamped() -> None:
    assert parse_message('{"type": "movement", "movement": "run"}') == protocol.Movement("run")
    assert parse_message('{"type": "movement", "movement": null}') == protocol.Movement(None)
    assert parse_message('{"type": "turn", "turn": -30}') == protocol.Turn(-30.0, False)
    far = parse_message('{"type": "turn", "turn": 1e9}')
    assert far == protocol.Turn(protocol.TURN_LIMIT, True)


def test_binary_and_oversized_messages_rejected() -> None:
    with pytest.raises(ProtocolError) as info:
        parse_message(b"\x00\xff" * 10)
    assert info.value.code == "binary"
    pad = " " * protocol.MAX_MESSAGE_BYTES
    with pytest.raises(ProtocolError) as info:
        parse_message('{"type": "reset"}' + pad)
    assert info.value.code == "too_large"
    # multi-byte characters count as bytes
    with pytest.raises(ProtocolError):
        parse_message('{"type": "ping", "id": "' + "é" * 2100 + '"}')


def test_other_messages() -> None:
    assert parse_message('{"type": "reset"}') == protocol.Reset()
    assert parse_message('{"type": "pause", "paused": true}') == protocol.Pause(True)
    assert parse_message('{"type": "ping", "id": 7}') == protocol.Ping(7)
    unknown = '{"type": "' + "z" * 500 + '"}'
    with pytest.raises(ProtocolError) as info:
        parse_message(unknown)
    assert len(info.value.message) < 200  # the unknown type is shortened in the reply


def test_frame_roundtrip() -> None:
    rng = np.random.default_rng(3)
    pos = rng.standard_normal((27, 3)).astype(np.float32) * 100
    data = protocol.encode_frame(12345, 0.5, -1.25, 3.5, pos)
    assert len(data) == protocol.FRAME_HEADER.size + 27 * 12
    frame, v, a, ms, back = protocol.decode_frame(data)
    assert (frame, v, a, ms) == (12345, 0.5, -1.25, 3.5)
    np.testing.assert_array_equal(back, pos)
    with pytest.raises(ValueError):
        protocol.decode_frame(data[:-1])


def test_upload_payload_of_a_bandai_walk(data_root) -> None:
    path = data_root / "bandai/dataset-1/data/dataset-1_walk_normal_001.bvh"
    motion = read_bvh(path)
    sk = motion.skeleton
    # Bandai: joint_Root is static, Hips carries the translation
    assert sk.names[mover_of(sk, motion.values)] == "Hips"
    payload = upload_payload(motion, path.name)
    names = payload["names"]
    assert payload["hidden"] == [names.index("joint_Root")]
    assert payload["parents"][names.index("Hips")] == -1
    assert payload["root"] == names.index("Hips")
    pos = np.frombuffer(base64.b64decode(payload["positions"]), dtype="<f4")
    pos = pos.reshape(payload["frames"], len(names), 3)
    np.testing.assert_allclose(pos, motion.positions(True), rtol=1e-5, atol=1e-3)
    assert payload["fps"] == pytest.approx(30.0, rel=1e-3)
    # an upright figure in centimetres: 1.3 to 2 m from feet to head end, ground near y = 0
    assert 130 < payload["height"] < 200
    assert abs(payload["ground"]) < 15


def test_upload_payload_decimates_long_clips(data_root) -> None:
    path = data_root / "bandai/dataset-1/data/dataset-1_walk_normal_001.bvh"
    motion = read_bvh(path)
    payload = upload_payload(motion, path.name, max_values=motion.n_frames * 27 * 3 // 3)
    assert payload["decimated"] >= 3
    assert payload["frames"] == len(range(0, motion.n_frames, payload["decimated"]))
    assert payload["fps"] == pytest.approx(motion.fps / payload["decimated"])


def test_truncated_bvh_is_a_format_error(data_root) -> None:
    raw = (data_root / "bandai/dataset-1/data/dataset-1_walk_normal_001.bvh").read_bytes()
    with pytest.raises(MocapFormatError):
        parse_bvh(raw[: len(raw) // 2 - 7], "half.bvh")
