"""Checkpoints: one npz file without pickles; round trip of every part; clear errors."""

from __future__ import annotations

import io
import json
import zipfile
from pathlib import Path

import numpy as np
import pytest

from affectmotion.affect import ContextCoding
from affectmotion.errors import CheckpointError, ConfigError
from affectmotion.model.checkpoint import (
    FORMAT_VERSION,
    Checkpoint,
    CheckpointMeta,
    SeedSet,
    TrainState,
    checkpoint_bytes,
    load_checkpoint,
    save_checkpoint,
)
from affectmotion.model.crbm import CRBM, CRBMConfig
from affectmotion.model.fcrbm import FCRBM, FCRBMConfig
from affectmotion.training import TrainingSet, seed_windows


@pytest.fixture(scope="module")
def real(data_root: Path) -> dict:
    """A representation fitted on two real Bandai walks, and their rows."""
    from affectmotion.mocap.bvh import read_bvh
    from affectmotion.representation import Representation

    folder = data_root / "bandai/dataset-1/data"
    motions = [read_bvh(folder / f"dataset-1_walk_{s}_001.bvh") for s in ("happy", "sad")]
    rep = Representation().fit(motions)
    data = TrainingSet.from_clips(
        [(rep.transform(m), [v, v]) for m, v in zip(motions, (1.0, -1.0), strict=True)],
        names=[m.name for m in motions],
        order=6,
        zones=["HVHA", "LVLA"],
        coding=ContextCoding(),
    )
    return {"rep": rep, "data": data, "motions": motions}


def make_checkpoint(real: dict, learn_R: bool = True) -> Checkpoint:
    data = real["data"]
    cfg = FCRBMConfig(data.n_visible, 2, 10, 7, 6, learn_R, n_features=3 if learn_R else None)
    model = FCRBM.init(cfg, np.random.default_rng(0))
    rng = np.random.default_rng(1)
    state = TrainState(
        epoch=3,
        batch=5,
        rng_state=rng.bit_generator.state,
        velocity={k: np.full(v.shape, 0.5, np.float32) for k, v in model.params.items()},
        order=np.arange(17, dtype=np.int64),
        extra={"recon_sum": 1.5, "best_recon": None},
    )
    return Checkpoint(
        model=model,
        representation=real["rep"],
        seeds=seed_windows(data, 3),
        context=data.coding,
        config={"train": {"epochs": 9}, "seed": 4},
        meta=CheckpointMeta(
            corpus="two walks", history=[{"epoch": 1, "recon_error": float("nan")}]
        ),
        train_state=state,
    )


def test_round_trip_keeps_every_part(real: dict, tmp_path: Path) -> None:
    ck = make_checkpoint(real)
    path = save_checkpoint(tmp_path / "model.fcrbm", ck)  # any suffix
    back = load_checkpoint(path)
    assert back.model.config == ck.model.config
    for k, w in ck.model.to_arrays().items():
        np.testing.assert_array_equal(back.model.params[k], w)
    # representation (and the skeleton inside it) reproduces the same rows and motion
    m = real["motions"][0]
    np.testing.assert_array_equal(back.representation.transform(m), real["rep"].transform(m))
    assert back.skeleton.names == m.skeleton.names
    assert back.representation.dim_names_ == real["rep"].dim_names_
    # seeds for every zone, with their context and sources
    assert set(back.seeds) == {"HVHA", "LVLA"}
    for zone, s in ck.seeds.items():
        np.testing.assert_array_equal(back.seeds[zone].windows, s.windows)
        np.testing.assert_array_equal(back.seeds[zone].context, s.context)
        assert back.seeds[zone].sources == s.sources
        assert s.windows.shape[1:] == (6, real["data"].n_visible)
    np.testing.assert_array_equal(back.seeds["HVHA"].context[0], [1.0, 1.0])  # public values
    assert back.context == ContextCoding(("valence", "arousal"), 2.0)
    np.testing.assert_array_equal(back.encode_context([0.0, -1.0]), [2.0, 1.0])
    assert back.config == {"train": {"epochs": 9}, "seed": 4}
    assert back.meta.corpus == "two walks" and np.isnan(back.history[0]["recon_error"])
    # the training state, down to the random generator
    ts = back.train_state
    assert (ts.epoch, ts.batch, ts.extra) == (3, 5, {"recon_sum": 1.5, "best_recon": None})
    np.testing.assert_array_equal(ts.order, np.arange(17))
    np.testing.assert_array_equal(ts.velocity["Wv"], ck.train_state.velocity["Wv"])
    a, b = ts.make_rng(), ck.train_state.make_rng()
    np.testing.assert_array_equal(a.random(5), b.random(5))


def test_meta_is_typed_and_keeps_keys_it_does_not_know(real: dict, tmp_path: Path) -> None:
    ck = make_checkpoint(real)
    ck.meta = CheckpointMeta(corpus="c", train_clips=["a"], extra={"from_a_later_version": [1]})
    back = load_checkpoint(save_checkpoint(tmp_path / "m.npz", ck))
    assert back.meta.train_clips == ["a"] and back.meta.heldout_zone is None
    assert back.meta.extra == {"from_a_later_version": [1]}
    assert back.meta.to_dict()["from_a_later_version"] == [1]
    with pytest.raises(CheckpointError, match="meta record"):
        CheckpointMeta.from_dict(["not", "a", "dict"], "x.npz")


def test_context_coding_with_a_constant_unit() -> None:
    plain, const = ContextCoding(), ContextCoding(constant=True)
    assert (plain.n_dims, plain.n_inputs, const.n_dims, const.n_inputs) == (2, 2, 2, 3)
    values = np.float32([[-1.0, 1.5], [0.0, -1.5]])
    np.testing.assert_array_equal(plain.encode(values), values + 2)
    z = const.encode(values)
    np.testing.assert_array_equal(z, [[1.0, 3.5, 1.0], [2.0, 0.5, 1.0]])
    np.testing.assert_array_equal(const.decode(z), values)
    np.testing.assert_array_equal(const.encode([0.0, 0.0]), [2.0, 2.0, 1.0])
    assert ContextCoding.from_dict(const.to_dict()) == const
    # files written before the option have no "constant" key: no constant unit
    assert ContextCoding.from_dict({"names": ["valence", "arousal"], "offset": 2.0}) == plain
    with pytest.raises(ConfigError, match="expected 2"):
        const.encode([0.0, 0.0, 1.0])


def test_the_file_is_an_npz_without_pickles(real: dict, tmp_path: Path) -> None:
    path = save_checkpoint(tmp_path / "m.npz", make_checkpoint(real))
    with np.load(path, allow_pickle=False) as f:
        assert all(f[k].dtype != object for k in f.files)
        meta = json.loads(f["__meta__"].tobytes())
    assert meta["format"] == "affectmotion-checkpoint" and meta["version"] == FORMAT_VERSION
    assert meta["model"]["kind"] == "fcrbm"
    assert meta["representation"]["class"].startswith("affectmotion.representation")
    assert not list(tmp_path.glob("*.tmp"))


def test_baseline_crbm_checkpoints_too(tmp_path: Path) -> None:
    cfg = CRBMConfig(n_visible=5, n_context=2, n_hidden=4, order=3)
    m = CRBM.init(cfg, np.random.default_rng(0))
    back = load_checkpoint(save_checkpoint(tmp_path / "c.npz", Checkpoint(model=m)))
    assert isinstance(back.model, CRBM) and back.representation is None and not back.seeds
    np.testing.assert_array_equal(back.model.params["A"], m.params["A"])


def rewrite_meta(src: bytes, change) -> bytes:
    with np.load(io.BytesIO(src), allow_pickle=False) as f:
        arrays = {k: f[k] for k in f.files}
    meta = json.loads(arrays["__meta__"].tobytes())
    change(meta)
    arrays["__meta__"] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


def test_bad_files_give_checkpoint_errors_naming_the_file(real: dict, tmp_path: Path) -> None:
    good = checkpoint_bytes(make_checkpoint(real, learn_R=False))
    cases = {
        "missing.npz": None,
        "text.npz": b"hello, I am not a model",
        "truncated.npz": good[: len(good) // 2],
        "plain.npy": None,
        "foreign.npz": None,
        "nometa.npz": None,
        "v2.npz": rewrite_meta(good, lambda m: m.update(version=FORMAT_VERSION + 1)),
        "other.npz": rewrite_meta(good, lambda m: m.update(format="something-else")),
        "badkind.npz": rewrite_meta(good, lambda m: m["model"].update(kind="gan")),
        "badclass.npz": rewrite_meta(
            good, lambda m: m["representation"].__setitem__("class", "os:system")
        ),
        "constant.npz": rewrite_meta(good, lambda m: m["context"].update(constant=True)),
        "nocontext.npz": rewrite_meta(good, lambda m: m.pop("context")),
    }
    for name, content in cases.items():
        if content is not None:
            (tmp_path / name).write_bytes(content)
    np.save(tmp_path / "plain.npy", np.zeros(3))
    np.savez(tmp_path / "foreign.npz", weights=np.zeros(3))
    with zipfile.ZipFile(tmp_path / "nometa.npz", "w") as z:
        z.writestr("x.npy", b"junk")
    expected = {
        "missing.npz": "no such checkpoint",
        "text.npz": "not an affectmotion checkpoint",
        "truncated.npz": "not an affectmotion checkpoint",
        "plain.npy": "not an affectmotion checkpoint",
        "foreign.npz": "no __meta__",
        "nometa.npz": "not an affectmotion checkpoint",
        "v2.npz": f"version {FORMAT_VERSION + 1}",
        "other.npz": "format is not",
        "badkind.npz": "unknown model kind 'gan'",
        "badclass.npz": "refusing to load class 'os:system'",
        "constant.npz": "takes 2 context units but its coding gives 3",
        "nocontext.npz": "damaged context record",
    }
    for name, message in expected.items():
        with pytest.raises(CheckpointError) as info:
            load_checkpoint(tmp_path / name)
        assert str(tmp_path / name) in str(info.value), name
        assert message in str(info.value), (name, str(info.value))


def test_seed_set_checks_shapes() -> None:
    with pytest.raises(ValueError):
        SeedSet(np.zeros((2, 6, 3)), np.zeros((3, 2)))
    with pytest.raises(ValueError):
        SeedSet(np.zeros((6, 3)), np.zeros((6, 2)))


@pytest.mark.parametrize(
    ("name", "epochs", "context"),
    [
        ("bandai-walk", 600, ("valence", "arousal")),
        ("bandai-walk-2000", 2000, ("valence", "arousal")),
        ("bandai-walk-tempo", 250, ("valence", "arousal", "tempo")),
        ("moda-positions", 600, ("valence", "arousal")),
    ],
)
def test_shipped_models_are_complete_checkpoints(name: str, epochs: int, context: tuple) -> None:
    from affectmotion.pretrained import model_path
    from affectmotion.training.config import stored_config

    ck = load_checkpoint(model_path(name))
    corpus = name.removesuffix("-2000").removesuffix("-tempo")
    assert ck.meta.corpus == corpus and ck.train_state is None
    # its training settings are today's (resume, evaluate --holdout-zone and the CRBM baseline
    # read them back)
    cfg = stored_config(ck.config, name).train
    assert cfg.epochs == len(ck.history) == epochs
    assert ck.context.names == context and tuple(ck.config["data"]["context"]) == context
    assert ck.context.constant and ck.model.config.n_context == len(context) + 1
    # a tempo model gives valence and arousal to its callers; the rest is implied
    assert ck.context.commanded == ("valence", "arousal")
    assert ck.representation.n_dims_ == ck.model.n_visible
    assert set(ck.seeds) == set(ck.meta.zone_frames)
