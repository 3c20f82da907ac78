"""``PlainFCRBM``: the FCRBM's CD training written straightforwardly, the check that
``bench_train.py``'s timed trainer computes the same update (every conditional and statistic
computed from scratch, as in a first implementation, in float32 with the trainer's random
draws)."""

from __future__ import annotations

import numpy as np

from affectmotion.training import TrainConfig, TrainingSet


def _sigmoid(x: np.ndarray) -> np.ndarray:
    return 1.0 / (1.0 + np.exp(-x))


class PlainFCRBM:
    """The FCRBM written straightforwardly: each conditional recomputes the dynamic biases, the
    positive and negative statistics are computed separately, each from scratch."""

    AUTOREGRESSIVE = ("Ap", "Av")
    BIASES = ("a", "b")

    def __init__(self, params: dict[str, np.ndarray]) -> None:
        self.params = {k: np.array(v, dtype=np.float32) for k, v in params.items()}

    def hidden_probs(self, v, p, z):
        P = self.params
        yF = z @ P["Wy"]
        b_hat = P["b"] + ((p @ P["Bp"]) * yF) @ P["Bh"].T
        return _sigmoid(b_hat + ((v @ P["Wv"]) * yF) @ P["Wh"].T)

    def visible_mean(self, h, p, z):
        P = self.params
        yF = z @ P["Wy"]
        a_hat = P["a"] + ((p @ P["Ap"]) * yF) @ P["Av"].T
        return a_hat + ((h @ P["Wh"]) * yF) @ P["Wv"].T

    def statistics(self, v, h, p, z):
        P = self.params
        yF = z @ P["Wy"]
        pA, pB = p @ P["Ap"], p @ P["Bp"]
        d = v - (P["a"] + (pA * yF) @ P["Av"].T)
        vF, hF = v @ P["Wv"], h @ P["Wh"]
        return {
            "Wv": v.T @ (hF * yF),
            "Wh": h.T @ (vF * yF),
            "Wy": z.T @ (vF * hF + (d @ P["Av"]) * pA + (h @ P["Bh"]) * pB),
            "Av": d.T @ (pA * yF),
            "Ap": p.T @ ((d @ P["Av"]) * yF),
            "Bh": h.T @ (pB * yF),
            "Bp": p.T @ ((h @ P["Bh"]) * yF),
            "a": d.sum(0),
            "b": h.sum(0),
        }

    def cd(self, v, p, z, rng, k):
        u = rng.random((k, len(v), self.params["b"].shape[0]), dtype=np.float32)
        h0 = self.hidden_probs(v, p, z)
        pos = self.statistics(v, h0, p, z)
        h = h0
        for step in range(k):
            vk = self.visible_mean((h > u[step]).astype(np.float32), p, z)
            h = self.hidden_probs(vk, p, z)
        neg = self.statistics(vk, h, p, z)
        return {name: pos[name] - neg[name] for name in pos}

    def train_epoch(self, data: TrainingSet, cfg: TrainConfig, rng, epoch: int, vel) -> None:
        order = data.epoch_order(rng, cfg.balance)
        mom = cfg.momentum_at(epoch)
        for s in range(0, len(order), cfg.batch_size):
            v, p, z = data.batch(order[s : s + cfg.batch_size])
            p = p + np.float32(cfg.past_noise_std) * rng.standard_normal(p.shape, np.float32)
            stats = self.cd(v, p, z, rng, cfg.cd_steps)
            for name, W in self.params.items():
                lr = cfg.lr_autoregressive if name in self.AUTOREGRESSIVE else cfg.lr
                wd = 0.0 if name in self.BIASES else cfg.weight_decay
                vel[name] = mom * vel[name] + lr * (stats[name] / len(v) - wd * W)
                self.params[name] = W + vel[name]
