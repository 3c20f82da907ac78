"""Renderer: real Bandai/MoDa clips drawn where forward kinematics puts them; videos and strips."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import imageio.v3 as iio
import numpy as np
import pytest
from PIL import Image
from scipy import ndimage

from affectmotion.apps.render import (
    FrameRenderer,
    RenderClip,
    Style,
    load_render_clip,
    render_clips,
    render_file,
    render_files,
    render_strip,
    strip_image,
)
from affectmotion.apps.render.labels import label_texts
from affectmotion.apps.render.video import frame_indices
from affectmotion.cli.main import main
from affectmotion.errors import AffectMotionError, ConfigError, MocapFormatError
from affectmotion.mocap.bvh import read_bvh

WALK = "bandai/dataset-1/data/dataset-1_walk_normal_001.bvh"
WALK_HAPPY = "bandai/dataset-1/data/dataset-1_walk_happy_001.bvh"
MODA_BVH = "moda/bvh/AV_8Walk_Meredith_HVHA_Rep1.bvh"
MODA_CSV = "moda/positions/AV_StraightWalk_Mered_NVNA.csv"


@pytest.fixture(scope="module")
def walk(data_root: Path):
    return read_bvh(data_root / WALK)


@pytest.fixture(scope="module")
def walk_clip(walk) -> RenderClip:
    return RenderClip.from_motion(walk, title="normal")


def figure_mask(img: Image.Image, background=(255, 255, 255)) -> np.ndarray:
    arr = np.asarray(img).astype(int)
    return np.abs(arr - np.array(background)).max(axis=-1) > 40


def near(mask: np.ndarray, xy: np.ndarray, radius: int = 2) -> bool:
    """Any figure pixel within ``radius`` of pixel position ``xy``."""
    x, y = round(xy[0]), round(xy[1])
    h, w = mask.shape
    y0, y1, x0, x1 = (
        max(0, y - radius),
        min(h, y + radius + 1),
        max(0, x - radius),
        min(w, x + radius + 1),
    )
    return bool(mask[y0:y1, x0:x1].any())


def segment_distance(pix: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance from each pixel ``(N, 2)`` to each segment ``a[k] b[k]`` -> ``(N, K)``."""
    ab = b - a
    t = np.einsum("nkd,kd->nk", pix[:, None, :] - a[None], ab) / np.maximum((ab**2).sum(-1), 1e-9)
    t = np.clip(t, 0, 1)
    closest = a[None] + t[..., None] * ab[None]
    return np.linalg.norm(pix[:, None, :] - closest, axis=-1)


# -- units, axes, bones ---------------------------------------------------------------------------


def test_units_and_up_axis_are_guessed_from_the_figure(data_root: Path, walk, walk_clip):
    assert walk_clip.units_per_metre == 100.0 and walk_clip.up_axis == "y"
    assert 1.2 < walk_clip.figure.height < 1.8  # metres, feet to head joint
    moda = RenderClip.from_motion(read_bvh(data_root / MODA_BVH))
    assert moda.units_per_metre == pytest.approx(1 / 0.0254)  # MoDa BVH is in inches
    assert 1.3 < moda.figure.height < 1.9
    csv = load_render_clip(data_root / MODA_CSV)
    assert csv.units_per_metre == pytest.approx(1 / 0.0254)
    assert 1.4 < csv.figure.height < 1.9
    # The same positions in metres, and turned Z-up, are recognised as such.
    pos = walk.positions(include_end_sites=True)
    in_metres = SimpleNamespace(
        positions=pos / 100.0, parents=walk_clip.parents, names=walk_clip.names, fps=30.0
    )
    assert RenderClip.from_motion(in_metres).units_per_metre == 1.0
    z_up = np.stack([pos[..., 0], -pos[..., 2], pos[..., 1]], axis=-1) / 100.0
    from affectmotion.apps.render.clip import guess_units_per_metre, guess_up_axis

    assert guess_up_axis(z_up) == "z"
    assert guess_units_per_metre(z_up, "z") == 1.0
    assert guess_up_axis(pos) == "y"


def test_z_up_clip_renders_like_the_y_up_clip(walk, walk_clip):
    pos = walk.positions(include_end_sites=True)
    z_up = np.stack([pos[..., 0], -pos[..., 2], pos[..., 1]], axis=-1)
    clip_z = RenderClip(z_up, walk_clip.parents, walk.fps, up_axis="z", names=walk_clip.names)
    np.testing.assert_allclose(clip_z.figure.world, walk_clip.figure.world, atol=1e-9)
    a = FrameRenderer(walk_clip, (160, 120), title="").frame(30)
    b = FrameRenderer(clip_z, (160, 120), title="").frame(30)
    assert np.array_equal(np.asarray(a), np.asarray(b))


def test_bones_skip_the_static_root_and_know_left_from_right(walk_clip):
    fig = walk_clip.figure
    names = walk_clip.names
    drawn = {(names[a], names[b]) for a, b in fig.bones}
    assert not any("joint_Root" in pair for pair in drawn)  # static root at the origin
    assert ("Hips", "Spine") in drawn and ("LowerLeg_L", "Foot_L") in drawn
    assert names[fig.pelvis] == "Hips" and names[fig.head] == "Head"
    for (_a, b), side in zip(fig.bones, fig.bone_side, strict=True):
        child = names[b]
        expected = -1 if child.endswith("_L") else 1 if child.endswith("_R") else 0
        assert side == expected, child
    # Bandai walks go along +Z, and the figure faces where it walks.
    assert fig.facing[2] > 0.95


# -- the drawing matches forward kinematics --------------------------------------------------------


@pytest.mark.parametrize("frame", [0, 45, 90, 150])
def test_render_draws_the_figure_where_forward_kinematics_projects(walk, walk_clip, frame):
    size = (320, 240)
    ren = FrameRenderer(walk_clip, size, ground=False, title="")
    img = ren.frame(frame)
    mask = figure_mask(img)
    names = walk.skeleton.point_names(True)
    fk = walk.positions(include_end_sites=True)[frame] / 100.0  # metres, Y up
    px, depth = ren.camera.project(fk, frame)
    assert (depth > 0).all()
    head, toes = names.index("Head"), [names.index("Toes_L"), names.index("Toes_R")]
    feet = [names.index("Foot_L"), names.index("Foot_R")]
    for p in [head, *toes, *feet, names.index("Hand_L"), names.index("Hand_R")]:
        assert near(mask, px[p]), f"nothing drawn at {names[p]} {px[p]}"
    # Upright: the head is far above the feet, and the image is not upside down.
    foot_y = px[feet, 1].max()
    assert px[head, 1] < foot_y - 0.5 * size[1] * 0.58
    # The figure's pixel extent matches the projection (head dot and line width included).
    ys, xs = np.nonzero(mask)
    drawn_pts = np.unique(walk_clip.figure.bones)
    lw = max(4, round(Style().line_width * size[1] * 2)) / 2
    hc, _ = ren.camera.project(walk_clip.figure.head_centre[frame][None], frame)
    head_r = (
        ren.camera.focal
        * walk_clip.figure.head_radius
        / float(ren.camera.to_camera(walk_clip.figure.head_centre[frame][None], frame)[0, 2])
    )
    top = min(hc[0, 1] - head_r, px[drawn_pts, 1].min())
    bottom = px[drawn_pts, 1].max() + lw / 2
    assert abs(ys.min() - top) <= 3
    assert abs(ys.max() - bottom) <= 3
    assert abs((ys.max() - ys.min()) - (bottom - top)) <= 4
    # Nothing is drawn away from the skeleton: every figure pixel lies on a projected bone or
    # the head dot.
    pix = np.stack([xs, ys], axis=1).astype(float) + 0.5
    bones = walk_clip.figure.bones
    d = segment_distance(pix, px[bones[:, 0]], px[bones[:, 1]]).min(axis=1)
    d_head = np.linalg.norm(pix - hc[0], axis=1) - head_r
    assert (np.minimum(d, d_head) <= lw + 2).mean() > 0.995


def test_follow_camera_keeps_the_walker_centred_while_the_ground_moves(walk_clip):
    ren = FrameRenderer(walk_clip, (320, 240), title="")
    fig = walk_clip.figure
    px, _ = ren.camera.project(fig.world[:, [fig.pelvis]])
    # The walker covers metres, but stays near the middle of the picture.
    travel = np.linalg.norm(fig.world[-1, fig.pelvis] - fig.world[0, fig.pelvis])
    assert travel > 4.0
    assert np.abs(px[:, 0, 0] - 160).max() < 40
    # Head colour at the head, leg colours at the feet (on the checkered ground).
    img = np.asarray(ren.frame(60)).astype(int)
    style = Style()
    hc, _ = ren.camera.project(fig.head_centre[60][None], 60)
    x, y = np.round(hc[0]).astype(int)
    assert np.abs(img[y, x] - style.centre).max() < 30
    # The ground moves past: the bottom rows (pure ground, below the feet) change over time.
    a, b = (np.asarray(ren.frame(k)).astype(int)[-40:] for k in (0, 12))
    assert np.abs(a - b).max(axis=-1).mean() > 10


# -- videos ------------------------------------------------------------------------------------


def test_mp4_and_gif_have_the_right_frames_and_size(tmp_path: Path, walk_clip):
    clip = walk_clip.slice(20, 40)
    mp4 = render_clips([clip], tmp_path / "walk.mp4", size=(320, 240), progress=False)
    gif = render_clips([clip], tmp_path / "walk.gif", size="320x240", progress=False)
    for path in (mp4, gif):
        frames = iio.imread(path, index=None)
        assert frames.shape[:3] == (40, 240, 320), path
        # Real pictures: the walker's colours are in them.
        blue = np.abs(frames.astype(int) - Style().left).max(axis=-1) < 40
        assert blue.any(axis=(1, 2)).all()
    meta = iio.immeta(mp4)
    assert meta["fps"] == pytest.approx(30.0, abs=0.01)
    assert not list(tmp_path.glob(".*"))  # no temporary files left behind


def test_high_rate_capture_is_resampled_to_play_in_real_time(tmp_path: Path, data_root: Path):
    clip = load_render_clip(data_root / MODA_BVH).slice(0, 120)  # one second at 120 fps
    assert clip.fps == pytest.approx(120.0, rel=1e-3)
    idx = frame_indices(clip.n_frames, clip.fps, 30.0)
    assert len(idx) == 30 and idx[1] - idx[0] == 4
    out = render_clips([clip], tmp_path / "moda.gif", size=(160, 120), progress=False)
    assert iio.imread(out, index=None).shape[0] == 30


def test_grid_video_puts_clips_side_by_side(tmp_path: Path, data_root: Path, walk_clip):
    happy = load_render_clip(data_root / WALK_HAPPY, title="happy").slice(0, 12)
    clips = [walk_clip.slice(0, 20), happy, load_render_clip(data_root / MODA_CSV).slice(0, 80)]
    out = render_clips(clips, tmp_path / "grid.mp4", grid="1x3", size=(160, 120), progress=False)
    frames = iio.imread(out, index=None)
    # Longest clip: 20 frames at 30 fps (the 120 fps clip's 80 frames play in 20).
    assert frames.shape[:3] == (20, 120, 3 * 160 + 2 * 2)
    # Every panel holds a figure (blue left limbs), the gutters do not.
    for k in range(3):
        panel = frames[5, :, k * 162 : k * 162 + 160].astype(int)
        assert (panel[..., 2] - panel[..., 0] > 80).sum() > 10


# -- frame strips ------------------------------------------------------------------------------


def test_strip_has_one_skeleton_per_sampled_frame(tmp_path: Path, walk_clip):
    clip = walk_clip.slice(0, 130)  # frames 0, 16, ..., 128: nine poses
    img, layout = strip_image(clip, every=16, height=240)
    assert list(layout.frames) == list(range(0, 130, 16))
    arr = np.asarray(img).astype(int)
    style = Style()
    dark = np.abs(arr - style.centre).max(axis=-1) < 40
    # Count head dots in a band through the head centres: one connected blob per pose.
    hy = layout.head[:, 1]
    r = layout.head_radius
    band = dark[int(hy.min() - 0.4 * r) : int(hy.max() + 0.4 * r) + 1]
    _, n_blobs = ndimage.label(band.any(axis=0)[None, :])
    assert n_blobs == len(layout.frames)
    mask = figure_mask(img)
    for k in range(len(layout.frames)):
        x, y = np.round(layout.head[k]).astype(int)
        assert dark[y, x], f"no head at sample {k}"
        feet = layout.points[k][[clip.names.index("Toes_L"), clip.names.index("Toes_R")]]
        assert all(near(mask, f) for f in feet)
    # Poses are spread along the walk from left to right, in order.
    assert (np.diff(layout.pelvis_x) > 0.3 * r).all()
    out = render_strip(clip, tmp_path / "strip.png", every=16, height=240)
    assert Image.open(out).size == img.size


def test_strip_writes_affect_values_under_the_poses(walk_clip):
    clip = walk_clip.slice(0, 100)
    n = clip.n_frames
    labels = {"valence": np.linspace(-1, 1, n), "arousal": np.full(n, -0.5)}
    texts = label_texts(clip, np.array([0, n - 1]), labels)
    assert texts == ["v=-1.0 a=-0.5", "v=+1.0 a=-0.5"]
    arr_texts = label_texts(
        clip, np.array([0]), np.stack([labels["valence"], labels["arousal"]], 1)
    )
    assert arr_texts == ["v=-1.0 a=-0.5"]
    plain, _lay = strip_image(clip, every=16, height=200, frame_numbers=False)
    lab, lay2 = strip_image(clip, every=16, height=200, labels=labels, frame_numbers=False)
    assert lab.size[1] > plain.size[1]  # room for the captions
    below = np.asarray(lab)[int(lay2.text_top) :].astype(int)
    assert (np.abs(below - Style().text).max(axis=-1) < 60).sum() > 100  # text was drawn
    with pytest.raises(ConfigError, match="label"):
        label_texts(clip, np.array([0]), {"valence": np.zeros(3)})


def test_png_grid_of_strips(tmp_path: Path, data_root: Path, walk_clip):
    happy = load_render_clip(data_root / WALK_HAPPY, title="happy")
    out = render_clips(
        [walk_clip.slice(0, 64), happy.slice(0, 64)],
        tmp_path / "two.png",
        grid="1x2",
        size=(400, 160),
        label="v=+0.8 a=+0.8",
    )
    img = np.asarray(Image.open(out))
    left, right = img[:, : img.shape[1] // 2], img[:, img.shape[1] // 2 :]
    for half in (left, right):
        assert (np.abs(half.astype(int) - Style().right).max(axis=-1) < 40).sum() > 50


def test_render_file_by_suffix(tmp_path: Path, data_root: Path):
    out = render_file(data_root / WALK, tmp_path / "w.png", title="")
    assert Image.open(out).format == "PNG"
    out = render_file(data_root / MODA_CSV, tmp_path / "m.gif", frames=40, progress=False)
    assert iio.imread(out, index=None).shape[0] == 10  # 40 frames at 120 fps -> 10 at 30


def test_render_files_side_by_side_with_titles_and_label_files(tmp_path: Path, data_root: Path):
    paths = [data_root / WALK, data_root / WALK_HAPPY]
    n = read_bvh(paths[0]).n_frames
    labels = tmp_path / "v.npy"
    np.save(labels, np.linspace(-1, 1, n))  # one value per frame of the file
    done = render_files(paths, tmp_path / "two.png", titles=["a", ""], labels=[labels, None],
                        frames=64, every=32)  # fmt: skip
    assert (done.path, done.n_clips, done.n_frames) == (tmp_path / "two.png", 2, 64)
    single = render_files(paths[:1], tmp_path / "one.png", frames=64, every=32)
    assert Image.open(done.path).size[1] > Image.open(single.path).size[1]  # two strips stacked
    with pytest.raises(ConfigError, match="--titles has 1 titles for 2 inputs"):
        render_files(paths, tmp_path / "x.png", titles=["a"])
    with pytest.raises(ConfigError, match="frame strips"):
        render_files(paths, tmp_path / "x.gif", labels=[labels, labels])
    with pytest.raises(ConfigError, match=rf"213 rows, got shape \({n},\)"):  # the file's frames
        render_files(paths[1:], tmp_path / "x.png", labels=[labels])
    assert not (tmp_path / "x.png").exists() and not (tmp_path / "x.gif").exists()


# -- errors --------------------------------------------------------------------------------------


def test_bad_inputs_raise_the_projects_errors(tmp_path: Path, data_root: Path, walk_clip):
    with pytest.raises(MocapFormatError, match="no such file"):
        render_file(tmp_path / "missing.bvh", tmp_path / "x.gif")
    (tmp_path / "notes.txt").write_text("hello")
    with pytest.raises(MocapFormatError, match=r"\.txt"):
        render_file(tmp_path / "notes.txt", tmp_path / "x.gif")
    with pytest.raises(ConfigError, match=r"\.avi"):
        render_file(data_root / WALK, tmp_path / "x.avi")
    (tmp_path / "broken.bvh").write_text("HIERARCHY\nROOT Hips\n{\n")
    with pytest.raises(MocapFormatError):
        render_file(tmp_path / "broken.bvh", tmp_path / "x.gif")
    with pytest.raises(ConfigError, match="grid"):
        render_clips([walk_clip] * 3, tmp_path / "x.gif", grid="1x2")
    with pytest.raises(ConfigError, match="RxC"):
        render_clips([walk_clip], tmp_path / "x.gif", grid="three")
    with pytest.raises(ConfigError, match="size"):
        render_clips([walk_clip], tmp_path / "x.gif", size="10x10")
    with pytest.raises(ConfigError, match="every"):
        render_strip(walk_clip, tmp_path / "x.png", every=0)
    with pytest.raises(ConfigError, match="positions"):
        RenderClip(np.zeros((5, 3)), np.array([-1, 0, 1]), 30.0)
    with pytest.raises(ConfigError, match="parents"):
        RenderClip(np.zeros((5, 3, 3)), np.array([-1, 0]), 30.0)
    with pytest.raises(ConfigError, match="non-finite"):
        RenderClip(np.full((2, 2, 3), np.nan), np.array([-1, 0]), 30.0)
    assert not (tmp_path / "x.gif").exists() and not (tmp_path / "x.png").exists()


def test_cli_renders_and_reports_errors_in_one_line(tmp_path: Path, data_root: Path, capsys):
    out = tmp_path / "cli.png"
    rc = main(
        ["render", str(data_root / WALK), "--out", str(out), "--every", "32", "--frames", "100"]
    )
    assert rc == 0 and out.is_file()
    assert "wrote" in capsys.readouterr().out
    rc = main(["render", str(tmp_path / "nope.bvh"), "--out", str(tmp_path / "a.mp4")])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "nope.bvh" in err and "Traceback" not in err
    rc = main(
        ["render", str(data_root / WALK), "--out", str(tmp_path / "a.mp4"), "--titles", "a", "b"]
    )
    assert rc == 2 and "--titles" in capsys.readouterr().err
    # As a real process too: one line on stderr, exit status 2.
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "affectmotion.cli",
            "render",
            str(data_root / WALK),
            "--out",
            str(tmp_path / "a.webm"),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0 and ".webm" in proc.stderr
    assert issubclass(ConfigError, AffectMotionError)


def test_cli_video_options_and_label_files(tmp_path: Path, data_root: Path, capsys):
    walk = str(data_root / WALK)
    out = tmp_path / "half.gif"
    args = ["render", walk, "--out", str(out), "--frames", "30", "--fps", "15", "--size", "160x120"]
    assert main([*args, "--quiet", "--view", "side"]) == 0
    assert iio.imread(out, index=None).shape[:3] == (15, 120, 160)  # 1 s of motion at 15 fps
    n = read_bvh(data_root / WALK).n_frames
    labels = tmp_path / "affect.csv"
    v = np.linspace(-1, 1, n)
    labels.write_text("valence,arousal\n" + "".join(f"{x:.3f},0.5\n" for x in v))
    plain, labelled = tmp_path / "plain.png", tmp_path / "labelled.png"
    assert main(["render", walk, "--out", str(plain), "--frames", "64"]) == 0
    assert (
        main(["render", walk, "--out", str(labelled), "--frames", "64", "--labels", str(labels)])
        == 0
    )
    assert Image.open(labelled).size[1] > Image.open(plain).size[1]
    labels.write_text("valence,arousal\n0,0\n")
    assert main(["render", walk, "--out", str(labelled), "--labels", str(labels)]) == 2
    assert "label rows" in capsys.readouterr().err


def test_corpus_clips_render_with_their_affect_labels(walk):
    from affectmotion.corpus.clip import Clip

    clip = RenderClip.from_motion(Clip(walk, {"valence": 0.0, "arousal": -1.0}, name="tired"))
    assert clip.title == "tired" and clip.units_per_metre == 100.0
    texts = label_texts(clip, np.array([0, 16]))
    assert texts == ["v=+0.0 a=-1.0"] * 2


def test_generated_moda_csv_plays_at_its_own_rate(tmp_path: Path, data_root: Path, capsys):
    """A generated MoDa CSV plays frames/30 seconds (its sidecar's rate); a CSV without a
    sidecar takes --skel and --fps (else 120 fps, the MoDa captures' rate)."""
    csv = tmp_path / "gen" / "walk.csv"
    csv.parent.mkdir()
    make = ["generate", "--model", "moda-positions", "--valence", "0", "--arousal", "0.5"]
    assert main([*make, "--frames", "60", "--seed", "3", "--out", str(csv), "--quiet"]) == 0
    mp4 = tmp_path / "walk.mp4"
    assert main(["render", str(csv), "--out", str(mp4), "--size", "160x120", "--quiet"]) == 0
    meta = iio.immeta(mp4)
    assert meta["fps"] == pytest.approx(30.0) and iio.imread(mp4, index=None).shape[0] == 60
    bare = tmp_path / "bare" / "walk.csv"  # the CSV alone: no sidecar, no .skel beside
    bare.parent.mkdir()
    bare.write_bytes(csv.read_bytes())
    gif = tmp_path / "bare.gif"
    small = ["render", str(bare), "--out", str(gif), "--size", "160x120", "--quiet"]
    assert main(small) == 2
    assert "needs a skeleton" in capsys.readouterr().err
    skel = ["--skel", str(data_root / "moda/positions/ECU3.skel")]
    assert main([*small, *skel]) == 0
    assert iio.imread(gif, index=None).shape[0] == 15  # taken as 120 fps: 0.5 s
    assert main([*small, *skel, "--fps", "30"]) == 0
    assert iio.imread(gif, index=None).shape[0] == 60  # 2 s at 30 fps
    assert main([*small, *skel, "--fps", "0"]) == 2
    assert "--fps" in capsys.readouterr().err
