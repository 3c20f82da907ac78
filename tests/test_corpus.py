"""Built-in corpora against the shared data README (zone frame counts), the affect annotation,
zones, and a user's CSV manifest, good and bad."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from affectmotion.affect import ZONES, zone_of
from affectmotion.corpus import Clip, load_corpus, load_manifest, phase_shifted, read_annotation
from affectmotion.errors import ConfigError, DataNotFoundError
from affectmotion.mocap.positions import PointMotion
from affectmotion.mocap.skeleton import Motion

# ../shared/data/README.md, "Frames per zone at 30 fps"
README_D1_WALK = {
    "HVHA": 348,
    "HVNA": 635,
    "NVHA": 291,
    "NVNA": 226,
    "NVLA": 473,
    "LVHA": 385,
    "LVNA": 652,
    "LVLA": 758,
}
README_D2_WALK = {"NVHA": 6464, "NVNA": 6186, "NVLA": 6337}
README_D1_ALL = {
    "HVHA": 1807,
    "HVNA": 2241,
    "NVHA": 1517,
    "NVNA": 5112,
    "NVLA": 1948,
    "LVHA": 1460,
    "LVNA": 2395,
    "LVLA": 2866,
}
README_STYLES = {
    "happy": "HVHA",
    "proud": "HVNA",
    "active": "NVHA",
    "normal": "NVNA",
    "tired": "NVLA",
    "exhausted": "NVLA",
    "angry": "LVHA",
    "not-confident": "LVNA",
    "sad": "LVLA",
}


def _frames_per_zone(clips: list[Clip], **where) -> dict[str, int]:
    out: dict[str, int] = {}
    for c in clips:
        if all(c.labels.get(k) == v for k, v in where.items()) and c.zone:
            out[c.zone] = out.get(c.zone, 0) + c.n_frames
    return out


@pytest.fixture(scope="module")
def bandai_walk(data_root):
    return load_corpus("bandai-walk", data_root=data_root)


def test_zones_and_zone_of():
    assert len(ZONES) == 9 == len(set(ZONES))
    assert set(ZONES) == {f"{v}V{a}A" for v in "HNL" for a in "HNL"}
    assert zone_of(1, -1) == "HVLA" and zone_of(0, 0) == "NVNA" and zone_of(-1, 1) == "LVHA"
    assert zone_of(0.2, -0.2) == "NVNA" and zone_of(0.5, -0.9) == "HVLA"
    assert zone_of(2.0, -3.0) == "HVLA"  # exaggerated values stay in the outer zones


def test_annotation_matches_the_readme():
    table = read_annotation()
    assert {s: zone_of(*va) for s, va in table.items()} == README_STYLES
    for v, a in table.values():
        assert -1 <= v <= 1 and -1 <= a <= 1


def test_bandai_walk_zone_frames_match_readme(bandai_walk):
    assert len(bandai_walk) == 205
    assert _frames_per_zone(bandai_walk, dataset="bandai-1") == README_D1_WALK
    assert _frames_per_zone(bandai_walk, dataset="bandai-2") == README_D2_WALK
    total = sum(c.n_frames for c in bandai_walk)
    assert 50_000 < total < 51_000  # README: ~50,000 frames in all, 43,986 of them dataset-2
    assert sum(c.n_frames for c in bandai_walk if c.labels["dataset"] == "bandai-2") == 43_986
    assert "HVLA" not in {c.zone for c in bandai_walk}  # no style maps there


def test_bandai_walk_clips(bandai_walk, data_root):
    for c in bandai_walk:
        assert isinstance(c.motion, Motion) and c.motion.fps == 30.0
        assert c.labels["content"] == "walk"
        assert c.name == c.motion.name
        style = c.labels["style"]
        if style in README_STYLES:
            assert c.zone == README_STYLES[style] and c.labelled
            assert -1 <= c.valence <= 1 and -1 <= c.arousal <= 1
        else:
            assert c.zone is None and not c.labelled
        assert c.group
    # the clip holds the file's frames, unchanged at the native 30 fps
    c = next(c for c in bandai_walk if c.name == "dataset-2_walk_normal_005")
    from affectmotion.mocap.bvh import read_bvh

    raw = read_bvh(data_root / "bandai/dataset-2-walk/data/dataset-2_walk_normal_005.bvh")
    np.testing.assert_array_equal(c.motion.values, raw.values)
    # dataset-1's two takes are separate groups, so a split can hold one take out
    d1 = [c for c in bandai_walk if c.labels["dataset"] == "bandai-1"]
    assert len({c.group for c in d1}) == 2
    assert all(c.labels.get("take") in ("001", "002") for c in d1)


def test_labelled_only(data_root):
    clips = load_corpus("bandai-walk", data_root=data_root, labelled_only=True)
    assert clips and all(c.labelled for c in clips)
    styles = {c.labels["style"] for c in clips}
    assert styles <= set(README_STYLES)


def test_bandai_all_counts(data_root):
    clips = load_corpus("bandai-all", data_root=data_root)
    assert len(clips) == 174
    assert _frames_per_zone(clips) == README_D1_ALL
    contents = {c.labels["content"] for c in clips}
    assert {"walk", "run", "dash", "bow", "guide", "dance-short", "walk-left"} <= contents
    assert len(contents) == 16


def test_moda_positions_native_rate(data_root, moda_position_frames):
    clips = load_corpus("moda-positions", data_root=data_root, fps=120.0)
    assert len(clips) == 9
    assert {c.zone for c in clips} == set(ZONES)
    assert {c.zone: c.n_frames for c in clips} == moda_position_frames
    for c in clips:
        assert isinstance(c.motion, PointMotion) and c.motion.fps == 120.0
        assert c.labels["actor"] == "Mered"
        zone = c.name.rsplit("_", 1)[1]
        assert c.zone == zone


def test_moda_positions_at_30fps(data_root, moda_position_frames):
    clips = load_corpus("moda-positions", data_root=data_root)
    assert {c.zone: c.n_frames for c in clips} == {
        z: (n - 1) // 4 + 1 for z, n in moda_position_frames.items()
    }
    assert all(c.motion.fps == 30.0 for c in clips)


def test_phase_shifted_moda_positions_use_every_recorded_frame(data_root, moda_position_frames):
    native = load_corpus("moda-positions", data_root=data_root, fps=None)
    assert {c.motion.fps for c in native} == {120.0}
    clips = phase_shifted(native, 30.0)
    assert len(clips) == 4 * len(native)
    # the four phases of a take are its frames 0, 4, 8... / 1, 5, 9... and so on: every frame
    # used exactly once, all in the take's group
    for take in native:
        phases = [c for c in clips if c.group == take.name]
        assert [c.name for c in phases] == [take.name] + [f"{take.name}@{i}" for i in (1, 2, 3)]
        assert sum(c.n_frames for c in phases) == moda_position_frames[take.zone]
        for i, c in enumerate(phases):
            assert c.motion.fps == 30.0 and c.zone == take.zone and c.labels["phase"] == i
            np.testing.assert_array_equal(c.motion.positions, take.motion.positions[i::4])
    # at the recorded rate (or a non-integer ratio) a clip stays one clip
    bandai = load_corpus("bandai-walk", data_root=data_root, fps=None)[:3]
    same = phase_shifted(bandai, 30.0)
    assert [c.name for c in same] == [c.name for c in bandai] and "phase" not in same[0].labels


def test_moda_bvh(data_root):
    clips = load_corpus("moda-bvh", data_root=data_root)
    assert len(clips) == 5
    assert {c.zone for c in clips} == {"HVHA"}
    assert all(c.motion.fps == 30.0 for c in clips)
    groups = sorted(c.group for c in clips)
    assert groups.count(groups[0]) in (2, 3) and len(set(groups)) == 2  # two actors
    native = load_corpus("moda-bvh", data_root=data_root, fps=120.0)
    assert [c.n_frames for c in native] == [1196, 1058, 1011, 1064, 919]


def test_unknown_corpus_and_missing_root(tmp_path, data_root):
    with pytest.raises(DataNotFoundError, match="unknown corpus 'bandai-run'"):
        load_corpus("bandai-run", data_root=data_root)
    with pytest.raises(DataNotFoundError, match=str(tmp_path / "nowhere")):
        load_corpus("bandai-walk", data_root=tmp_path / "nowhere")
    (tmp_path / "empty").mkdir()
    with pytest.raises(DataNotFoundError, match="dataset-1"):
        load_corpus("bandai-walk", data_root=tmp_path / "empty")


# -- user manifests ----------------------------------------------------------------------------


@pytest.fixture
def files(data_root) -> dict[str, Path]:
    return {
        "bvh": data_root / "bandai/dataset-1/data/dataset-1_walk_sad_001.bvh",
        "bvh2": data_root / "moda/bvh/AV_8Walk_HVHA_Rep2.bvh",
        "csv": data_root / "moda/positions/AV_StraightWalk_Mered_LVNA.csv",
        "skel": data_root / "moda/positions/ECU3.skel",
    }


def _write(tmp_path: Path, text: str, name: str = "corpus.csv") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_manifest_good(tmp_path, files):
    rel = os.path.relpath(files["bvh"], tmp_path)  # relative to the manifest's folder
    manifest = _write(
        tmp_path,
        "path,valence,arousal,style,intensity\n"
        f"{rel},-0.8,-0.6,sad,0.9\n"
        f"{files['bvh2']},0.9,0.7,happy,1\n"
        f"{files['csv']},,,,\n",
    )
    clips = load_manifest(manifest, fps=30.0, allow_outside=True)  # the shared data's files
    assert [c.name for c in clips] == [
        "dataset-1_walk_sad_001",
        "AV_8Walk_HVHA_Rep2",
        "AV_StraightWalk_Mered_LVNA",
    ]
    sad, happy, pos = clips
    assert (sad.valence, sad.arousal, sad.zone) == (-0.8, -0.6, "LVLA")
    assert sad.labels["style"] == "sad" and sad.labels["intensity"] == 0.9
    assert happy.zone == "HVHA" and happy.motion.fps == 30.0
    assert happy.n_frames == (1058 - 1) // 4 + 1  # resampled from 120 fps
    assert not pos.labelled and pos.zone is None and isinstance(pos.motion, PointMotion)
    # the same through load_corpus, at another rate
    again = load_corpus(str(manifest), fps=60.0, allow_outside=True)
    assert [c.motion.fps for c in again] == [60.0, 60.0, 60.0]


def test_manifest_skeleton_column(tmp_path, files):
    # the CSV lies in tmp_path/sub with no .skel beside it: the skeleton column names one
    sub = tmp_path / "sub"
    sub.mkdir()
    copy = sub / "walk.csv"
    copy.write_bytes(files["csv"].read_bytes())
    manifest = _write(
        tmp_path, f"path,valence,arousal,skeleton\nsub/walk.csv,0,0,{files['skel']}\n"
    )
    (clip,) = load_manifest(manifest, allow_outside=True)  # the skeleton is the shared one
    assert clip.motion.positions.shape[1] == 34 and clip.zone == "NVNA"
    bare = _write(tmp_path, "path,valence,arousal\nsub/walk.csv,0,0\n", "bare.csv")
    with pytest.raises(ConfigError, match=r"bare\.csv:2: .*skeleton"):
        load_manifest(bare)


@pytest.mark.parametrize(
    "body, pattern",
    [
        ("path,valence,arousal\nmissing.bvh,0,0\n", r"corpus\.csv:2: no such file .*missing\.bvh"),
        (
            "path,valence,arousal\n{bvh},high,0\n",
            r"corpus\.csv:2: valence must be a number, got 'high'",
        ),
        (
            "path,valence,arousal\n{bvh},0,0\n{bvh},0,x\n",
            r"corpus\.csv:3: arousal must be a number",
        ),
        ("path,valence,arousal\n{bvh},nan,0\n", r"corpus\.csv:2: valence must be finite"),
        ("path,valence,arousal\n{bvh},0.5,\n", r"corpus\.csv:2: give both valence and arousal"),
        ("path,valence\n{bvh},0\n", r"corpus\.csv:1: header must include arousal"),
        ("file,v,a\n{bvh},0,0\n", r"corpus\.csv:1: header must include path, valence, arousal"),
        ("path,valence,arousal\n,0,0\n", r"corpus\.csv:2: empty path"),
        ("path,valence,arousal\n{bad},0,0\n", r"corpus\.csv:2: .*bad\.bvh:\d+: "),
    ],
)
def test_manifest_bad(tmp_path, files, body, pattern):
    bad = tmp_path / "bad.bvh"
    bad.write_text("HIERARCHY\nROOT a\n{\n")
    manifest = _write(tmp_path, body.format(bvh=files["bvh"], bad=bad))
    with pytest.raises(ConfigError, match=pattern):
        load_manifest(manifest, allow_outside=True, allow_duplicates=True)


def test_manifest_missing_or_binary(tmp_path):
    with pytest.raises(ConfigError, match=r"nope\.csv"):
        load_manifest(tmp_path / "nope.csv")
    path = tmp_path / "bin.csv"
    path.write_bytes(b"\xff\xfe\x00\x01" * 100)
    with pytest.raises(ConfigError, match=r"bin\.csv"):
        load_manifest(path)


@pytest.fixture
def inside(tmp_path, files) -> Path:
    """``tmp_path/corpus`` holding ``walk.bvh`` (a copy of a shared walk); ``tmp_path`` holds
    ``other.bvh`` beside it, outside that folder."""
    folder = tmp_path / "corpus"
    folder.mkdir()
    (folder / "walk.bvh").write_bytes(files["bvh"].read_bytes())
    (tmp_path / "other.bvh").write_bytes(files["bvh"].read_bytes())
    return folder


@pytest.mark.parametrize(
    "cells, message",
    [
        ("7,0", r"corpus\.csv:2: valence 7 is outside the allowed range \[-3, 3\]"),
        ("0,-3.01", r"corpus\.csv:2: arousal -3.01 is outside the allowed range \[-3, 3\]"),
        ("1e300,0", r"corpus\.csv:2: valence 1e300 is outside the allowed range"),
    ],
)
def test_manifest_affect_outside_the_range_is_refused(inside, cells, message):
    manifest = _write(inside, f"path,valence,arousal\nwalk.bvh,{cells}\n")
    with pytest.raises(ConfigError, match=message):
        load_manifest(manifest)


def test_manifest_affect_at_the_range_ends_is_kept(inside):
    manifest = _write(inside, "path,valence,arousal\nwalk.bvh,3,-3\n")
    (clip,) = load_manifest(manifest)
    assert (clip.valence, clip.arousal) == (3.0, -3.0)


@pytest.mark.parametrize(
    "row",
    [
        "../other.bvh",
        "sub/../../other.bvh",
        "{abs_other}",
        "{shared}",
        "../../../../../../../../etc/passwd",
        "/etc/passwd",
        "link.bvh",  # a symlink inside the folder to a file outside it
    ],
)
def test_manifest_paths_outside_its_folder_are_refused(inside, files, row):
    (inside / "link.bvh").symlink_to(inside.parent / "other.bvh")
    row = row.format(abs_other=inside.parent / "other.bvh", shared=files["bvh"])
    manifest = _write(inside, f"path,valence,arousal\nwalk.bvh,0,0\n{row},0,0\n")
    with pytest.raises(ConfigError, match=r"corpus\.csv:3: file .* is outside the manifest's "):
        load_manifest(manifest)
    with pytest.raises(ConfigError, match="--allow-outside-paths"):
        load_corpus(str(manifest))
    if "passwd" not in row:  # allowed on request
        clips = load_manifest(manifest, allow_outside=True)
        assert len(clips) == 2 and clips[1].n_frames == clips[0].n_frames


def test_manifest_skeleton_outside_its_folder_is_refused(inside, files):
    (inside / "walk.csv").write_bytes(files["csv"].read_bytes())
    manifest = _write(inside, f"path,valence,arousal,skeleton\nwalk.csv,0,0,{files['skel']}\n")
    with pytest.raises(ConfigError, match=r"corpus\.csv:2: skeleton .*ECU3\.skel is outside"):
        load_manifest(manifest)
    (inside / "ECU3.skel").write_bytes(files["skel"].read_bytes())
    inner = _write(inside, "path,valence,arousal,skeleton\nwalk.csv,0,0,ECU3.skel\n", "in.csv")
    (clip,) = load_manifest(inner)
    assert clip.motion.positions.shape[1] == 34
    # an absolute path that resolves inside the folder is fine
    absolute = _write(inside, f"path,valence,arousal\n{inside / 'walk.bvh'},0,0\n", "abs.csv")
    assert len(load_manifest(absolute)) == 1


def test_manifest_duplicates_are_refused_unless_allowed(inside):
    body = "path,valence,arousal\nwalk.bvh,0,0\n./sub/../walk.bvh,1,1\n"
    (inside / "sub").mkdir()
    manifest = _write(inside, body)
    with pytest.raises(ConfigError, match=r"corpus\.csv:3: .*walk\.bvh is listed twice \(first "):
        load_manifest(manifest)
    with pytest.raises(ConfigError, match="--allow-duplicates"):
        load_corpus(str(manifest))
    clips = load_manifest(manifest, allow_duplicates=True)
    assert [(c.valence, c.arousal) for c in clips] == [(0.0, 0.0), (1.0, 1.0)]
