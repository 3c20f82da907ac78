"""Where the data root is: an explicit folder, else ``AFFECTMOTION_DATA`` (also when the README's
placeholder ``../shared/data`` is passed), else ``../shared/data`` beside the current folder;
errors that say how to give it, in Python's words."""

from __future__ import annotations

from pathlib import Path

import pytest

from affectmotion.cli.main import main
from affectmotion.corpus import load_corpus
from affectmotion.errors import DataNotFoundError
from affectmotion.paths import find_data_root


@pytest.fixture
def layout(tmp_path: Path, monkeypatch) -> dict[str, Path]:
    """A working folder with a ``../shared/data`` beside it, and another data folder."""
    work = tmp_path / "project" / "clone"
    work.mkdir(parents=True)
    beside = tmp_path / "project" / "shared" / "data"
    beside.mkdir(parents=True)
    other = tmp_path / "elsewhere"
    other.mkdir()
    monkeypatch.chdir(work)
    monkeypatch.delenv("AFFECTMOTION_DATA", raising=False)
    return {"work": work, "beside": beside, "other": other}


def test_the_environment_variable_beats_the_placeholder(layout, monkeypatch) -> None:
    assert find_data_root() == layout["beside"].resolve()
    assert find_data_root("../shared/data") == layout["beside"].resolve()
    monkeypatch.setenv("AFFECTMOTION_DATA", str(layout["other"]))
    for placeholder in (None, "", "../shared/data", Path("../shared/data"), "../shared/data/"):
        assert find_data_root(placeholder) == layout["other"].resolve(), placeholder
    # a real folder given explicitly still wins over the variable
    assert find_data_root(layout["beside"]) == layout["beside"].resolve()


def test_errors_name_the_argument_and_the_variable_not_the_cli(layout, monkeypatch) -> None:
    with pytest.raises(DataNotFoundError) as err:
        find_data_root(layout["work"] / "missing")
    message = str(err.value)
    assert "missing: no such data root folder" in message
    assert "AFFECTMOTION_DATA" in message and "data_root" in message and "--data" not in message
    monkeypatch.setenv("AFFECTMOTION_DATA", str(layout["work"] / "gone"))
    with pytest.raises(DataNotFoundError, match=r"AFFECTMOTION_DATA=.*gone: no such folder"):
        find_data_root()
    with pytest.raises(DataNotFoundError, match="AFFECTMOTION_DATA"):
        load_corpus("moda-bvh", "../shared/data")  # the placeholder does not hide a bad variable


def test_python_and_the_cli_read_the_variable(data_root: Path, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("AFFECTMOTION_DATA", str(data_root))
    assert len(load_corpus("moda-bvh", "../shared/data")) == 5  # the README's old spelling
    assert len(load_corpus("moda-bvh")) == 5
    assert main(["data", "corpus", "moda-bvh"]) == 0
    assert "AV_8Walk_HVHA_Rep1" in capsys.readouterr().out
