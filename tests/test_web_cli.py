"""``affectmotion serve`` argument checking: clear one-line errors, never a traceback."""

from __future__ import annotations

import pytest

from affectmotion.apps.web.threads import blas_threads, limit_blas_threads, loaded_openblas
from affectmotion.cli.common import checkpoint_path
from affectmotion.cli.main import main
from affectmotion.errors import AffectMotionError


def test_missing_model_file_is_a_clear_error(tmp_path, capsys) -> None:
    missing = tmp_path / "nope.npz"
    assert main(["serve", "--model", str(missing)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("affectmotion: error:") and str(missing) in err
    assert "\n" not in err and "Traceback" not in err


def test_a_file_that_is_not_a_checkpoint(tmp_path, capsys) -> None:
    bad = tmp_path / "model.npz"
    bad.write_bytes(b"this is not a checkpoint")
    assert main(["serve", "--model", str(bad), "--port", "0"]) == 2
    err = capsys.readouterr().err
    assert "not an affectmotion checkpoint" in err and str(bad) in err


@pytest.mark.parametrize(
    ("flags", "word"),
    [
        (["--fps", "0"], "--fps"),
        (["--fps", "nan"], "--fps"),
        (["--port", "70000"], "--port"),
        (["--max-clients", "0"], "--max-clients"),
        (["--gibbs", "-1"], "--gibbs"),
        (["--blas-threads", "-2"], "--blas-threads"),
    ],
)
def test_bad_flags(tmp_path, capsys, flags: list[str], word: str) -> None:
    assert main(["serve", "--model", str(tmp_path / "m.npz"), *flags]) == 2
    assert word in capsys.readouterr().err


def test_default_model_is_the_pretrained_one_or_a_clear_error() -> None:
    from affectmotion.pretrained import DEFAULT, MODELS

    try:
        path = checkpoint_path(None)
    except AffectMotionError as exc:  # not shipped in this installation
        assert "--model" in str(exc) and MODELS[DEFAULT] in str(exc)
    else:
        assert path.is_file() and path.name == MODELS[DEFAULT]


def test_blas_thread_limit_finds_numpys_openblas() -> None:
    import numpy as np

    np.ones((4, 4)) @ np.ones((4, 4))  # make sure BLAS is loaded
    libs = loaded_openblas()
    assert libs, "numpy's OpenBLAS should be mapped into this process"
    before = blas_threads()
    assert before and set(before) <= set(libs)
    try:
        changed = limit_blas_threads(1)
        assert changed and set(changed) <= set(libs)
        assert all(blas_threads()[p] == 1 for p in changed)
    finally:
        for path, n in before.items():
            limit_blas_threads(n, [path])
    assert blas_threads() == before
