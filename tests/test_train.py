"""The trainer: minibatches, schedules, logs, checkpoints, divergence guard, kill-and-resume,
and training on real Bandai walks against the repeat-last-frame baseline; the config files;
the train CLI end to end."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from affectmotion.cli.main import main
from affectmotion.errors import ConfigError
from affectmotion.model.baselines import LinearAR
from affectmotion.model.checkpoint import load_checkpoint
from affectmotion.model.fcrbm import FCRBM, FCRBMConfig
from affectmotion.training import (
    TrainConfig,
    Trainer,
    TrainingDivergedError,
    TrainingSet,
    load_config,
    resume,
    train,
)
from affectmotion.training.trainer import (
    one_step_error,
    repeat_last_error,
    training_context,
    training_past,
)

D2 = "bandai/dataset-2-walk/data"
STYLES = {
    "active": (0.0, 1.0, "NVHA"),
    "normal": (0.0, 0.0, "NVNA"),
    "exhausted": (0.0, -1.0, "NVLA"),
}


@pytest.fixture(scope="module")
def walks(data_root: Path) -> dict:
    """Real rows: takes 1-3 of three dataset-2 styles to train on, take 4 held out."""
    from affectmotion.mocap.bvh import read_bvh
    from affectmotion.representation import Representation

    folder = data_root / D2
    train, held = [], []
    for style, (v, a, zone) in STYLES.items():
        for take in (1, 2, 3, 4):
            m = read_bvh(folder / f"dataset-2_walk_{style}_{take:03d}.bvh")
            (held if take == 4 else train).append((m, np.array([v, a], np.float32), zone))
    rep = Representation().fit([m for m, _, _ in train])

    def rows(items):
        return TrainingSet.from_clips(
            [(rep.transform(m), c) for m, c, _ in items],
            names=[m.name for m, _, _ in items],
            order=6,
            zones=[z for *_, z in items],
        )

    tr = rows(train)
    ho = TrainingSet.from_clips(
        [(rep.transform(m), c) for m, c, _ in held],
        order=6,
        zones=[z for *_, z in held],
        coding=tr.coding,
    )
    return {"train": tr, "heldout": ho, "rep": rep}


def marked_clips(lengths=(20, 9, 4, 30), D=3) -> list:
    """Clips whose rows all equal the clip's index, so a crossing past is visible."""
    return [(np.full((n, D), float(i), np.float32), [0.0, 0.0]) for i, n in enumerate(lengths)]


# -- minibatches -------------------------------------------------------------------------------
def test_targets_have_order_predecessors_in_their_own_clip() -> None:
    data = TrainingSet.from_clips(marked_clips(), order=5)
    assert data.n_frames == (20 - 5) + (9 - 5) + 0 + (30 - 5)  # the 4-frame clip gives none
    v, p, z = data.batch(data.valid)
    past = p.reshape(len(v), 5, 3)
    np.testing.assert_array_equal(past, np.broadcast_to(v[:, None, :], past.shape))
    assert z.dtype == np.float32 and np.all(z == 2.0)  # public 0 -> model 2
    # pasts are oldest first: frame t's past is rows t-5 .. t-1
    seq = TrainingSet.from_clips([(np.arange(12.0)[:, None], [0.0])], order=3)
    _, p, _ = seq.batch(np.array([5, 11]))
    np.testing.assert_array_equal(p, [[2, 3, 4], [8, 9, 10]])


def test_epochs_are_reshuffled_permutations_of_the_valid_frames() -> None:
    data = TrainingSet.from_clips(marked_clips(), order=2)
    rng = np.random.default_rng(0)
    a, b = data.epoch_order(rng), data.epoch_order(rng)
    assert sorted(a) == sorted(data.valid) == sorted(b)
    assert not np.array_equal(a, b)


def test_balanced_epochs_give_every_zone_the_same_share() -> None:
    clips = [(np.zeros((n, 2), np.float32), [0.0]) for n in (1002, 102, 302)]
    data = TrainingSet.from_clips(clips, order=2, zones=["big", "small", "mid"])
    order = data.epoch_order(np.random.default_rng(1), balance=True)
    zone = dict(zip(data.valid.tolist(), data.frame_zone.tolist(), strict=True))
    counts = np.bincount([zone[i] for i in order.tolist()])
    assert len(order) == 3 * (data.n_frames // 3)
    assert counts.min() == counts.max() == data.n_frames // 3
    small = [i for i in order.tolist() if data.zone_names[zone[i]] == "small"]
    assert set(small) == set(data.valid[data.frame_zone == data.zone_names.index("small")])
    big = [i for i in order.tolist() if data.zone_names[zone[i]] == "big"]
    assert len(set(big)) == len(big)  # the large zone is subsampled without repeats


# -- the update rule ---------------------------------------------------------------------------
def tiny_setup(seed: int = 0):
    t = np.arange(120) / 30
    clips = [(np.sin(2 * np.pi * t[:, None] * (1 + i) + np.arange(4)), [i - 1.0]) for i in range(3)]
    data = TrainingSet.from_clips([(c.astype(np.float32), z) for c, z in clips], order=2)
    model = FCRBM.init(
        FCRBMConfig(4, 1, 6, 5, 2, learn_R=True, n_features=2), np.random.default_rng(seed)
    )
    return data, model


def test_training_past_and_context_noise() -> None:
    D, N, B = 3, 4, 2000
    past = np.random.default_rng(0).standard_normal((B, N * D)).astype(np.float32)
    # the paper's setting: unit noise on the past
    rng_a, rng_b = np.random.default_rng(1), np.random.default_rng(1)
    noisy = training_past(past.copy(), TrainConfig(), rng_a)
    np.testing.assert_array_equal(noisy, past + rng_b.standard_normal(past.shape, np.float32))
    assert abs(float((noisy - past).std()) - 1.0) < 0.01
    # context noise: per window and per context value, off by default
    z = np.tile(np.float32([[1.0, 3.0]]), (B, 1))
    assert training_context(z, TrainConfig(), np.random.default_rng(3)) is z
    jittered = training_context(z, TrainConfig(context_noise_std=0.3), np.random.default_rng(3))
    assert np.allclose((jittered - z).std(axis=0), 0.3, atol=0.02)
    assert abs(float(np.corrcoef((jittered - z).T)[0, 1])) < 0.1
    # a constant unit after the affect values keeps its 1
    zc = np.tile(np.float32([[1.0, 3.0, 1.0]]), (B, 1))
    jc = training_context(zc, TrainConfig(context_noise_std=0.3), np.random.default_rng(3), 2)
    np.testing.assert_array_equal(jc[:, 2], 1.0)
    np.testing.assert_array_equal(jc[:, :2], jittered)
    with pytest.raises(ConfigError, match="context_noise_std"):
        TrainConfig(context_noise_std=-1.0)


def test_update_follows_the_reference_rule_with_learning_rate_groups_and_momentum() -> None:
    data, model = tiny_setup()
    start = model.to_arrays()
    cfg = TrainConfig(
        epochs=2, batch_size=1000, momentum_epochs=1, eval_every=0, checkpoint_every=0, cd_steps=2
    )
    Trainer(model, data, cfg, np.random.default_rng(5), progress=False).run()
    # replay by hand: one batch per epoch, momentum 0 then 0.9
    ref = FCRBM.from_arrays(model.config, start)
    rng = np.random.default_rng(5)
    vel = {k: np.zeros_like(w) for k, w in start.items()}
    for epoch in range(2):
        order = data.epoch_order(rng, cfg.balance)
        v, p, z = data.batch(order)
        p = p + rng.standard_normal(p.shape, dtype=np.float32)
        stats = ref.cd_statistics(v, p, z, rng, k=2).stats
        mom = 0.0 if epoch == 0 else 0.9
        for k, W in ref.params.items():
            lr = 1e-3 if k in ("Ap", "Av", "R") else 1e-2
            wd = 0.0 if k in ("a", "b") else 2e-4
            vel[k] = mom * vel[k] + lr * (stats[k] / len(v) - wd * W)
            W += vel[k]
    for k in start:
        np.testing.assert_allclose(model.params[k], ref.params[k], rtol=1e-5, atol=1e-7, err_msg=k)
        assert not np.array_equal(model.params[k], start[k]), k


def test_momentum_schedule_and_config_files() -> None:
    cfg = load_config("paper").train
    assert [cfg.momentum_at(e) for e in range(7)] == [0, 0, 0, 0, 0, 0.9, 0.9]
    assert (cfg.lr, cfg.lr_autoregressive, cfg.weight_decay) == (1e-2, 1e-3, 2e-4)
    assert (cfg.batch_size, cfg.past_noise_std) == (100, 1.0)
    paper = load_config("paper").model
    assert (paper.n_hidden, paper.n_factors, paper.order) == (400, 300, 6)
    assert load_config("small").model.n_hidden < 100


def test_config_errors_name_the_file(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("[train]\nepochz = 3\n")
    with pytest.raises(ConfigError, match=r"bad\.toml.*epochz"):
        load_config(bad)
    bad.write_text("[model\n")
    with pytest.raises(ConfigError, match=r"bad\.toml.*TOML"):
        load_config(bad)
    with pytest.raises(ConfigError, match="no such config"):
        load_config(tmp_path / "missing.toml")
    for value in ('"ten"', "-1"):
        bad.write_text(f"[data]\nvet_seconds = {value}\n")
        with pytest.raises(ConfigError, match=r"bad\.toml.*vet_seconds"):
            load_config(bad)
    assert load_config("paper").data.vet_seconds == 10.0
    bad.write_text("[data]\nseed_balance = 3\n")
    with pytest.raises(ConfigError, match=r"bad\.toml.*seed_balance"):
        load_config(bad)
    assert load_config("paper").data.seed_balance == "dataset"


# -- logs, checkpoints, the divergence guard ---------------------------------------------------
def test_log_lines_and_atomic_checkpoints(walks: dict, tmp_path: Path, monkeypatch) -> None:
    tr, ho = walks["train"], walks["heldout"]
    model = FCRBM.init(FCRBMConfig(tr.n_visible, 2, 16, 12, 6), np.random.default_rng(0))
    cfg = TrainConfig(epochs=3, checkpoint_every=2, eval_every=1, eval_gibbs=2, eval_max_frames=100)
    out, log = tmp_path / "m.npz", tmp_path / "m.log.jsonl"
    saved_epochs = []
    batch = tr.batch

    def spy(idx: np.ndarray) -> tuple:  # before every minibatch: what is on disk now?
        if out.exists():
            saved_epochs.append(load_checkpoint(out).train_state.epoch)
        return batch(idx)

    monkeypatch.setattr(tr, "batch", spy)

    files = {"checkpoint_path": out, "log_path": log}
    Trainer(model, tr, cfg, np.random.default_rng(1), heldout=ho, progress=False, **files).run()
    lines = [json.loads(x) for x in log.read_text().splitlines()]
    assert [x["epoch"] for x in lines] == [1, 2, 3]
    for x in lines:
        assert x["recon_error"] > 0 and x["seconds"] > 0 and x["frames"] > 0
        assert x["heldout_one_step"] > 0
        assert x["heldout_repeat_last"] == pytest.approx(
            repeat_last_error(ho, ho.eval_indices(100))
        )
        assert set(x["weight_norms"]) == set(model.params)
    assert sorted(set(saved_epochs)) == [2]  # written after epoch 2 (and at the end)
    ck = load_checkpoint(out)
    assert ck.train_state.epoch == 3 and ck.train_state.finished
    assert [h["epoch"] for h in ck.history] == [1, 2, 3]
    assert [p.name for p in tmp_path.iterdir()] != [] and not list(tmp_path.glob("*.tmp"))


def test_divergence_guard_stops_and_keeps_the_last_good_state(tmp_path: Path) -> None:
    data, model = tiny_setup()
    cfg = TrainConfig(
        epochs=50,
        batch_size=50,
        lr=5.0,
        lr_autoregressive=5.0,
        momentum_epochs=1,
        eval_every=0,
        checkpoint_every=0,
    )
    out, log = tmp_path / "m.npz", tmp_path / "log.jsonl"
    files = {"checkpoint_path": out, "log_path": log}
    with pytest.raises(TrainingDivergedError, match="diverged in epoch") as info:
        Trainer(model, data, cfg, np.random.default_rng(0), progress=False, **files).run()
    err = info.value
    assert 1 <= err.epoch < 50 and str(out) in str(err)
    ck = load_checkpoint(out)
    assert ck.train_state.epoch == err.epoch - 1  # the end of the last good epoch
    assert all(np.isfinite(w).all() for w in ck.model.to_arrays().values())
    last = json.loads(log.read_text().splitlines()[-1])
    assert last["epoch"] == err.epoch and "diverged" in last


KILL_SCRIPT = textwrap.dedent(
    """
    import os, signal, sys
    import numpy as np
    from affectmotion.model.checkpoint import load_checkpoint
    from affectmotion.model.fcrbm import FCRBM, FCRBMConfig
    from affectmotion.training import TrainConfig, Trainer, TrainingSet

    rows_path, out, mid, kill_at = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
    f = np.load(rows_path)
    clips = [(f[f"rows{i}"], f[f"ctx{i}"]) for i in range(int(f["n"]))]
    data = TrainingSet.from_clips(clips, order=6, zones=[str(z) for z in f["zones"]])
    cfg = TrainConfig(epochs=4, momentum_epochs=1, checkpoint_every=1, eval_every=0, cd_steps=2)
    if kill_at > 0:
        rng = np.random.default_rng(42)
        model = FCRBM.init(FCRBMConfig(data.n_visible, 2, 24, 16, 6), rng)
        trainer = Trainer(model, data, cfg, rng, checkpoint_path=out, progress=False)
        batch, done = data.batch, [0]
        def killing(idx):  # before minibatch kill_at: (a mid-epoch save, then) SIGKILL
            done[0] += 1
            if done[0] == kill_at:
                if mid:
                    trainer.save()
                os.kill(os.getpid(), signal.SIGKILL)
            return batch(idx)
        data.batch = killing
        trainer.run()
    else:
        ck = load_checkpoint(out)
        st = ck.train_state
        print("resuming at", st.epoch, st.batch, flush=True)
        Trainer(ck.model, data, cfg, st.make_rng(), checkpoint_path=out, state=st,
                history=ck.history, progress=False).run()
    """
)


@pytest.mark.parametrize("mid", [0, 1])
def test_killed_run_resumes_to_identical_weights(walks: dict, tmp_path: Path, mid: int) -> None:
    """Killed in the middle of epoch 2, after the checkpoint of epoch 1 (or, ``mid``, after a
    save there), the run resumes from the file and ends with the uninterrupted run's weights."""
    tr = walks["train"]
    n = len(tr.names)
    rows = {f"rows{i}": tr.clip_rows(i) for i in range(n)}
    rows |= {f"ctx{i}": tr.coding.decode(tr.clip_z(i)) for i in range(n)}
    np.savez(tmp_path / "rows.npz", n=n, zones=np.array(tr.zones), **rows)
    script = tmp_path / "run.py"
    script.write_text(KILL_SCRIPT)
    out = tmp_path / "killed.npz"
    batches = -(-tr.n_frames // 100)
    kill_at = batches + batches // 2 + 1  # in the middle of epoch 2
    args = [sys.executable, str(script), str(tmp_path / "rows.npz"), str(out), str(mid)]
    killed = subprocess.run([*args, str(kill_at)], capture_output=True, text=True)
    assert killed.returncode == -signal.SIGKILL, killed.stderr
    st = load_checkpoint(out).train_state
    if mid:
        assert st.epoch == 1 and st.batch > 0 and st.order is not None  # a mid-epoch state
    else:
        assert (st.epoch, st.batch) == (1, 0)
    resumed = subprocess.run([*args, "0"], capture_output=True, text=True)
    assert resumed.returncode == 0, resumed.stderr
    assert f"resuming at 1 {st.batch}" in resumed.stdout

    # the same run, uninterrupted, in this process
    rng = np.random.default_rng(42)
    model = FCRBM.init(FCRBMConfig(tr.n_visible, 2, 24, 16, 6), rng)
    cfg = TrainConfig(epochs=4, momentum_epochs=1, checkpoint_every=0, eval_every=0, cd_steps=2)
    Trainer(model, tr, cfg, rng, progress=False).run()
    final = load_checkpoint(out)
    assert final.train_state.epoch == 4
    for k, w in model.to_arrays().items():
        np.testing.assert_array_equal(final.model.params[k], w, err_msg=k)
    assert [h["epoch"] for h in final.history] == [1, 2, 3, 4]


# -- real data ---------------------------------------------------------------------------------
def test_training_on_real_walks_beats_repeating_the_last_frame(walks: dict) -> None:
    """A small FCRBM on ~2,300 real frames: held-out one-step error far below repeat-last.

    Not the reference settings: no noise on the past (the reference std of 1 makes the model
    discount the past, trading one-step accuracy for stable free runs; the benchmark reports
    both) and a 3x faster autoregressive learning rate, so that 100 epochs suffice."""
    tr, ho = walks["train"], walks["heldout"]
    rng = np.random.default_rng(0)
    model = FCRBM.init(FCRBMConfig(tr.n_visible, 2, 64, 48, 6), rng)
    cfg = TrainConfig(
        epochs=100, past_noise_std=0.0, lr_autoregressive=3e-3, eval_every=0, checkpoint_every=0
    )
    idx = ho.eval_indices(600)
    before = one_step_error(model, ho, idx, np.random.default_rng(1), n_gibbs=5)
    Trainer(model, tr, cfg, rng, progress=False).run()
    after = one_step_error(model, ho, idx, np.random.default_rng(1), n_gibbs=5)
    repeat = repeat_last_error(ho, idx)
    linear = one_step_error(LinearAR.fit(tr), ho, idx, rng)
    print(
        f"one-step held-out MSE: FCRBM {after:.4f} (untrained {before:.4f}), "
        f"repeat-last {repeat:.4f}, linear AR {linear:.4f}"
    )
    assert after < 0.65 * repeat
    assert after < 0.2 * before


# -- the CLI -----------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def manifest(data_root: Path, tmp_path_factory) -> Path:
    folder = data_root / D2
    lines = ["path,valence,arousal"]
    for style, (v, a, _) in STYLES.items():
        for take in (1, 2):
            lines.append(f"{folder / f'dataset-2_walk_{style}_{take:03d}.bvh'},{v},{a}")
    path = tmp_path_factory.mktemp("corpus") / "walks.csv"
    path.write_text("\n".join(lines) + "\n")
    return path


def test_cli_train_then_resume_equals_one_longer_run(
    manifest: Path, tmp_path: Path, capsys
) -> None:
    common = [
        "train",
        "--corpus",
        str(manifest),
        "--config",
        "small",
        "--quiet",
        "--hidden",
        "16",
        "--factors",
        "8",
        "--holdout",
        "*normal_002",
        "--allow-outside-paths",  # the manifest lists the shared data's files
    ]
    a, b = tmp_path / "a.npz", tmp_path / "b.npz"
    assert main([*common, "--out", str(a), "--epochs", "2", "--seed", "3"]) == 0
    resume_a = ["train", "--out", str(a), "--resume", "--epochs", "3", "--quiet"]
    assert main([*resume_a, "--allow-outside-paths"]) == 0
    assert main([*common, "--out", str(b), "--epochs", "3", "--seed", "3"]) == 0
    ca, cb = load_checkpoint(a), load_checkpoint(b)
    for k, w in cb.model.to_arrays().items():
        np.testing.assert_array_equal(ca.model.params[k], w, err_msg=k)
    assert any("normal_002" in n for n in ca.meta.heldout_clips)
    assert set(ca.seeds) == {"NVHA", "NVNA", "NVLA"}
    assert ca.representation.n_dims_ == ca.model.n_visible
    log = [json.loads(x) for x in (tmp_path / "a.log.jsonl").read_text().splitlines()]
    assert [x["epoch"] for x in log] == [1, 2, 3]
    assert "held-out one-step error" in capsys.readouterr().out


def small(**overrides: object):
    """The small config at 8 hidden units and 4 factors, with ``{section__key: value}``."""
    sizes = {("model", "n_hidden"): 8, ("model", "n_factors"): 4}
    more = {tuple(k.split("__")): v for k, v in overrides.items()}
    return load_config("small").with_overrides(sizes | more)


def test_a_context_constant_model_trains_generates_and_resumes(
    manifest: Path, tmp_path: Path
) -> None:
    from affectmotion.generate.agent import Agent

    out = tmp_path / "cc.npz"
    config = small(train__epochs=2, model__context_constant=True, train__context_noise_std=0.3)
    ck = train(str(manifest), config, out=out, allow_outside=True)
    assert ck.context.constant and ck.model.config.n_context == 3
    assert ck.model.params["Wy"].shape[0] == 3  # one more gate row: the gates' constant part
    assert ck.config["model"]["context_constant"] is True
    np.testing.assert_array_equal(next(iter(ck.seeds.values())).context.shape[1:], (2,))
    agent = Agent(ck, rng=1)
    poses = [agent.step(-1.0, 0.5) for _ in range(8)]
    assert all(np.isfinite(p.rotations).all() for p in poses)
    again = resume(out, overrides={("train", "epochs"): 3}, allow_outside=True)
    assert again.context.constant and load_checkpoint(out).train_state.epoch == 3


def test_phases_train_on_every_phase_and_resume(data_root: Path, tmp_path: Path) -> None:
    out = tmp_path / "moda.npz"
    config = small(data__holdout=["none"], data__phases=True, train__epochs=1)
    train("moda-positions", config, data_root=data_root, out=out)
    ck = load_checkpoint(out)
    assert len(ck.meta.train_clips) == 36  # 9 takes at 120 fps, 4 phases each at 30
    assert ck.config["data"]["phases"] is True and ck.representation.fps_ == 30.0
    resume(out, overrides={("train", "epochs"): 2}, data_root=data_root)  # the same clips again
    assert len(load_checkpoint(out).history) == 2


def test_cli_errors(manifest: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "m.npz"
    out.write_text("not a model")
    assert main(["train", "--corpus", str(manifest), "--out", str(out), "--quiet"]) == 2
    assert "--resume" in capsys.readouterr().err
    assert main(["train", "--out", str(out), "--resume", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert str(out) in err and "not an affectmotion checkpoint" in err
    assert (
        main(
            [
                "train",
                "--corpus",
                str(manifest),
                "--out",
                str(tmp_path / "x.npz"),
                "--holdout",
                "nothing-like-this",
                "--allow-outside-paths",
                "--quiet",
            ]
        )
        == 2
    )
    assert "matches no clip" in capsys.readouterr().err
    # a manifest listing files outside its folder needs --allow-outside-paths
    assert main(["train", "--corpus", str(manifest), "--out", str(tmp_path / "y.npz")]) == 2
    err = capsys.readouterr().err
    assert "walks.csv:2: file" in err and "--allow-outside-paths" in err
    assert not (tmp_path / "y.npz").exists()
