"""The malformed-file corpus of issue 21, generated into a folder (no committed blobs).

:func:`make_corpus` writes every case and returns ``{name: (path, expect)}`` where ``expect`` is
``"error"`` (every command that reads the file must refuse it in one line naming it) or
``"ok"`` (a valid file: commands succeed on it), ``"short"`` (1 or 2 frames: too short to
train on or to seed), ``"deep"`` (a 5,001-joint chain) or ``"jump"`` (values within the bounds
but a root that jumps 90 km in a frame): commands succeed on those or refuse them for a reason
of their own, in one line naming the file.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

FPS = 30
N_FRAMES = 40
#: the base skeleton: a root with translation, three limbs with end sites
HIERARCHY = """HIERARCHY
ROOT Hips
{
\tOFFSET 0.0 90.0 0.0
\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
\tJOINT LeftLeg
\t{
\t\tOFFSET 10.0 -40.0 0.0
\t\tCHANNELS 3 Zrotation Xrotation Yrotation
\t\tEnd Site
\t\t{
\t\t\tOFFSET 0.0 -40.0 0.0
\t\t}
\t}
\tJOINT RightLeg
\t{
\t\tOFFSET -10.0 -40.0 0.0
\t\tCHANNELS 3 Zrotation Xrotation Yrotation
\t\tEnd Site
\t\t{
\t\t\tOFFSET 0.0 -40.0 0.0
\t\t}
\t}
\tJOINT Spine
\t{
\t\tOFFSET 0.0 30.0 0.0
\t\tCHANNELS 3 Zrotation Xrotation Yrotation
\t\tEnd Site
\t\t{
\t\t\tOFFSET 0.0 30.0 0.0
\t\t}
\t}
}
"""
N_CHANNELS = 15


def walk_values(n_frames: int = N_FRAMES) -> np.ndarray:
    """A plausible walk: the root moves forward in Z, the legs swing, the spine sways."""
    t = np.arange(n_frames) / FPS
    v = np.zeros((n_frames, N_CHANNELS))
    v[:, 1] = 90.0 + 2.0 * np.sin(4 * np.pi * t)
    v[:, 2] = 120.0 * t
    v[:, 7] = 30.0 * np.sin(2 * np.pi * t)
    v[:, 10] = -30.0 * np.sin(2 * np.pi * t)
    v[:, 12] = 5.0 * np.sin(2 * np.pi * t)
    return v


def motion_text(
    values: np.ndarray,
    frames: str | None = None,
    frame_time: str = "0.0333333",
    hierarchy: str = HIERARCHY,
) -> str:
    rows = "\n".join(" ".join(f"{x:.6g}" for x in r) for r in values)
    frames = str(len(values)) if frames is None else frames
    return f"{hierarchy}MOTION\nFrames: {frames}\nFrame Time: {frame_time}\n{rows}\n"


def chain_bvh(n_joints: int, n_frames: int = 3) -> str:
    """A single chain of ``n_joints`` joints (root with translation), a deep hierarchy."""
    lines = [
        "HIERARCHY",
        "ROOT J0",
        "{",
        "OFFSET 0 0 0",
        "CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation",
    ]
    for j in range(1, n_joints):
        lines += [f"JOINT J{j}", "{", "OFFSET 0 1 0", "CHANNELS 3 Zrotation Xrotation Yrotation"]
    lines += ["End Site", "{", "OFFSET 0 1 0", "}"]
    lines += ["}"] * n_joints
    n_ch = 6 + 3 * (n_joints - 1)
    rng = np.random.default_rng(0)
    rows = []
    for f in range(n_frames):
        r = np.round(rng.normal(0, 1, n_ch), 3)
        r[:3] = (0.0, 0.0, float(f))
        rows.append(" ".join(f"{x:g}" for x in r))
    lines += ["MOTION", f"Frames: {n_frames}", "Frame Time: 0.0333333", *rows]
    return "\n".join(lines) + "\n"


SKEL_NAMES = ["Hips", "LeftUpLeg", "LeftFoot", "RightUpLeg", "RightFoot"]
SKEL_PARENTS = [-1, 0, 1, 0, 3]


def skel_text(names: list[str] = SKEL_NAMES, parents: list[int] = SKEL_PARENTS) -> str:
    p = len(names)
    adj = np.zeros((p, p), dtype=int)
    for j, q in enumerate(parents):
        if q >= 0:
            adj[q, j] = 1
    return ",".join(names) + "\n" + "\n".join(",".join(map(str, r)) for r in adj) + "\n"


def point_positions(n_frames: int = N_FRAMES) -> np.ndarray:
    t = np.arange(n_frames) / FPS
    base = np.array([[0, 90, 0], [10, 50, 0], [10, 10, 0], [-10, 50, 0], [-10, 10, 0]], float)
    pos = np.broadcast_to(base, (n_frames, 5, 3)).copy()
    pos[:, :, 2] += 120.0 * t[:, None]
    pos[:, 2, 2] += 20 * np.sin(2 * np.pi * t)
    pos[:, 4, 2] -= 20 * np.sin(2 * np.pi * t)
    return pos


def csv_text(pos: np.ndarray) -> str:
    return "\n".join(",".join(f"{x:.5f}" for x in r) for r in pos.reshape(len(pos), -1)) + "\n"


def _bvh_cases() -> dict[str, tuple[bytes | str | None, str]]:
    good = motion_text(walk_values())
    lines = good.splitlines()
    motion_at = lines.index("MOTION")
    v = walk_values()
    cases: dict[str, tuple[bytes | str | None, str]] = {"valid": (good, "ok")}
    cases["empty"] = ("", "error")
    cases["whitespace_only"] = ("\n \n\t\n", "error")
    cases["binary_garbage"] = (np.random.default_rng(0).bytes(3000), "error")
    cases["utf16"] = (good.encode("utf-16"), "error")
    cases["truncated_header"] = ("\n".join(lines[:12]) + "\n", "error")
    cases["truncated_motion"] = (good[: len(good) - len(lines[-1]) // 2 - 1], "error")
    cases["missing_motion"] = ("\n".join(lines[:motion_at]) + "\n", "error")
    cases["motion_without_frames"] = ("\n".join(lines[: motion_at + 1]) + "\n", "error")
    cases["bad_channel_count"] = (
        good.replace("CHANNELS 3 Zrotation", "CHANNELS 4 Zrotation", 1),
        "error",
    )
    cases["unknown_channel"] = (
        good.replace("Xrotation Yrotation\n", "Wrotation Yrotation\n", 1),
        "error",
    )
    cases["row_too_short"] = (
        motion_text(v).replace(lines[motion_at + 5], lines[motion_at + 5].rsplit(" ", 1)[0]),
        "error",
    )
    cases["row_too_long"] = (
        good.replace(lines[motion_at + 5], lines[motion_at + 5] + " 1.0"),
        "error",
    )
    cases["text_value"] = (
        good.replace(lines[motion_at + 6], "abc " + lines[motion_at + 6][2:]),
        "error",
    )
    for name, col, value in [
        ("nan_value", 4, np.nan),
        ("inf_value", 4, np.inf),
        ("angle_1e308", 7, 1e308),
        ("position_1e200", 0, 1e200),
        ("position_1e8", 0, 1e8),
        ("angle_1e7", 7, 1e7),
    ]:
        w = walk_values()
        w[5, col] = value
        cases[name] = (motion_text(w), "error")
    cases["offset_1e300"] = (good.replace("OFFSET 10.0 -40.0", "OFFSET 1e300 -40.0", 1), "error")
    for name, ft in [
        ("frame_time_0", "0"),
        ("frame_time_negative", "-1"),
        ("frame_time_1e300", "1e300"),
        ("frame_time_1e-300", "1e-300"),
        ("frame_time_nan", "nan"),
        ("frame_time_text", "fast"),
        ("frame_time_20s", "20"),
    ]:
        cases[name] = (motion_text(v, frame_time=ft), "error")
    cases["zero_frames"] = (motion_text(v[:0]), "error")
    cases["frames_more_than_rows"] = (motion_text(v, frames="41"), "error")
    cases["frames_fewer_than_rows"] = (motion_text(v, frames="39"), "error")
    cases["frames_1e12"] = (motion_text(v, frames="1000000000000"), "error")
    cases["frames_text"] = (motion_text(v, frames="many"), "error")
    cases["duplicate_joint"] = (good.replace("JOINT RightLeg", "JOINT LeftLeg"), "error")
    cases["unbalanced_braces"] = (good.replace("\t}\n\tJOINT Spine", "\tJOINT Spine", 1), "error")
    cases["offset_two_numbers"] = (
        good.replace("OFFSET 10.0 -40.0 0.0", "OFFSET 10.0 -40.0", 1),
        "error",
    )
    cases["two_roots"] = (good.replace("MOTION", "ROOT Other\n{\nOFFSET 0 0 0\n}\nMOTION"), "error")
    cases["one_frame"] = (motion_text(v[:1]), "short")
    cases["two_frames"] = (motion_text(v[:2]), "short")
    cases["chain_5001"] = (chain_bvh(5001), "deep")
    jump = walk_values()
    jump[5, 0] = 9e6  # within the bounds, but 90 km in one frame: a strip cannot be drawn
    cases["position_jump_9e6"] = (motion_text(jump), "jump")
    cases["directory"] = (None, "error")
    return cases


def _csv_cases() -> dict[str, tuple[str | None, str, str | None]]:
    """(csv text, expect, skel text or None for no .skel beside it)."""
    pos = point_positions(4 * N_FRAMES)  # 1.3 s at the 120 fps a position CSV is read at
    good = csv_text(pos)
    lines = good.splitlines()
    skel = skel_text()
    cases: dict[str, tuple[str | None, str, str | None]] = {"csv_valid": (good, "ok", skel)}
    ragged = list(lines)
    ragged[3] = ragged[3].rsplit(",", 2)[0]
    cases["csv_ragged"] = ("\n".join(ragged) + "\n", "error", skel)
    text = list(lines)
    text[4] = "x," + text[4].split(",", 1)[1]
    cases["csv_text_cell"] = ("\n".join(text) + "\n", "error", skel)
    header = ",".join(f"{n}.{a}" for n in SKEL_NAMES for a in "xyz")
    cases["csv_names_header"] = (header + "\n" + good, "error", skel)
    cases["csv_empty"] = ("", "error", skel)
    cases["csv_missing_skel"] = (good, "error", None)
    cases["csv_skel_other_points"] = (good, "error", skel_text(SKEL_NAMES[:3], SKEL_PARENTS[:3]))
    cases["csv_skel_bad_matrix"] = (good, "error", ",".join(SKEL_NAMES) + "\n1,0\n")
    nan = pos.copy()
    nan[3, 1, 0] = np.nan
    cases["csv_nan"] = (csv_text(nan).replace("nan", "nan"), "error", skel)
    big = pos.copy()
    big[3, 1, 0] = 1e200
    cases["csv_position_1e200"] = (
        "\n".join(",".join(repr(float(x)) for x in r) for r in big.reshape(len(big), -1)) + "\n",
        "error",
        skel,
    )
    cases["csv_one_frame"] = (csv_text(pos[:1]), "short", skel)
    return cases


def case_kinds() -> dict[str, str]:
    """``{case name: expect}`` of every case, without writing anything."""
    kinds = {name: expect for name, (_c, expect) in _bvh_cases().items()}
    kinds |= {name: expect for name, (_c, expect, _s) in _csv_cases().items()}
    return kinds


def make_corpus(root: Path) -> dict[str, tuple[Path, str]]:
    """Write every case under ``root`` (one folder per case, so each CSV has its own .skel)."""
    out: dict[str, tuple[Path, str]] = {}
    for name, (content, expect) in _bvh_cases().items():
        folder = root / name
        folder.mkdir(parents=True)
        path = folder / f"{name}.bvh"
        if content is None:
            path.mkdir()
        elif isinstance(content, bytes):
            path.write_bytes(content)
        else:
            path.write_text(content)
        out[name] = (path, expect)
    for name, (content, expect, skel) in _csv_cases().items():
        folder = root / name
        folder.mkdir(parents=True)
        path = folder / f"{name}.csv"
        path.write_text(content or "")
        if skel is not None:
            (folder / "body.skel").write_text(skel)
        out[name] = (path, expect)
    return out
