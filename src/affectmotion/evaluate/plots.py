"""The evaluation report's plots (matplotlib, Agg), each returned as base64 PNG data for
``report.html``: per-zone confusion matrices, a figure like the paper's Fig. 7, transition
trajectories, feature distributions per zone, acceleration/jerk histograms and the velocity
spectra of :mod:`~affectmotion.evaluate.smoothness` (generated over recorded).
"""

from __future__ import annotations

import base64
import io
from collections.abc import Mapping, Sequence

import numpy as np

from affectmotion.affect import ZONES
from affectmotion.evaluate.features import FEATURES

LEVEL_LABELS = ("low", "neutral", "high")
KEY_FEATURES = (
    "speed", "cadence", "stride_length", "head_inclination", "trunk_flexion", "arm_swing",
    "jerk_mean", "effort_weight", "qom", "expansion_volume",
)  # fmt: skip


def _png(fig: object) -> str:
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90, bbox_inches="tight")
    plt.close(fig)
    return base64.b64encode(buf.getvalue()).decode("ascii")


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def plot_confusions(sets: Sequence[Mapping]) -> str | None:
    """Commanded zone (rows) x recognised zone (columns), one panel per set."""
    sets = [s for s in sets if s.get("zone_confusion")]
    if not sets:
        return None
    plt = _plt()
    fig, axes = plt.subplots(1, len(sets), figsize=(4.2 * len(sets), 4.0), squeeze=False)
    for ax, s in zip(axes[0], sets, strict=True):
        cm = np.asarray(s["zone_confusion"], dtype=float)
        rows = cm.sum(axis=1, keepdims=True)
        frac = np.divide(cm, rows, out=np.zeros_like(cm), where=rows > 0)
        ax.imshow(frac, vmin=0, vmax=1, cmap="Blues")
        for i in range(len(ZONES)):
            for j in range(len(ZONES)):
                if cm[i, j]:
                    ax.text(j, i, int(cm[i, j]), ha="center", va="center", fontsize=7,
                            color="white" if frac[i, j] > 0.5 else "black")  # fmt: skip
        ax.set_xticks(range(len(ZONES)), ZONES, rotation=90, fontsize=7)
        ax.set_yticks(range(len(ZONES)), ZONES, fontsize=7)
        ax.set_xlabel("recognised zone")
        ax.set_ylabel("commanded zone")
        ax.set_title(str(s["name"]), fontsize=9)
    return _png(fig)


def plot_fig7(sets: Sequence[Mapping]) -> str | None:
    """Mean recognised valence / arousal per commanded level with 95% CI, one line per set."""
    sets = [s for s in sets if s.get("fig7")]
    if not sets:
        return None
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.8))
    width = 0.8 / max(1, len(sets))
    for k, s in enumerate(sets):
        for ax, dim in zip(axes, ("valence", "arousal"), strict=True):
            rows = s["fig7"][dim]
            x = np.arange(3) + (k - (len(sets) - 1) / 2) * width
            m = np.array([np.nan if r["mean"] is None else r["mean"] for r in rows], float)
            lo = np.array([np.nan if r["lo"] is None else r["lo"] for r in rows], float)
            hi = np.array([np.nan if r["hi"] is None else r["hi"] for r in rows], float)
            ax.errorbar(x, m, yerr=[m - lo, hi - m], fmt="o-", capsize=3, label=str(s["name"]))
    for ax, dim in zip(axes, ("valence", "arousal"), strict=True):
        ax.plot([0, 2], [-1, 1], ":", color="grey", lw=1, label="ideal")
        ax.set_xticks(range(3), LEVEL_LABELS)
        ax.set_xlabel(f"commanded {dim}")
        ax.set_ylabel(f"recognised {dim}")
        ax.axhline(0, color="lightgrey", lw=0.8)
    axes[1].legend(fontsize=7, loc="upper left")
    return _png(fig)


def plot_transitions(transitions: Sequence[Mapping]) -> str | None:
    """Recognised valence and arousal over time against each commanded schedule."""
    if not transitions:
        return None
    plt = _plt()
    fig, axes = plt.subplots(
        len(transitions), 2, figsize=(9, 2.4 * len(transitions)), squeeze=False
    )
    for row, tr in zip(axes, transitions, strict=True):
        t = np.asarray(tr["times"], float)
        for d, (ax, dim) in enumerate(zip(row, ("valence", "arousal"), strict=True)):
            mean = np.asarray(tr["recognised_mean"], float)[:, d]
            lo = np.asarray(tr["recognised_lo"], float)[:, d]
            hi = np.asarray(tr["recognised_hi"], float)[:, d]
            ax.fill_between(t, lo, hi, alpha=0.25)
            ax.plot(t, mean, label="recognised (mean, 95% CI)")
            ax.plot(t, np.asarray(tr["commanded"], float)[:, d], "k--", label="commanded")
            top = float(np.nanmax(np.abs(np.r_[mean, 1.0])))
            ax.set_ylim(-min(max(1.6, 1.1 * top), 3.0), min(max(1.6, 1.1 * top), 3.0))
            ax.set_title(f"{tr['name']}: {dim}", fontsize=9)
            ax.set_xlabel("time (s)")
    axes[0, 0].legend(fontsize=7)
    fig.tight_layout()
    return _png(fig)


def plot_features(
    features: Mapping[str, Mapping], names: Sequence[str] = KEY_FEATURES
) -> str | None:
    """Box plots of key window features per zone, one box per set (recorded first); the value
    axis is limited to the recordings' range (+- its width) so one runaway set cannot flatten
    the others."""
    if not features:
        return None
    plt = _plt()
    idx = {n: i for i, n in enumerate(FEATURES)}
    names = [n for n in names if n in idx]
    sets = list(features)
    zones = [z for z in ZONES if any(z in set(features[s]["zones"]) for s in sets)]
    if not zones:
        return None
    cols = 2
    rows = (len(names) + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(11, 2.3 * rows), squeeze=False)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    width = 0.8 / len(sets)
    for ax, name in zip(axes.ravel(), names, strict=False):
        for k, s in enumerate(sets):
            x = np.asarray(features[s]["x"], float)
            zs = np.asarray(features[s]["zones"], dtype=object)
            data, pos = [], []
            for i, z in enumerate(zones):
                v = x[zs == z, idx[name]] if len(x) else np.zeros(0)
                if len(v):
                    data.append(v)
                    pos.append(i + (k - (len(sets) - 1) / 2) * width)
            if data:
                bp = ax.boxplot(data, positions=pos, widths=width * 0.9, showfliers=False,
                                patch_artist=True)  # fmt: skip
                for patch in bp["boxes"]:
                    patch.set_facecolor(colors[k % len(colors)])
                    patch.set_alpha(0.6)
        ax.set_xticks(range(len(zones)), zones, fontsize=7)
        ax.set_title(f"{name}: {FEATURES[name]}", fontsize=8)
        rec = np.asarray(features[sets[0]]["x"], float)
        if len(rec):  # keep the recordings readable when a generated set runs wild
            lo, hi = np.percentile(rec[:, idx[name]], [1, 99])
            span = max(hi - lo, 1e-9)
            cur = ax.get_ylim()
            ax.set_ylim(max(cur[0], lo - span), min(cur[1], hi + span))
    for ax in axes.ravel()[len(names) :]:
        ax.axis("off")
    handles = [plt.Rectangle((0, 0), 1, 1, color=colors[k % len(colors)], alpha=0.6)
               for k in range(len(sets))]  # fmt: skip
    fig.legend(handles, sets, loc="upper center", ncol=len(sets), fontsize=8)
    fig.tight_layout(rect=(0, 0, 1, 0.97))
    return _png(fig)


def plot_histograms(histograms: Mapping[str, Mapping]) -> str | None:
    """Acceleration and jerk magnitude histograms (recorded vs each set)."""
    if not histograms:
        return None
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.2))
    for ax, key in zip(axes, ("acceleration", "jerk"), strict=True):
        for name, h in histograms.items():
            if key not in h:
                continue
            edges = np.asarray(h[key]["edges"], float)
            p = np.asarray(h[key]["p"], float)
            centres = (edges[:-1] + np.minimum(edges[1:], edges[-2] * 1.02)) / 2
            ax.plot(centres, p, label=name)
        ax.set_xlabel(f"{key} magnitude (m/s^{2 if key == 'acceleration' else 3})")
        ax.set_ylabel("fraction")
        ax.set_yscale("log")
    axes[0].legend(fontsize=7)
    return _png(fig)


def plot_spectra(spectra: Mapping[str, Mapping]) -> str | None:
    """Velocity power spectra per set (recorded and each scored set), log scale: jitter is the
    excess power above the gait's few Hertz."""
    if not spectra:
        return None
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 3.4))
    for name, sp in spectra.items():
        ax.plot(sp["freqs"], sp["psd"], label=name, lw=2 if name.startswith("recorded") else 1)
    ax.set_yscale("log")
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("velocity PSD ((m/s)^2/Hz)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    return _png(fig)
