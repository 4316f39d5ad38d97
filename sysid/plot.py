"""Figure of a fit: data and model output (top), residuals (bottom), written to a PNG."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from clikit import save_png  # noqa: E402


def plot_fit(path, t, u, y, y_hat, title: str) -> None:
    """Write data, command, model output and residuals to ``path`` (PNG)."""
    fig, (ax1, ax2) = plt.subplots(2, 1, sharex=True, figsize=(8, 6), height_ratios=[3, 1])
    ax1.step(t, u, where="post", color="0.6", lw=1, label="command u")
    ax1.plot(t, y, ".", ms=3, label="measured y")
    ax1.plot(t, y_hat, "-", lw=1.5, label="model")
    ax1.set_ylabel("output")
    ax1.set_title(title)
    ax1.legend(loc="best")
    ax2.plot(t, np.asarray(y) - np.asarray(y_hat), ".", ms=3)
    ax2.axhline(0.0, color="0.5", lw=0.8)
    ax2.set_xlabel("time (s)")
    ax2.set_ylabel("residual")
    fig.tight_layout()
    save_png(fig, path, dpi=110)
    plt.close(fig)
