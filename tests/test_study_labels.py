"""Study labels: the label CSV, labels from real corpus file names, and the CLI's export,
analysis and ratings-as-labels output read back by the corpus loader on real BVH files."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from affectmotion.apps.study.labels import affect_from_name, read_label_csv
from affectmotion.apps.study.manifest import MEDIA_DIR, StudyClip, StudyManifest, save_manifest
from affectmotion.apps.study.storage import StudyStore
from affectmotion.cli.main import main
from affectmotion.corpus import load_manifest as load_corpus_manifest
from affectmotion.corpus import read_annotation
from affectmotion.errors import ConfigError
from test_study_helpers import write_tiny_video


def test_label_csv_paths_kinds_and_errors(tmp_path) -> None:
    (tmp_path / "sub").mkdir()
    f = tmp_path / "labels.csv"
    f.write_text(
        "path,valence,arousal,source_kind,take\n"
        "sub/a.bvh,0.5,-1,generated,3\n"
        f"{tmp_path / 'b.csv'},-1,0,recorded,\n"
        "c.bvh,,,,\n"
    )
    got = read_label_csv(f)
    a = got[(tmp_path / "sub" / "a.bvh").resolve()]
    assert (a.valence, a.arousal, a.source_kind, a.extra) == (0.5, -1.0, "generated", {"take": "3"})
    assert got[(tmp_path / "b.csv").resolve()].source_kind == "recorded"
    c = got[(tmp_path / "c.bvh").resolve()]
    assert (c.valence, c.arousal, c.source_kind) == (None, None, None)
    # the shared label reader: a zone stands for its centre; comment lines are skipped
    f.write_text("# study clips\npath,valence,arousal,zone\nd.bvh,,,LVHA\n")
    d = read_label_csv(f)[(tmp_path / "d.bvh").resolve()]
    assert (d.valence, d.arousal, d.extra) == (-1.0, 1.0, {})
    bad = {
        "path,valence\nx.bvh,1\n": "header",
        "path,valence,arousal\nx.bvh,high,0\n": r"bad\.csv:2: valence 'high'",
        "path,valence,arousal,kind\nx.bvh,0,0,synthetic\n": "synthetic",
        "path,valence,arousal\nx.bvh,0,nan\n": "finite",
        "path,valence,arousal\nx.bvh,0,0\nx.bvh,1,1\n": "twice",
    }
    for text, match in bad.items():
        (tmp_path / "bad.csv").write_text(text)
        with pytest.raises(ConfigError, match=match):
            read_label_csv(tmp_path / "bad.csv")


def test_affect_from_real_corpus_file_names(data_root) -> None:
    table = read_annotation()
    d1 = sorted((data_root / "bandai" / "dataset-1" / "data").glob("dataset-1_*.bvh"))
    d2 = sorted((data_root / "bandai" / "dataset-2-walk" / "data").glob("dataset-2_*.bvh"))
    assert len(d1) > 100 and len(d2) > 100
    labelled = 0
    for path in d1 + d2:
        style = path.stem.split("_")[2]
        got = affect_from_name(path)
        assert got == table.get(style)
        labelled += got is not None
    assert labelled > 100
    assert affect_from_name(data_root / "bandai/dataset-1/data/dataset-1_walk_sad_001.bvh") == (
        -1.0,
        -1.0,
    )
    moda = sorted((data_root / "moda" / "positions").glob("AV_*.csv"))
    assert len(moda) == 9
    for path in moda:
        zone = path.stem[-4:]
        v, a = affect_from_name(path)
        assert {"H": 1.0, "N": 0.0, "L": -1.0}[zone[0]] == v
        assert {"H": 1.0, "N": 0.0, "L": -1.0}[zone[2]] == a
    assert affect_from_name(data_root / "moda/positions/tpose.csv") is None


def test_cli_export_analyze_and_ratings_as_labels(tmp_path, data_root, capsys) -> None:
    d1 = data_root / "bandai" / "dataset-1" / "data"
    sources = [
        d1 / "dataset-1_walk_happy_001.bvh",
        d1 / "dataset-1_walk_sad_001.bvh",
        d1 / "dataset-1_walk_normal_001.bvh",
    ]
    study = tmp_path / "study"
    (study / MEDIA_DIR).mkdir(parents=True)
    clips = []
    for k, src in enumerate(sources):
        cid = f"clip_{4000 + k}"
        write_tiny_video(study / MEDIA_DIR / f"{cid}.gif", k)
        v, a = affect_from_name(src)
        clips.append(StudyClip(cid, f"{cid}.gif", "recorded", v, a, str(src)))
    save_manifest(study, StudyManifest(clips=clips))

    rng = np.random.default_rng(11)
    store = StudyStore(study / "study.sqlite", [c.clip_id for c in clips])
    given: dict[str, list[tuple[float, float]]] = {c.clip_id: [] for c in clips}
    for _ in range(4):
        order = [clips[i].clip_id for i in rng.permutation(3)]
        tok = store.create_participant(order)
        for cid in order:
            v, a = (float(x) for x in np.round(rng.uniform(-1, 1, 2), 4))
            store.add_rating(tok, cid, v, a)
            given[cid].append((v, a))
    store.close()

    assert main(["study", "export", str(study), "--out", str(tmp_path / "ratings.csv")]) == 0
    rows = list(csv.DictReader((tmp_path / "ratings.csv").open()))
    assert len(rows) == 12
    assert {r["participant"] for r in rows} == {"P0001", "P0002", "P0003", "P0004"}
    for r in rows:
        assert (float(r["rated_valence"]), float(r["rated_arousal"])) in given[r["clip_id"]]

    out = tmp_path / "perceived.csv"
    assert (
        main(
            [
                "study",
                "analyze",
                str(study),
                "--out",
                str(tmp_path / "report"),
                "--ratings-as-labels",
                str(out),
            ]
        )
        == 0
    )
    assert (tmp_path / "report" / "report.html").is_file()
    assert out.read_text().splitlines()[0] == "path,valence,arousal"
    # The corpus loader reads the file (and the real BVH files it names, which lie outside its
    # folder: a manifest refuses those unless allowed, as `train --allow-outside-paths` does).
    with pytest.raises(ConfigError, match="allow-outside-paths"):
        load_corpus_manifest(out)
    loaded = load_corpus_manifest(out, allow_outside=True)
    assert len(loaded) == 3
    by_path = {c.clip_id: c.original_path for c in clips}
    for clip in loaded:
        cid = next(k for k, p in by_path.items() if clip.name in p)
        mean_v = np.mean([v for v, _ in given[cid]])
        mean_a = np.mean([a for _, a in given[cid]])
        assert clip.valence == pytest.approx(mean_v, abs=1e-5)
        assert clip.arousal == pytest.approx(mean_a, abs=1e-5)
        assert set(clip.labels) == {"valence", "arousal"}
        assert clip.motion.n_frames > 30

    # Only generated clips wanted, but none exist: a clear error, exit status 2.
    assert (
        main(
            [
                "study",
                "ratings-as-labels",
                str(study),
                "--out",
                str(tmp_path / "g.csv"),
                "--kinds",
                "generated",
            ]
        )
        == 2
    )
    assert "no clip of kind generated" in capsys.readouterr().err
    assert not (tmp_path / "g.csv").exists()
    # A study folder without a database: a clear error.
    assert (
        main(
            [
                "study",
                "export",
                str(study),
                "--db",
                str(tmp_path / "none.sqlite"),
                "--out",
                str(tmp_path / "x.csv"),
            ]
        )
        == 2
    )
    assert "none.sqlite" in capsys.readouterr().err
