"""``study prepare`` on real mocap files: neutral ids, untitled videos, manifest labels."""

from __future__ import annotations

import json
import re
from pathlib import Path

import imageio.v3 as iio
import numpy as np
import pytest

from affectmotion.apps.render import render_file
from affectmotion.apps.study.labels import ClipLabel
from affectmotion.apps.study.manifest import load_manifest
from affectmotion.apps.study.prepare import collect_clip_paths, neutral_ids, study_clip_paths
from affectmotion.cli.main import main
from affectmotion.errors import ConfigError, DataNotFoundError
from affectmotion.mocap.bvh import read_bvh, write_bvh
from test_study_helpers import prepare_argv


def test_neutral_ids_are_distinct_random_and_reproducible() -> None:
    ids = neutral_ids(300, np.random.default_rng(1))
    assert len(set(ids)) == 300
    assert all(re.fullmatch(r"clip_\d{4}", i) for i in ids)
    assert ids == neutral_ids(300, np.random.default_rng(1))
    assert ids != neutral_ids(300, np.random.default_rng(2))
    assert ids != sorted(ids)  # the numbering carries no input order
    assert all(re.fullmatch(r"clip_\d{5}", i) for i in neutral_ids(3000, np.random.default_rng(1)))


def test_collect_clip_paths(tmp_path, data_root) -> None:
    pos = data_root / "moda" / "positions"
    got = collect_clip_paths([pos], exclude=[pos / "tpose.csv"])
    assert len(got) == 9 and all(p.name.startswith("AV_") for p in got)
    lst = tmp_path / "clips.txt"
    bvh = data_root / "moda" / "bvh" / "AV_8Walk_HVHA_Rep1.bvh"
    lst.write_text(f"# my clips\n{bvh}\n\n{bvh}  # listed twice: kept once\n")
    assert collect_clip_paths([lst, bvh]) == [bvh.resolve()]
    with pytest.raises(DataNotFoundError, match=r"nothing\.bvh"):
        lst.write_text("nothing.bvh\n")
        collect_clip_paths([lst])
    with pytest.raises(ConfigError, match="json"):
        collect_clip_paths([data_root / "bandai/dataset-1/data/dataset-1_walk_happy_001.json"])
    with pytest.raises(DataNotFoundError):
        collect_clip_paths([tmp_path / "missing"])


def test_study_clip_paths_from_specs_or_the_label_csv(tmp_path, data_root) -> None:
    pos = data_root / "moda" / "positions"
    label_csv = pos / "tpose.csv"  # stands for the label CSV: never a clip of its own study
    assert len(study_clip_paths([pos], None, label_csv)) == 9
    labels = {tmp_path / "b.bvh": ClipLabel(0.0, 0.0), tmp_path / "a.bvh": ClipLabel(1.0, 1.0)}
    assert study_clip_paths([], labels) == [tmp_path / "a.bvh", tmp_path / "b.bvh"]
    with pytest.raises(ConfigError, match="--clips"):
        study_clip_paths([], None)


def test_prepare_renders_real_clips_under_neutral_names(tmp_path, data_root, capsys) -> None:
    d1 = data_root / "bandai" / "dataset-1" / "data"
    happy = d1 / "dataset-1_walk_happy_001.bvh"
    sad = d1 / "dataset-1_walk_sad_001.bvh"
    moda = data_root / "moda" / "positions" / "AV_StraightWalk_Mered_LVNA.csv"
    # A stand-in "generated" clip: a real motion written out as BVH and labelled generated.
    motion = read_bvh(d1 / "dataset-1_walk_proud_001.bvh")
    generated = tmp_path / "gen" / "sample_07.bvh"
    generated.parent.mkdir()
    write_bvh(generated, motion)
    labels = tmp_path / "labels.csv"
    labels.write_text("path,valence,arousal,source_kind\ngen/sample_07.bvh,0.5,-0.5,generated\n")
    lst = tmp_path / "clips.txt"
    lst.write_text("\n".join(str(p) for p in (happy, sad, moda)) + "\n")
    study = tmp_path / "study"
    argv = prepare_argv([lst, generated], labels, study, "1.5", 3)
    assert main(argv) == 0
    assert "prepared 4 clips (3 recorded, 1 generated)" in capsys.readouterr().out

    manifest = load_manifest(study)
    by_source = {c.original_path: c for c in manifest.clips}
    assert set(by_source) == {str(p.resolve()) for p in (happy, sad, moda, generated)}
    expect = {
        happy: ("recorded", 1.0, 1.0),
        sad: ("recorded", -1.0, -1.0),
        moda: ("recorded", -1.0, 0.0),
        generated: ("generated", 0.5, -0.5),
    }
    for path, (kind, v, a) in expect.items():
        c = by_source[str(path.resolve())]
        assert (c.source_kind, c.valence, c.arousal) == (kind, v, a)
        assert re.fullmatch(r"clip_\d{4}", c.clip_id) and c.video == f"{c.clip_id}.mp4"
    media = sorted(p.name for p in (study / "media").iterdir())
    assert media == sorted(c.video for c in manifest.clips)  # nothing else, no temp files
    for c in manifest.clips:
        frames = iio.imread(study / "media" / c.video)
        assert frames.ndim == 4 and 40 <= frames.shape[0] <= 46  # 1.5 s at 30 fps
        assert frames.std() > 5  # something was drawn
    raw = (study / "manifest.json").read_text()
    assert json.loads(raw)["meta"]["max_seconds"] == 1.5
    for name in ("happy", "sad", "LVNA", "sample_07"):
        assert not any(name in c.video or name in c.clip_id for c in manifest.clips)

    # The renderer titles a clip with its file name unless told otherwise; study videos are
    # untitled. Top-left corner: dark title text in a default render, plain sky in the study.
    clip = by_source[str(happy.resolve())]
    titled = render_file(happy, tmp_path / "titled.mp4", frames=3, progress=False)
    corner = (slice(4, 34), slice(4, 300))
    assert iio.imread(titled, index=0)[corner].min() < 90
    assert iio.imread(study / "media" / clip.video, index=0)[corner].min() > 150

    # An existing study is not overwritten without --force.
    assert main(argv) == 2
    assert "--force" in capsys.readouterr().err


def test_generated_clips_are_never_labelled_recorded_by_default(tmp_path, data_root, capsys):
    """A clip outside the data root whose kind nothing gives is refused before any render;
    ``--recorded`` / ``--generated`` / ``--kind`` / the CSV's ``source_kind`` give it."""
    d1 = data_root / "bandai" / "dataset-1" / "data"
    recorded = d1 / "dataset-1_walk_happy_001.bvh"
    gen = tmp_path / "gen"
    gen.mkdir()
    write_bvh(gen / "HVLA_000.bvh", read_bvh(d1 / "dataset-1_walk_proud_001.bvh").slice(0, 20))
    study = tmp_path / "study"
    cut = ["--max-seconds", "0.3", "--seed", "1", "--format", "gif"]

    assert main(["study", "prepare", "--clips", str(recorded), str(gen), "--out", str(study)]) == 2
    err = capsys.readouterr().err
    assert "HVLA_000.bvh" in err and "--generated" in err and "source_kind" in err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert not study.exists()  # refused before anything was written

    argv = ["study", "prepare", "--recorded", str(recorded), "--generated", str(gen)]
    assert main([*argv, "--out", str(study), *cut]) == 0
    assert "prepared 2 clips (1 recorded, 1 generated)" in capsys.readouterr().out
    kinds = {Path(c.original_path).name: c.source_kind for c in load_manifest(study).clips}
    assert kinds == {recorded.name: "recorded", "HVLA_000.bvh": "generated"}
    # the label still comes from the name (zone code HVLA: valence +1, arousal -1)
    clip = next(c for c in load_manifest(study).clips if c.source_kind == "generated")
    assert (clip.valence, clip.arousal) == (1.0, -1.0)

    # --kind covers the --clips; a clip inside the data root is a recording without being told
    argv = ["study", "prepare", "--clips", str(gen), "--kind", "generated"]
    assert main([*argv, "--recorded", str(recorded), "--out", str(tmp_path / "s2"), *cut]) == 0
    assert "(1 recorded, 1 generated)" in capsys.readouterr().out
    assert (
        main(["study", "prepare", "--clips", str(recorded), "--out", str(tmp_path / "s3"), *cut])
        == 0
    )
    assert "(1 recorded, 0 generated)" in capsys.readouterr().out

    # a label CSV that contradicts the group is an error naming both
    labels = tmp_path / "labels.csv"
    labels.write_text("path,valence,arousal,source_kind\ngen/HVLA_000.bvh,1,-1,recorded\n")
    argv = ["study", "prepare", "--generated", str(gen), "--labels", str(labels)]
    assert main([*argv, "--out", str(tmp_path / "s4"), *cut]) == 2
    err = capsys.readouterr().err
    assert "--generated" in err and "already recorded" in err
    assert not (tmp_path / "s4").exists()
