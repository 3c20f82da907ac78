"""Window features: named, finite, invariant to heading/units, physically right on real walks."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from affectmotion.evaluate.body import Body, to_body
from affectmotion.evaluate.features import (
    FEATURE_NAMES,
    FEATURES,
    window_features,
    window_starts,
)
from affectmotion.evaluate.roles import roles_for
from affectmotion.mocap.bvh import read_bvh
from affectmotion.mocap.positions import PointMotion, read_position_csv

STYLES = ["happy", "proud", "normal", "sad", "angry", "not-confident", "tired", "active"]


@pytest.fixture(scope="module")
def walks(data_root):
    folder = data_root / "bandai/dataset-1/data"
    return {s: read_bvh(folder / f"dataset-1_walk_{s}_001.bvh") for s in STYLES}


def _as_points(motion, positions=None, fps=None) -> PointMotion:
    sk = motion.skeleton
    pos = motion.positions(include_end_sites=True) if positions is None else positions
    return PointMotion(
        sk.point_names(True), sk.point_parents(True), pos, fps or motion.fps, motion.name
    )


def _feat(body: Body) -> dict[str, np.ndarray]:
    wf = window_features(body)
    return dict(zip(wf.names, wf.values.T, strict=True))


def test_every_feature_is_named_and_finite(walks, data_root):
    assert list(FEATURES) == FEATURE_NAMES and len(set(FEATURE_NAMES)) == len(FEATURE_NAMES)
    clips = list(walks.values())
    clips.append(read_bvh(data_root / "moda/bvh/AV_8Walk_HVHA_Rep1.bvh"))
    clips.append(read_position_csv(data_root / "moda/positions/AV_StraightWalk_Mered_LVHA.csv"))
    for m in clips:
        wf = window_features(to_body(m))
        assert wf.values.shape == (len(wf.starts), len(FEATURE_NAMES))
        assert len(wf.starts) >= 1
        assert np.all(np.isfinite(wf.values)), m.name


def test_heading_translation_and_unit_invariance(walks):
    m = walks["happy"]
    base = window_features(to_body(m)).values
    pos = m.positions(include_end_sites=True)
    rot = Rotation.from_euler("y", 117, degrees=True).as_matrix()
    moved = pos @ rot.T + np.array([350.0, 0.0, -1200.0])
    turned = window_features(to_body(_as_points(m, moved))).values
    np.testing.assert_allclose(turned, base, rtol=1e-6, atol=1e-6)
    metres = window_features(to_body(_as_points(m, pos * 0.01))).values
    np.testing.assert_allclose(metres, base, rtol=1e-6, atol=1e-6)
    # a mirror image (left/right swapped by negating x) still faces forward
    mirrored = pos * np.array([-1.0, 1.0, 1.0])
    mir = _feat(to_body(_as_points(m, mirrored)))
    ref = _feat(to_body(m))
    for name in ("speed", "cadence", "trunk_flexion", "head_inclination", "arm_swing"):
        np.testing.assert_allclose(mir[name], ref[name], rtol=1e-6, atol=1e-6)


def test_speed_cadence_and_stride_match_the_recording(walks):
    for style in ("normal", "happy", "sad"):
        body = to_body(walks[style])
        f = _feat(body)
        pelvis = body.role("pelvis")
        step = np.hypot(*np.diff(pelvis[:, [0, 2]], axis=0).T)
        path_speed = step.sum() / (body.n_frames - 1) * body.fps
        assert np.mean(f["speed"]) == pytest.approx(path_speed, rel=0.1)
        # time steps independently: touch-downs of each toe (debounced by 0.5 s); a stride is
        # the interval between two touch-downs of the same foot, and holds two steps
        intervals = []
        for side in "lr":
            y = body.role(f"toe_{side}")[:, 1]
            low = y < np.percentile(y, 5) + 0.02
            downs = []
            for t in np.flatnonzero(low[1:] & ~low[:-1]) + 1:
                if not downs or t - downs[-1] > 0.5 * body.fps:
                    downs.append(t)
            intervals += np.diff(downs).tolist()
        counted = 2 * 60.0 * body.fps / np.median(intervals)
        assert np.median(f["cadence"]) == pytest.approx(counted, rel=0.08), style
        assert np.all(f["stride_length"] > 0.5)


def test_styles_differ_the_expected_way(walks):
    f = {s: {k: float(np.mean(v)) for k, v in _feat(to_body(m)).items()} for s, m in walks.items()}
    for fast in ("happy", "angry", "active"):
        for slow in ("sad", "tired", "not-confident"):
            assert f[fast]["speed"] > f[slow]["speed"]
            assert f[fast]["effort_weight"] > f[slow]["effort_weight"]
            assert f[fast]["jerk_mean"] > f[slow]["jerk_mean"]
    for down in ("sad", "tired", "not-confident"):
        assert f[down]["head_inclination"] > f["proud"]["head_inclination"]


def test_frozen_pose_has_no_motion(walks):
    m = walks["normal"]
    pos = np.repeat(m.positions(include_end_sites=True)[:1], 90, axis=0)
    f = _feat(to_body(_as_points(m, pos)))
    for name in ("speed", "cadence", "stride_length", "joint_speed_mean", "jerk_mean", "qom",
                 "effort_weight", "effort_flow", "arm_swing", "turn_rate"):  # fmt: skip
        np.testing.assert_allclose(f[name], 0.0, atol=1e-9, err_msg=name)
    np.testing.assert_allclose(f["effort_space"], 1.0)


def test_frame_rate_barely_changes_the_features(data_root):
    m = read_bvh(data_root / "moda/bvh/AV_8Walk_HVHA_Rep2.bvh")  # 120 fps
    f30 = _feat(to_body(m, fps=30.0))
    f60 = _feat(to_body(m, fps=60.0))
    for name in ("speed", "cadence", "stride_length", "trunk_flexion", "arm_swing", "qom"):
        a, b = np.mean(f30[name]), np.mean(f60[name])
        assert a == pytest.approx(b, rel=0.05, abs=0.5), name


def test_windows():
    starts, win = window_starts(150, 30.0)
    assert win == 60 and starts.tolist() == [0, 30, 60, 90]
    starts, win = window_starts(45, 30.0)
    assert starts.tolist() == [0] and win == 45
    starts, _ = window_starts(20, 30.0)
    assert len(starts) == 0


def test_short_clip_gives_no_rows(walks):
    body = to_body(walks["normal"]).slice(0, 20)
    wf = window_features(body)
    assert wf.values.shape == (0, len(FEATURE_NAMES))
    assert roles_for(walks["normal"]).kind == body.roles.kind


def test_savitzky_golay_matches_scipy():
    from scipy.signal import savgol_filter

    from affectmotion.evaluate.body import _savgol

    x = np.random.default_rng(0).normal(size=(50, 4, 3)).cumsum(axis=0)
    for deriv in (1, 2, 3):
        ours = _savgol(x, 7, 3, deriv, 1 / 30)
        ref = savgol_filter(x, 7, 3, deriv=deriv, delta=1 / 30, axis=0, mode="interp")
        np.testing.assert_allclose(ours, ref, rtol=1e-9, atol=1e-9 * np.abs(ref).max())


def test_body_caches_derived_quantities(walks):
    body = to_body(walks["normal"])
    calls = []
    first = body.cached("n", lambda: calls.append(1) or len(calls))
    assert body.cached("n", lambda: calls.append(1) or len(calls)) == first == 1
    assert body.kinematics() is body.kinematics()  # computed once
    assert body.slice(0, 10).cached("n", lambda: 7) == 7  # a slice has its own cache
