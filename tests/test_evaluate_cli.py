"""``affectmotion evaluate``: --files on real recordings, --model on a freshly trained tiny model
(repeatable with --seed), and one-line user errors."""

from __future__ import annotations

import json

import pytest

from affectmotion.cli.main import main
from affectmotion.training import load_config, train


@pytest.fixture(scope="module")
def tiny_model(tmp_path_factory, data_root):
    out = tmp_path_factory.mktemp("model") / "tiny.npz"
    settings = {("train", "epochs"): 2, ("model", "n_hidden"): 16, ("model", "n_factors"): 12}
    train(
        "bandai-walk", load_config("small").with_overrides(settings), data_root=data_root, out=out
    )
    return out


def _report(folder) -> dict:
    data = json.loads((folder / "report.json").read_text())
    for key in ("seconds", "command"):
        data["meta"].pop(key)
    return data


def test_files_mode_on_recordings(tmp_path, data_root, capsys):
    from affectmotion.evaluate.protocols import load_files
    from affectmotion.evaluate.recogniser import AffectRecogniser
    from affectmotion.evaluate.table import featurise

    d1 = data_root / "bandai/dataset-1/data"
    commanded = {"happy": (1, 1), "sad": (-1, -1), "angry": (-1, 1), "tired": (0, -1)}
    files = [d1 / f"dataset-1_walk_{s}_002.bvh" for s in commanded]
    moda = data_root / "moda/positions/AV_StraightWalk_Mered_LVLA.csv"
    labels = tmp_path / "labels.csv"
    rows = [f"{f.name},{v},{a}" for f, (v, a) in zip(files, commanded.values(), strict=True)]
    labels.write_text("\n".join(["file,valence,arousal", *rows, f"{moda.stem},-1,-1"]) + "\n")
    out = tmp_path / "rep"
    argv = ["evaluate", "--files", *map(str, files), str(moda), "--labels", str(labels)]
    assert main([*argv, "--data", str(data_root), "--out", str(out), "--quiet"]) == 0
    printed = capsys.readouterr()
    assert "wrote" in printed.out and "part of bandai-walk" in printed.err
    r = _report(out)
    files_set = r["sets"][1]
    assert files_set["n_clips"] == 5
    assert {c["commanded_zone"] for c in files_set["clips"]} == {"HVHA", "LVLA", "LVHA", "NVLA"}
    assert r["recogniser"]["held_out"]["arousal"]["balanced_accuracy"] > 0.7
    assert any("skeleton ecu3 differs" in w for w in r["warnings"])  # the MoDa CSV
    assert (out / "report.html").stat().st_size > 10_000
    # the saved recogniser reads back and rates the files as the report says
    rec = AffectRecogniser.load(out / "recogniser.npz")
    table = featurise(load_files(files))
    for c in range(table.n_clips):
        values, _ = rec.rate_clip(table.x[table.clip == c])
        clip = next(x for x in files_set["clips"] if x["name"] == table.names[c])
        assert values.tolist() == pytest.approx(clip["recognised"])


def test_model_mode_is_repeatable(tiny_model, tmp_path, data_root):
    args = ["evaluate", "--model", str(tiny_model), "--data", str(data_root), "--seed", "3",
            "--clips-per-zone", "2", "--seconds", "3", "--transitions", "1", "--gibbs", "5",
            "--quiet"]  # fmt: skip
    assert main([*args, "--out", str(tmp_path / "a")]) == 0
    assert main([*args, "--out", str(tmp_path / "b")]) == 0
    a, b = _report(tmp_path / "a"), _report(tmp_path / "b")
    assert a == b
    names = [s["name"] for s in a["sets"]]
    assert names == [
        "recorded (held-out)", "generated", "generated (paper frames)", "repeat-last", "linear-ar"
    ]  # fmt: skip
    gen, paper, still = a["sets"][1], a["sets"][2], a["sets"][3]
    assert sum(e.get("n_clips", 0) + e.get("diverged", 0) for e in gen["per_zone"].values()) == 18
    assert set(gen["per_zone"]) == set(still["per_zone"])  # every zone, HVLA included
    assert "HVLA" in gen["per_zone"]
    assert len(a["transitions"]) == 4 and all(t["response"] for t in a["transitions"])
    # the repeat-last baseline glides in a frozen pose: its feet skate, it has no jerk, it stalls
    assert still["foot_skating"]["ratio"] > 0.3
    assert still["motion_quality"]["jerk_ratio"] < 0.05
    assert still["motion_quality"]["stalled_share"] > 0.3
    # the same draws unsmoothed (the paper's frames) jitter more than the smoothed set
    assert paper["motion_quality"]["jerk_ratio"] > gen["motion_quality"]["jerk_ratio"]
    assert all("jerk_ratio" in e for z, e in gen["per_zone"].items() if z != "HVLA")
    assert a["meta"]["smoothing"] == "zero-phase"
    # two streams from one seed window differ for the FCRBM, never for repeat-last
    assert gen["seed_variety"] > 0.05 and still["seed_variety"] == pytest.approx(0.0, abs=1e-6)
    recognised = {c["name"]: c["recognised"] for c in gen["clips"]}
    assert len({tuple(v) for v in recognised.values()}) == len(recognised)  # streams differ


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--model", "a.npz", "--files", "b.bvh", "--out", "X"], "either --model"),
        (["--files", "nope/*.bvh", "--out", "X"], "no file matches"),
        (["--model", "missing.npz", "--out", "X"], "missing.npz"),
    ],
)
def test_user_errors_are_one_line(argv, message, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["evaluate", *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1


def test_library_entry_points_check_their_inputs_first(tmp_path, data_root):
    """The run functions the command calls reject bad settings before any slow work."""
    from affectmotion.errors import ConfigError, MocapFormatError
    from affectmotion.evaluate import (
        EvaluationSettings,
        GenerationSettings,
        evaluate_files,
        evaluate_model,
    )

    settings = EvaluationSettings(out=tmp_path / "o", data=data_root)
    with pytest.raises(ConfigError, match="unknown baseline 'nope'"):
        evaluate_model(None, settings, GenerationSettings(baselines=("nope",)))
    with pytest.raises(ConfigError, match="not both"):
        evaluate_model(None, settings, GenerationSettings(baselines=("crbm",), crbm="c.npz"))
    with pytest.raises(MocapFormatError, match=r"missing\.bvh: no such file"):
        evaluate_files([tmp_path / "missing.bvh"], settings)
    labels = tmp_path / "labels.csv"
    labels.write_text("file,valence,arousal\nother.bvh,1,1\n")
    walk = data_root / "bandai/dataset-1/data/dataset-1_walk_happy_002.bvh"
    with pytest.raises(ConfigError, match="no file matches a row of the labels"):
        evaluate_files([walk], settings, labels=labels)
    assert not (tmp_path / "o").exists()


def test_bad_labels_file(tmp_path, data_root, capsys):
    f = data_root / "bandai/dataset-1/data/dataset-1_walk_happy_002.bvh"
    labels = tmp_path / "labels.csv"
    labels.write_text("clip,happiness\nx,1\n")
    assert main(["evaluate", "--files", str(f), "--labels", str(labels), "--out",
                 str(tmp_path / "o")]) == 2  # fmt: skip
    assert "labels.csv:1" in capsys.readouterr().err


def test_crbm_baseline_is_trained_saved_and_reused(tiny_model, tmp_path, data_root):
    from affectmotion.model.checkpoint import load_checkpoint

    common = ["evaluate", "--model", str(tiny_model), "--data", str(data_root), "--quiet"]
    common += ["--clips-per-zone", "1", "--seconds", "3", "--transitions", "0", "--gibbs", "2"]
    common += ["--no-paper-frames"]
    out = tmp_path / "a"
    assert main([*common, "--baselines", "crbm", "--crbm-epochs", "1", "--out", str(out)]) == 0
    crbm = load_checkpoint(out / "crbm.npz")
    assert crbm.model.kind == "crbm" and crbm.model.n_hidden == 16
    r = _report(out)
    assert [s["name"] for s in r["sets"]] == ["recorded (held-out)", "generated", "crbm"]
    assert r["sets"][2]["n_clips"] + len(r["sets"][2].get("diverged", [])) == 9
    out2 = tmp_path / "b"
    argv = [*common, "--baselines", "", "--crbm", str(out / "crbm.npz"), "--out", str(out2)]
    assert main(argv) == 0
    assert _report(out2)["sets"][2] == r["sets"][2]  # same CRBM, same seed: same scores


def _model_card_figures() -> dict:
    """The bandai-walk card's evaluation row for the shipped model and its Fréchet distance."""
    import re

    from affectmotion.pretrained import default_model_path

    card = (default_model_path().parent / "MODEL_CARD.md").read_text(encoding="utf-8")
    bandai = card.split("# Model card: `fcrbm-moda-positions.npz`")[0]
    row = next(
        line for line in bandai.splitlines() if line.startswith("| **generated (this model)")
    )
    cells = [float(c.strip(" *")) for c in row.strip("|").split("|")[1:]]
    fid = re.search(r"Fréchet distance in the recogniser's feature space[^:]*: ([\d.]+)", bandai)
    keys = ("zone", "valence_bal", "valence_rho", "arousal_bal", "arousal_rho", "foot_skating")
    return dict(zip(keys, cells, strict=True)) | {"fid": float(fid.group(1))}


def test_the_model_card_figures_are_what_evaluate_gives(tmp_path, data_root):
    """Issue 8: the shipped model's card quotes `affectmotion evaluate ... --seed 0` exactly."""
    card = _model_card_figures()
    args = ["evaluate", "--corpus", "bandai-walk", "--data", str(data_root), "--seed", "0"]
    assert main([*args, "--out", str(tmp_path), "--quiet"]) == 0
    gen = next(s for s in _report(tmp_path)["sets"] if s["name"] == "generated")
    got = {
        "zone": gen["affect"]["zone"]["accuracy"],
        "valence_bal": gen["affect"]["valence"]["balanced_accuracy"],
        "valence_rho": gen["affect"]["valence"]["spearman"],
        "arousal_bal": gen["affect"]["arousal"]["balanced_accuracy"],
        "arousal_rho": gen["affect"]["arousal"]["spearman"],
        "foot_skating": gen["foot_skating"]["ratio"],
        "fid": gen["overall"]["fid"],
    }
    for key, quoted in card.items():
        # the card rounds to 2 or 3 decimals (FID to 1); a different BLAS may move a sample
        tol = 0.05 * quoted if key == "fid" else 0.015
        assert abs(got[key] - quoted) <= tol, f"{key}: evaluate gives {got[key]:.3f}, card {quoted}"
