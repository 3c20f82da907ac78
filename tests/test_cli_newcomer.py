"""What a new user meets first (issue 21, items 11 and 15): ``--config paper`` whatever the
current folder holds, every ``--model`` option listing the shipped models, an unknown model
name answered with the valid ones, and a notice for valence/arousal beyond [-1, 1]."""

from __future__ import annotations

import argparse
from pathlib import Path

import pytest

from affectmotion.cli.main import build_parser, main
from affectmotion.errors import ConfigError
from affectmotion.mocap.bvh import read_bvh
from affectmotion.pretrained import MODELS
from affectmotion.training import load_config


def model_options(parser: argparse.ArgumentParser, prog: str = "affectmotion"):
    """(command, --model action) of every subcommand, at any depth."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from model_options(sub, f"{prog} {name}")
        elif "--model" in action.option_strings:
            yield prog, action


@pytest.mark.parametrize("what", ["folder", "text file", "binary file"])
def test_config_paper_is_the_builtin_whatever_the_folder_holds(
    tmp_path: Path, monkeypatch, capsys, what: str
) -> None:
    paper = load_config("paper")
    here = tmp_path / "work"
    here.mkdir()
    if what == "folder":
        (here / "paper").mkdir()  # what `reproduce paper --out paper/` leaves behind
    elif what == "text file":
        (here / "paper").write_text("notes about the paper, not TOML = [\n")
    else:
        (here / "paper").write_bytes(b"\x89PNG\r\n\x1a\n\xff\xfe")
    monkeypatch.chdir(here)
    assert load_config("paper") == paper
    assert load_config(Path("paper")) == paper
    # the CLI gets past the config to the corpus (a manifest that is not there)
    argv = ["train", "--corpus", "missing.csv", "--config", "paper", "--out", "m.npz"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "missing.csv" in err and "config" not in err.lower() and "Traceback" not in err
    assert not (here / "m.npz").exists()


def test_a_config_file_is_still_read_and_bad_ones_are_one_line_errors(
    tmp_path: Path, monkeypatch
) -> None:
    monkeypatch.chdir(tmp_path)
    Path("mine").write_text("[train]\nepochs = 3\n")
    assert load_config("mine").train.epochs == 3  # a suffix-less file of another name
    assert load_config("./mine").train.epochs == 3
    Path("paper").write_text("[train]\nepochs = 4\n")
    assert load_config("./paper").train.epochs == 4  # ./paper is the file, paper the built-in
    assert load_config("paper").train.epochs == 2000
    with pytest.raises(
        ConfigError, match="no such config file; the built-in configs are paper, small"
    ):
        load_config("papr")
    Path("bin.toml").write_bytes(b"\xff\xfe\x00")
    with pytest.raises(ConfigError, match=r"bin\.toml: not a TOML text file"):
        load_config("bin.toml")


def test_every_model_option_lists_the_shipped_models(capsys) -> None:
    found = dict(model_options(build_parser()))
    assert {"affectmotion generate", "affectmotion serve", "affectmotion evaluate"} <= set(found)
    assert "affectmotion vet-seeds" in found and "affectmotion demo" in found
    for prog, action in found.items():
        for name in MODELS:
            assert name in action.help, (prog, action.help)
    with pytest.raises(SystemExit):
        main(["generate", "--help"])
    out = " ".join(capsys.readouterr().out.split()).replace("- ", "-")
    assert all(name in out for name in MODELS) and "bandai-walk (default)" in out


def test_an_unknown_model_name_lists_the_valid_ones(tmp_path: Path, capsys) -> None:
    out = tmp_path / "x.bvh"
    base = ["--valence", "0", "--arousal", "0", "--frames", "5", "--out", str(out)]
    for cmd in (["generate", "--model", "bandai-wlak", *base], ["serve", "--model", "nosuch"]):
        assert main(cmd) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and "Traceback" not in err
        assert cmd[2] in err and all(name in err for name in MODELS)
    assert main(["generate", "--model", str(tmp_path / "gone.npz"), *base]) == 2
    err = capsys.readouterr().err
    assert "gone.npz: no such checkpoint file" in err and "bandai-walk-tempo" in err
    assert not out.exists()


def test_values_beyond_one_extrapolate_with_one_notice(tmp_path: Path, capsys) -> None:
    out = tmp_path / "wild.bvh"
    argv = ["generate", "--valence", "5", "--arousal", "-4", "--frames", "8", "--gibbs", "2"]
    assert main([*argv, "--seed", "1", "--quiet", "--out", str(out)]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    notes = [line for line in err if "beyond the recorded range [-1, 1]" in line]
    assert len(notes) == 1 and "valence 5" in notes[0] and "arousal -4" in notes[0]
    assert "extrapolates" in notes[0]
    assert read_bvh(out).n_frames == 8  # then it proceeds
    # within [-1, 1] (a ramp from 1 to -1 included) nothing is said
    argv = ["generate", "--valence", "1", "--arousal", "1", "--to-arousal", "-1", "--frames", "8"]
    assert main([*argv, "--gibbs", "2", "--seed", "1", "--out", str(tmp_path / "ok.bvh")]) == 0
    assert "recorded range" not in capsys.readouterr().err
    # a ramp that ends beyond says so once, with the farthest value
    argv = ["generate", "--valence", "0", "--arousal", "0", "--to-valence", "-1.5", "--frames", "8"]
    assert main([*argv, "--gibbs", "2", "--seed", "1", "--out", str(tmp_path / "r.bvh")]) == 0
    err = capsys.readouterr().err
    assert err.count("beyond the recorded range") == 1 and "valence -1.5" in err
