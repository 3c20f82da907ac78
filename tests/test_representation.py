"""The invertible representation on the real clips: BVH/CSV -> rows -> motion reproduces every
joint at every frame (root trajectory included), rows -> motion -> rows is the identity, exp maps
are continuous, the MoDa BVH clips keep the paper's 52 dimensions."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from affectmotion.errors import ConfigError
from affectmotion.mocap.positions import PointMotion
from affectmotion.mocap.resample import resample
from affectmotion.representation import (
    PointRepresentation,
    Representation,
    RootStart,
    RotationRepresentation,
)
from affectmotion.representation.expmap import matrices_to_expmap
from affectmotion.representation.layout import ROOT_DELTAS

TOL_CM = 0.1  # the bound, in file units (Bandai: cm; MoDa: the file's units)


@pytest.fixture(scope="module")
def bandai_walk(all_bvh, bandai_walk_paths):
    return [all_bvh[p] for p in bandai_walk_paths]


@pytest.fixture(scope="module")
def moda_bvh(all_bvh, moda_bvh_paths):
    return [all_bvh[p] for p in moda_bvh_paths]


@pytest.fixture(scope="module")
def bandai_rep(bandai_walk):
    return Representation().fit(bandai_walk)


def _ancestors(rep: Representation) -> list[int]:
    return list(rep.ancestors_)


_POSITIONS: dict[int, tuple[object, np.ndarray]] = {}


def _positions(m) -> np.ndarray:
    """FK of an original clip, computed once per test session (the cache holds the motion, so
    its id cannot be reused by another object)."""
    hit = _POSITIONS.get(id(m))
    if hit is None or hit[0] is not m:
        hit = _POSITIONS[id(m)] = (m, m.positions(True))
    return hit[1]


def _bvh_error(rep: Representation, m, restored) -> tuple[float, np.ndarray]:
    """Max error over body points (every joint and end site except the mover's ancestors, which
    the representation holds fixed), and the per-frame max over all points."""
    orig, back = _positions(m), restored.positions(True)
    err = np.linalg.norm(orig - back, axis=-1)  # (F, P)
    body = np.setdiff1d(np.arange(err.shape[1]), _ancestors(rep))
    return float(err[:, body].max()), err.max(axis=1)


def _check_bvh_roundtrip(rep: Representation, m, *, own_skeleton: bool, rows=None) -> float:
    rows = rep.transform(m) if rows is None else rows
    assert rows.dtype == np.float32 and rows.shape == (m.n_frames, rep.n_dims_)
    restored = rep.inverse_transform(
        rows, start=rep.root_start(m), skeleton=m.skeleton if own_skeleton else None
    )
    assert restored.n_frames == m.n_frames and restored.fps == m.fps
    body_err, per_frame = _bvh_error(rep, m, restored)
    assert body_err < TOL_CM, f"{m.name}: joints off by {body_err} after the round trip"
    anc_cols = [c for a in _ancestors(rep) for c in m.skeleton.position_columns(a)]
    if anc_cols and np.ptp(m.values[:, anc_cols], axis=0).max() == 0:
        # a static ancestor (joint_Root in almost every Bandai file) comes back exactly too
        assert per_frame.max() < TOL_CM, m.name
    return body_err


def test_bandai_walk_roundtrip_fitted_per_clip(bandai_walk):
    worst = 0.0
    for k, m in enumerate(bandai_walk):
        rep = Representation()
        (rows,) = rep.fit_transform([m])
        if k % 50 == 0:  # fit_transform is fit then transform, with the features computed once
            np.testing.assert_array_equal(rows, rep.transform(m))
        worst = max(worst, _check_bvh_roundtrip(rep, m, own_skeleton=False, rows=rows))
    assert worst < 1e-3  # float32 rows: in practice ~1e-5 cm


def test_bandai_walk_roundtrip_fitted_on_all(bandai_rep, bandai_walk):
    worst = max(_check_bvh_roundtrip(bandai_rep, m, own_skeleton=True) for m in bandai_walk)
    # the bound. Bone-offset position channels are held at the first fitted clip's
    # values; dataset-1_walk_normal_002's LowerLeg_R offset differs from them by 0.04 cm.
    assert worst < 0.1


def test_bandai_walk_is_body_centric(bandai_rep, bandai_walk):
    """The root features exist and the absolute Hips position is not an input, even though a few
    files translate joint_Root instead of Hips."""
    names = bandai_rep.dim_names_
    for root in ("root.heading_delta", "root.velocity.side", "root.velocity.forward"):
        assert root in names
    assert "root.height" in names and "root.tilt.x" in names and "root.tilt.z" in names
    assert not any(n.startswith(("Hips.", "joint_Root.")) for n in names), names
    assert "LowerLeg_L.expmap.y" in names
    assert bandai_rep.n_dims_ == len(names) == len(set(names))
    expmaps = [n for n in names if ".expmap." in n]
    assert len(expmaps) == 60  # 20 joints below Hips x 3
    # the forward velocity is positive: every clip walks forward in its own heading frame
    k = names.index("root.velocity.forward")
    for m in bandai_walk[::20]:
        rows = bandai_rep.transform(m)
        fwd = rows[:, k] * bandai_rep.std_[k] + bandai_rep.mean_[k]
        assert np.median(fwd) > 0.5, m.name  # cm per frame at 30 fps


def test_standardised_rows(bandai_rep, bandai_walk):
    rows = np.concatenate([bandai_rep.transform(m) for m in bandai_walk])
    big = bandai_rep.std_ > 10 * bandai_rep.std_floor
    np.testing.assert_allclose(rows.mean(axis=0), 0.0, atol=1e-3)
    np.testing.assert_allclose(rows.std(axis=0)[big], 1.0, atol=1e-3)


def test_moda_bvh_roundtrip(moda_bvh):
    rep_all = Representation().fit(moda_bvh)
    for m in moda_bvh:
        assert _check_bvh_roundtrip(Representation().fit([m]), m, own_skeleton=False) < 1e-3
        # two actors with different bone lengths: the inverse takes each clip's own skeleton
        assert _check_bvh_roundtrip(rep_all, m, own_skeleton=True) < 1e-3
    lengths = {tuple(np.round(m.skeleton.bone_lengths(), 3)) for m in moda_bvh}
    assert len(lengths) == 2


def test_moda_bvh_at_30fps_has_the_papers_52_dimensions(moda_bvh):
    clips = [resample(m, 30.0) for m in moda_bvh]
    rep = Representation().fit(clips)
    assert rep.n_dims_ == 52
    assert len(rep.all_names_) == 73  # 72 channels: 6 root -> 7 body-centric values
    for m in clips:
        _check_bvh_roundtrip(rep, m, own_skeleton=True)


def test_moda_positions_roundtrip(moda_csv):
    clips = list(moda_csv.values())
    rep_all = Representation().fit(clips)
    assert rep_all.kind_ == "positions"
    for m in clips:
        for rep in (Representation().fit([m]), rep_all):
            back = rep.inverse_transform(rep.transform(m), start=rep.root_start(m))
            assert isinstance(back, PointMotion) and back.names == m.names
            err = np.linalg.norm(back.positions - m.positions, axis=-1).max()
            assert err < 1e-3, f"{m.name}: {err}"


def test_inverse_without_start_begins_at_origin_facing_z(bandai_rep, bandai_walk):
    m = bandai_walk[40]
    back = bandai_rep.inverse_transform(bandai_rep.transform(m))
    start = bandai_rep.root_start(back)
    assert start.heading == pytest.approx(0.0, abs=1e-5)
    assert (start.x, start.z) == pytest.approx((0.0, 0.0), abs=1e-5)
    # and the whole trajectory is the original one, moved rigidly
    shifted = bandai_rep.inverse_transform(bandai_rep.transform(m), start=RootStart(1.0, 50, -20))
    d_orig = np.linalg.norm(np.diff(back.positions()[:, 1], axis=0), axis=1)
    d_shift = np.linalg.norm(np.diff(shifted.positions()[:, 1], axis=0), axis=1)
    np.testing.assert_allclose(d_orig, d_shift, atol=1e-4)
    assert bandai_rep.root_start(shifted).heading == pytest.approx(1.0, abs=1e-5)


# -- inverse then forward: arbitrary rows survive ---------------------------------------------


def _arbitrary_bvh_rows(rep: Representation, n: int, rng: np.random.Generator) -> np.ndarray:
    """Random rows in the representation's domain: heading change below pi, every joint's exp
    map shorter than pi/2 (so the forward's continuity choice is the one we drew), tilt about the
    vertical zero (the heading takes it)."""
    raw = np.tile(rep.constants_, (n, 1))
    names = rep.all_names_
    raw[:, 0] = rng.uniform(-0.5, 0.5, n)  # heading change (rad/frame)
    raw[:, 1:3] = rng.normal(0, 5, (n, 2))  # ground velocity
    raw[:, 3] = rng.uniform(20, 150, n)  # height
    joints = sorted({nm.rsplit(".", 2)[0] for nm in names if ".expmap." in nm})
    for j in [*joints, "root.tilt"]:
        cols = [
            names.index(f"{j}.{a}") if j == "root.tilt" else names.index(f"{j}.expmap.{a}")
            for a in "xyz"
        ]
        vec = rng.normal(0, 1, (n, 3))
        if j == "root.tilt":
            vec[:, 1] = 0.0
        vec *= (rng.uniform(0, 1.4, n) / np.linalg.norm(vec, axis=1))[:, None]
        keep = rep.keep_[cols]
        raw[:, np.array(cols)[keep]] = vec[:, keep]
    for k, c in enumerate(np.flatnonzero(rep.keep_)):
        if ".expmap." not in names[c] and not names[c].startswith("root."):
            raw[:, c] = rep.mean_[k] + rng.normal(0, 1, n) * rep.std_[k]  # e.g. bone offsets
    rows = (raw[:, rep.keep_] - rep.mean_) / rep.std_
    return rows


def _assert_rows_survive(rep: Representation, rows: np.ndarray, skeleton=None) -> None:
    motion = rep.inverse_transform(rows, start=RootStart(0.3, 10.0, -5.0), skeleton=skeleton)
    again = rep.transform(motion)
    # frame 0 has no predecessor: its heading/velocity entries repeat frame 1's
    delta = [
        k
        for k, nm in enumerate(rep.dim_names_)
        if nm in ("root.heading_delta", "root.velocity.side", "root.velocity.forward")
    ]
    np.testing.assert_allclose(again[1:], rows[1:], atol=2e-4, rtol=1e-5)
    rest = np.setdiff1d(np.arange(rows.shape[1]), delta)
    np.testing.assert_allclose(again[0, rest], rows[0, rest], atol=2e-4, rtol=1e-5)
    np.testing.assert_allclose(again[0, delta], again[1, delta], atol=1e-5)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_inverse_then_transform_is_identity_bandai(bandai_rep, seed):
    rng = np.random.default_rng(seed)
    _assert_rows_survive(bandai_rep, _arbitrary_bvh_rows(bandai_rep, 200, rng))


def test_inverse_then_transform_is_identity_moda(moda_bvh):
    rep = Representation().fit(moda_bvh)
    rng = np.random.default_rng(5)
    _assert_rows_survive(rep, _arbitrary_bvh_rows(rep, 300, rng))
    # with the other actor's bone lengths too
    _assert_rows_survive(rep, _arbitrary_bvh_rows(rep, 50, rng), skeleton=moda_bvh[-1].skeleton)


def test_inverse_then_transform_is_identity_positions(moda_csv):
    clips = list(moda_csv.values())
    rep = Representation().fit(clips)
    rng = np.random.default_rng(3)
    n = 150
    rows = rep.transform(clips[2])[:n].astype(np.float64)
    # arbitrary root motion and arbitrary body points, except the hip line, which defines the
    # heading and so must lie along the heading frame's side axis, as it does in any real frame
    names = rep.dim_names_
    h = names.index("root.heading_delta")
    rows[:, h] = (rng.uniform(-0.5, 0.5, n) - rep.mean_[h]) / rep.std_[h]
    pts = [k for k, nm in enumerate(names) if not nm.startswith("root.")]
    rows[:, pts] += rng.normal(0, 0.5, (n, len(pts)))
    left, right = (rep.point_names_[i] for i in rep.hip_pair_)
    lz, rz = names.index(f"{left}.z"), names.index(f"{right}.z")
    lz_raw = rows[:, lz] * rep.std_[lz] + rep.mean_[lz]
    rows[:, rz] = (lz_raw - rep.mean_[rz]) / rep.std_[rz]
    _assert_rows_survive(rep, rows)


# -- exp maps are continuous on every shared clip ---------------------------------------------


def test_expmaps_continuous_on_every_shared_clip(all_bvh):
    for path, m in all_bvh.items():
        local = m.skeleton.local_rotations(m.values)
        exp = matrices_to_expmap(local)  # (F, J, 3)
        jump = np.linalg.norm(np.diff(exp, axis=0), axis=-1)
        assert jump.max() < np.pi / 2, (
            f"{path}: exp map jump {jump.max():.3f} at joint "
            f"{m.skeleton.names[int(np.argmax(jump.max(axis=0)))]}"
        )
        # and they encode the same rotations
        if path.name.endswith("_001.bvh") or "moda" in path.parts:
            from affectmotion.representation.expmap import expmap_to_matrices

            np.testing.assert_allclose(expmap_to_matrices(exp), local, atol=1e-9)


def test_representation_expmaps_continuous(bandai_rep, bandai_walk, moda_bvh):
    reps = [(bandai_rep, bandai_walk), (Representation().fit(moda_bvh), moda_bvh)]
    for rep, clips in reps:
        names = rep.all_names_
        groups = sorted({nm.rsplit(".", 2)[0] for nm in names if ".expmap." in nm})
        triples = [[names.index(f"{g}.expmap.{a}") for a in "xyz"] for g in groups]
        triples.append([names.index(f"root.tilt.{a}") for a in "xyz"])
        for m in clips:
            raw = np.tile(rep.constants_, (m.n_frames, 1))
            raw[:, rep.keep_] = rep.transform(m) * rep.std_ + rep.mean_
            for t in triples:
                jump = np.linalg.norm(np.diff(raw[:, t], axis=0), axis=1)
                assert jump.max() < np.pi / 2, f"{m.name}: {names[t[0]]} jumps {jump.max()}"


def test_expmap_stays_continuous_through_half_turns():
    """A joint turning steadily from 0 past 180 degrees (to 340): the exp map keeps growing
    along the same axis instead of flipping to the short way round. (Beyond a full turn the
    angle wraps; no joint of a body does that, and the root's heading is handled separately.)"""
    from scipy.spatial.transform import Rotation

    angles = np.linspace(0, np.deg2rad(340), 200)
    axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    mats = Rotation.from_rotvec(angles[:, None] * axis).as_matrix()
    exp = matrices_to_expmap(mats)
    assert np.linalg.norm(np.diff(exp, axis=0), axis=1).max() < 0.1
    np.testing.assert_allclose(np.linalg.norm(exp, axis=1), angles, atol=1e-9)
    np.testing.assert_allclose(Rotation.from_rotvec(exp).as_matrix(), mats, atol=1e-9)


# -- state, errors ----------------------------------------------------------------------------


def test_state_roundtrip_is_json_and_equivalent(bandai_rep, moda_csv, bandai_walk):
    clip = next(iter(moda_csv.values()))
    for rep, m in [(bandai_rep, bandai_walk[3]), (Representation().fit([clip]), clip)]:
        arrays, meta = rep.to_state()
        meta2 = json.loads(json.dumps(meta))
        assert all(isinstance(v, np.ndarray) for v in arrays.values())
        again = Representation.from_state({k: np.array(v) for k, v in arrays.items()}, meta2)
        assert again.dim_names_ == rep.dim_names_
        np.testing.assert_array_equal(again.transform(m), rep.transform(m))
        a = again.inverse_transform(rep.transform(m))
        b = rep.inverse_transform(rep.transform(m))
        pa = a.positions if isinstance(a, PointMotion) else a.positions(True)
        pb = b.positions if isinstance(b, PointMotion) else b.positions(True)
        np.testing.assert_allclose(pa, pb, atol=1e-9)


def test_joint_expmaps_are_relative_to_the_mean_rotation(bandai_rep, bandai_walk):
    # Bandai's upper legs rest near a half-turn about Z: as plain exp maps their takes fall on
    # either side of the |theta| = pi shell (two modes, std 2.2 rad); relative to the mean
    # rotation every joint's exp map stays small and unimodal
    names = bandai_rep.dim_names_
    std = dict(zip(names, bandai_rep.std_, strict=True))
    mean = dict(zip(names, bandai_rep.mean_, strict=True))
    legs = [n for n in names if n.startswith("UpperLeg_") and ".expmap." in n]
    assert len(legs) == 6
    assert max(std[n] for n in names if ".expmap." in n) < 0.7
    assert max(abs(mean[n]) for n in names if ".expmap." in n) < 0.3
    k = bandai_rep.rot_joints_.index(bandai_rep.skeleton_.names.index("UpperLeg_L"))
    angle = np.degrees(Rotation.from_matrix(bandai_rep.ref_rotations_[k]).magnitude())
    assert angle > 150  # the reference really is near the half-turn
    # a state written before reference rotations loads as plain exp maps
    arrays, meta = bandai_rep.to_state()
    del arrays["ref_rotations"]
    old = Representation.from_state(arrays, meta)
    np.testing.assert_array_equal(
        old.ref_rotations_, np.tile(np.eye(3), (len(old.rot_joints_), 1, 1))
    )


def test_user_errors(bandai_rep, bandai_walk, moda_bvh, moda_csv):
    with pytest.raises(ConfigError, match="not fitted"):
        Representation().transform(bandai_walk[0])
    with pytest.raises(ConfigError, match="at least one"):
        Representation().fit([])
    with pytest.raises(ConfigError, match="resample"):
        Representation().fit([bandai_walk[0], moda_bvh[0]])
    with pytest.raises(ConfigError, match="skeleton"):
        bandai_rep.transform(resample(moda_bvh[0], 30.0))
    with pytest.raises(ConfigError, match="does not have the skeleton"):
        bandai_rep.transform(next(iter(moda_csv.values())))
    with pytest.raises(ConfigError, match="shape"):
        bandai_rep.inverse_transform(np.zeros((4, bandai_rep.n_dims_ + 1)))
    rows = np.zeros((4, bandai_rep.n_dims_))
    rows[2, 3] = np.nan
    with pytest.raises(ConfigError, match="NaN"):
        bandai_rep.inverse_transform(rows)
    with pytest.raises(ConfigError, match="structure"):
        bandai_rep.inverse_transform(
            np.zeros((4, bandai_rep.n_dims_)), skeleton=moda_bvh[0].skeleton
        )


# -- kinds, column layout, stepwise inverse ---------------------------------------------------


def test_a_representation_becomes_the_kind_of_its_motions(bandai_rep, moda_csv):
    clip = next(iter(moda_csv.values()))
    points = Representation().fit([clip])
    assert type(bandai_rep) is RotationRepresentation and bandai_rep.kind_ == "bvh"
    assert type(points) is PointRepresentation and points.kind_ == "positions"
    for rep in (bandai_rep, points):
        arrays, meta = rep.to_state()
        assert type(Representation.from_state(arrays, meta)) is type(rep)
        assert type(type(rep).from_state(arrays, meta)) is type(rep)
    arrays, meta = points.to_state()
    with pytest.raises(ConfigError, match="not a RotationRepresentation"):
        RotationRepresentation.from_state(arrays, meta)
    with pytest.raises(ConfigError, match="unknown representation kind"):
        Representation.from_state(arrays, {**meta, "kind": "quaternions"})
    with pytest.raises(ConfigError, match="not a BVH motion"):
        RotationRepresentation().fit([clip])


def test_shipped_checkpoints_name_the_generic_class_and_load_as_their_kind():
    """Files written before the representation split name the generic class path
    (bandai-walk still does, so that path stays tested); retrained ones (moda-positions) name
    their own class. Both load as their kind."""
    from affectmotion.model.checkpoint import load_checkpoint
    from affectmotion.pretrained import model_path

    generic = "affectmotion.representation.pipeline:Representation"
    own = {
        RotationRepresentation: "affectmotion.representation.rotations:RotationRepresentation",
        PointRepresentation: "affectmotion.representation.points:PointRepresentation",
    }
    for name, kind, written in (
        ("bandai-walk", RotationRepresentation, generic),
        ("moda-positions", PointRepresentation, own[PointRepresentation]),
    ):
        with np.load(model_path(name)) as z:
            meta = json.loads(z["__meta__"].tobytes().decode("utf-8"))
        assert meta["representation"]["class"] == written
        assert type(load_checkpoint(model_path(name)).representation) is kind


def test_the_column_layout_says_which_raw_column_is_which(bandai_rep, moda_csv):
    names = np.array(bandai_rep.all_names_)
    lay = bandai_rep.layout_
    assert lay.names == bandai_rep.all_names_ and lay.part_columns.stop == len(names)
    assert list(names[lay.root_deltas]) == list(ROOT_DELTAS)
    assert names[lay.height] == "root.height"
    assert list(names[lay.tilt_columns]) == ["root.tilt.x", "root.tilt.y", "root.tilt.z"]
    joints = names[lay.part_columns].reshape(-1, 3)
    assert [j[0].rsplit(".", 2)[0] for j in joints] == list(lay.parts)
    assert all(j[0].endswith(".expmap.x") and j[2].endswith(".expmap.z") for j in joints)
    raw = np.arange(2.0 * len(names)).reshape(2, -1)
    np.testing.assert_array_equal(lay.parts_of(raw)[1, 0], raw[1, 7:10])
    np.testing.assert_array_equal(lay.height_of(raw), raw[:, 3])
    np.testing.assert_array_equal(
        lay.assemble(raw[:, :3], raw[:, 3:4], raw[:, 4:7], raw[:, 7:]), raw
    )
    clip = next(iter(moda_csv.values()))
    points = Representation().fit([clip]).layout_
    assert points.parts == tuple(clip.names[1:]) and points.tilt_columns == slice(4, 4)
    assert points.names[4:7] == [f"{clip.names[1]}.{a}" for a in "xyz"]


def test_the_stepwise_inverse_is_the_inverse_frame_by_frame(bandai_rep, bandai_walk, moda_csv):
    clip = next(iter(moda_csv.values()))
    starts = [RootStart(0.4, 30.0, -20.0), RootStart(-1.0, 0.0, 5.0)]
    for rep, m in ((bandai_rep, bandai_walk[7]), (Representation().fit([clip]), clip)):
        rows = rep.transform(m)[:40]
        steps = rep.stepwise()
        # two trajectories at once: the same clip from two starts
        track = steps.start(starts)
        frames = []
        for t in range(len(rows)):
            pair = np.stack([rows[t], rows[t]])
            poses, track = steps.step(pair, track, None if t else np.zeros(2, bool))
            frames.append(poses)
        for i, start in enumerate(starts):
            back = rep.inverse_transform(rows, start=start)
            if isinstance(back, PointMotion):
                want = back.positions
                assert frames[0].channels is None
            else:
                want = back.positions(True)
                got = np.stack([f.channels[i] for f in frames])
                np.testing.assert_allclose(got, back.values, atol=1e-6)
            got = np.stack([f.positions[i] for f in frames])
            np.testing.assert_allclose(got, want, atol=1e-6)
            assert got.shape[1] == len(steps.point_names) == len(steps.point_parents)
            root = np.stack([f.root_position[i] for f in frames])
            np.testing.assert_allclose(root, want[:, steps.root_point], atol=1e-9)
        assert steps.empty().positions.shape == (0, len(steps.point_names), 3)


@pytest.mark.parametrize("order", ["ZXY", "XYZ", "ZYX", "YXZ", "XZY", "YZX", "ZXZ"])
def test_stepwise_euler_angles_are_scipys(order: str) -> None:
    """The stepwise inverse reads Euler angles off the matrices in closed form: scipy's
    ``as_euler`` to float rounding, at gimbal lock too, and the continuity rule picks the same
    equivalent as scipy's angles with that rule."""
    from affectmotion.representation.stepwise import euler_step, matrices_to_euler

    mats = Rotation.random(600, random_state=4).as_matrix()
    lock = (0.0, 180.0) if order[0] == order[2] else (90.0, -90.0)  # the middle angle's
    locked = Rotation.from_euler(order, [[10, lock[0], 30], [5, lock[1], 0]], degrees=True)
    mats = np.concatenate([mats, locked.as_matrix()]).reshape(2, 301, 3, 3)
    with pytest.warns(UserWarning, match="Gimbal lock"):
        want = Rotation.from_matrix(mats.reshape(-1, 3, 3)).as_euler(order, degrees=True)
    with pytest.warns(UserWarning, match="Gimbal lock"):
        got = matrices_to_euler(mats, order)
    np.testing.assert_allclose(got.reshape(-1, 3), want, atol=1e-9)
    prev = np.random.default_rng(0).uniform(-720, 720, (2, 301, 3))
    with pytest.warns(UserWarning, match="Gimbal lock"):
        stepped = euler_step(mats, order, prev)
    # the rule on scipy's angles: of the triple and its twin, each moved by whole turns next
    # to the previous frame's, the nearer (the triple itself on a tie)
    base = want.reshape(2, 301, 3)
    twin = base + np.array([180.0, 0.0, 180.0])
    twin[..., 1] = -base[..., 1] if order[0] == order[2] else 180.0 - base[..., 1]
    cands = np.stack([base, twin])
    cands += 360.0 * np.round((prev - cands) / 360.0)
    pick = np.argmin(np.abs(cands - prev).sum(axis=-1), axis=0)
    rule = np.where(pick[..., None] == 1, cands[1], cands[0])
    np.testing.assert_allclose(stepped, rule, atol=1e-9)
