"""The paper's figures: Fig. 13 (ACF and PACF with two-standard-error bounds, per coordinate)
and Fig. 14 (k-step prediction against ground truth, with last-value hold). matplotlib Agg."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from clikit import save_png  # noqa: E402


def plot_acf_pacf(stats: dict[str, dict], path: Path) -> None:
    """Fig. 13: ACF (Bartlett band) and PACF (+-2/sqrt(N)) for x and y."""
    fig, axes = plt.subplots(2, 2, figsize=(10, 6), sharex=True)
    for row, ax_name in enumerate(("x", "y")):
        s = stats[ax_name]
        lags = np.asarray(s["lags"])
        for col, key in enumerate(("acf", "pacf")):
            a = axes[row, col]
            a.vlines(lags, 0, s[key], color="C0")
            a.plot(lags, s[key], "o", color="C0", ms=3)
            bound = np.asarray(s["acf_bound"] if key == "acf" else
                               np.full(len(lags), s["pacf_bound"]))
            a.fill_between(lags[1:], -bound[1:], bound[1:], color="C1", alpha=0.25,
                           label="2 SE")
            a.axhline(0, color="k", lw=0.5)
            a.set_title(f"{key.upper()} of {ax_name}")
            a.set_ylim(-1.05, 1.05)
            if row == 1:
                a.set_xlabel("lag (frames)")
    axes[0, 0].legend(loc="upper right")
    fig.tight_layout()
    save_png(fig, path, dpi=120)
    plt.close(fig)


def plot_prediction(t_s: np.ndarray, truth_m: np.ndarray, pred_m: np.ndarray,
                    hold_m: np.ndarray, k: int, method: str, path: Path) -> None:
    """Fig. 14: k-step predictions (placed at their target times) against truth, in cm."""
    fig, axes = plt.subplots(2, 1, figsize=(10, 6), sharex=True)
    for i, name in enumerate(("x", "y")):
        a = axes[i]
        a.plot(t_s, truth_m[:, i] * 100, "k-", lw=1.2, label="measured")
        a.plot(t_s, pred_m[:, i] * 100, "C0-", lw=1, label=f"{method}, {k}-step")
        a.plot(t_s, hold_m[:, i] * 100, "C1:", lw=1, label="hold")
        a.set_ylabel(f"{name} (cm)")
    axes[0].legend(loc="upper right")
    axes[1].set_xlabel("time (s)")
    fig.tight_layout()
    save_png(fig, path, dpi=120)
    plt.close(fig)
