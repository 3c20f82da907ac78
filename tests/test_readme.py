"""The README, followed literally by a newcomer (issue 21, item 12): its Python examples and its
quick commands run in an empty folder, away from the source tree, with only
``AFFECTMOTION_DATA`` saying where the recordings are."""

from __future__ import annotations

import glob
import os
import re
import shlex
import time
from pathlib import Path

import pytest

from affectmotion.cli.main import main
from affectmotion.mocap.bvh import read_bvh

README = Path(__file__).resolve().parents[1] / "README.md"

# The same calls on less: fewer frames and epochs, the 5-clip MoDa BVH corpus for the 205-clip
# Bandai one (example's first line, old, new)
FASTER = [
    ("import numpy as np", ", 300, count=4, rng=7)", ", 40, count=2, rng=7)"),
    (
        "from affectmotion.training import",
        '{("train", "epochs"): 20}',
        '{("train", "epochs"): 1, ("data", "vet_seconds"): 0.5}',
    ),
    ("from affectmotion.training import", 'train("bandai-walk"', 'train("moda-bvh"'),
    ("from affectmotion.corpus import", 'load_corpus("bandai-walk"', 'load_corpus("moda-bvh"'),
    ("from affectmotion.corpus import", "(frames, 66)", "(frames, 52)"),
]
# README commands quick enough to run here, by their first words
QUICK_COMMANDS = (("data", "check"), ("data", "corpus"), ("generate", "--valence"))


def python_examples() -> list[str]:
    return re.findall(r"```python\n(.*?)```", README.read_text(encoding="utf-8"), re.S)


def command_lines() -> list[str]:
    """The commands of the README's "Command line" block, continuations joined, comments cut."""
    text = README.read_text(encoding="utf-8")
    block = re.search(r"## Command line\n.*?```bash\n(.*?)```", text, re.S)
    assert block, "README has no Command line block"
    joined = block.group(1).replace("\\\n", " ")
    return [line.split("  #")[0].strip() for line in joined.splitlines() if line.strip()]


def faster(code: str) -> str:
    for first, old, new in FASTER:
        if code.startswith(first):
            assert old in code, f"the README example changed: {old!r} is gone"
            code = code.replace(old, new)
    return code


@pytest.fixture
def newcomer(tmp_path: Path, monkeypatch, data_root: Path) -> Path:
    """An empty working folder with no ``../shared/data`` near it and AFFECTMOTION_DATA set."""
    here = tmp_path / "fresh" / "clone"
    here.mkdir(parents=True)
    assert not (here / "../shared/data").exists() and not (here / "shared/data").exists()
    monkeypatch.setenv("AFFECTMOTION_DATA", str(data_root))
    monkeypatch.chdir(here)
    return here


def test_the_readme_says_where_the_data_comes_from() -> None:
    text = README.read_text(encoding="utf-8")
    data = text.split("## Data\n", 1)[1].split("\n## ", 1)[0]
    for needed in ("Bandai-Namco-Research-Motiondataset", "MoDa", "export AFFECTMOTION_DATA"):
        assert needed in data
    for folder in ("bandai/dataset-1", "bandai/dataset-2-walk", "moda/bvh", "moda/positions"):
        assert folder in data
    # nothing in the README's commands or examples depends on ../shared/data existing
    code = "\n".join(python_examples() + command_lines())
    assert "../shared/data" not in code


@pytest.mark.parametrize("k", range(3))
def test_the_python_examples_run_from_an_empty_folder(newcomer: Path, k: int) -> None:
    examples = python_examples()
    assert len(examples) == 3
    t0 = time.perf_counter()
    namespace: dict = {}
    exec(compile(faster(examples[k]), f"README.md python example {k + 1}", "exec"), namespace)
    print(f"README python example {k + 1}: {time.perf_counter() - t0:.1f} s")
    if k == 0:
        written = sorted(p.name for p in newcomer.glob("happy_to_calm_*.bvh"))
        assert written == ["happy_to_calm_0.bvh", "happy_to_calm_1.bvh"]
        assert read_bvh(newcomer / written[0]).n_frames == 40
        assert namespace["pose"].positions.shape[1] == 3
    elif k == 1:
        assert (newcomer / "small.npz").is_file()
        assert namespace["ckpt"].meta.train_clips and len(namespace["ckpt"].history) == 1
    else:
        assert namespace["rows"].shape[1] == 52 and len(namespace["clips"]) == 5  # the paper's
        err = abs(namespace["back"].positions() - namespace["clips"][0].motion.positions())
        assert err.max() < 0.1  # centimetres: the representation loses nothing


def test_the_quick_commands_run_from_an_empty_folder(newcomer: Path, capsys) -> None:
    ran = []
    for line in command_lines():
        words = shlex.split(os.path.expandvars(line))
        assert words[0] == "affectmotion"
        if tuple(words[1:3]) not in QUICK_COMMANDS:
            continue
        argv = [a for w in words[1:] for a in (sorted(glob.glob(w)) if "*" in w else [w])]
        if argv[0] == "generate":
            argv += ["--gibbs", "2", "--quiet"]  # the same command, fewer Gibbs steps
        assert main(argv) == 0, (line, capsys.readouterr().err)
        ran.append(argv[0:2])
    assert ["data", "check"] in ran and ["data", "corpus"] in ran and len(ran) >= 4
    assert read_bvh(newcomer / "calm.bvh").n_frames == 300
    assert read_bvh(newcomer / "tiring.bvh").n_frames == 300
