"""Figures of a run or a comparison: the paper's Fig. 16 (end-effector error scatter with
Gaussian kernel density and 95 % confidence ellipses per configuration) and the base
motion, its prediction and the error over time."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Ellipse  # noqa: E402
from scipy.stats import chi2, gaussian_kde  # noqa: E402

from clikit import save_png  # noqa: E402
from stabilizer.control.loop import LOG_COLUMNS  # noqa: E402

CONFIDENCE = 0.95


def confidence_ellipse(points: np.ndarray, confidence: float = CONFIDENCE):
    """Centre, full axis lengths and angle (deg) of the Gaussian confidence ellipse of (n, 2)
    points: axes 2 sqrt(chi2_2(confidence) * eigenvalues of the covariance)."""
    centre = points.mean(axis=0)
    values, vectors = np.linalg.eigh(np.cov(points.T))
    scale = chi2.ppf(confidence, df=2)
    width, height = 2 * np.sqrt(scale * values[::-1])
    angle = np.degrees(np.arctan2(vectors[1, -1], vectors[0, -1]))
    return centre, width, height, angle


def _col(log: np.ndarray, name: str) -> np.ndarray:
    return log[:, LOG_COLUMNS.index(name)]


def _errors_cm(log: np.ndarray) -> np.ndarray:
    err = np.c_[_col(log, "err_dx"), _col(log, "err_dy")] * 100
    return err[np.all(np.isfinite(err), axis=1)]


def plot_runs(runs: dict[str, np.ndarray], path: Path, title: str = "") -> Path:
    """Write a PNG: Fig. 16 (a) all configurations with KDE, (b..) one scatter + ellipse
    each; then base motion / prediction / error over time for each configuration."""
    names = list(runs)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    fig = plt.figure(figsize=(4.2 * (len(names) + 1), 8.4), constrained_layout=True)
    grid = fig.add_gridspec(3, len(names) + 1)
    kde_ax = fig.add_subplot(grid[0:2, 0])
    everything = np.vstack([_errors_cm(runs[n]) for n in names])
    lim = np.nanpercentile(np.abs(everything), 99.5) * 1.1 if len(everything) else 1.0
    xs = np.linspace(-lim, lim, 80)
    gx, gy = np.meshgrid(xs, xs)
    for i, name in enumerate(names):
        err, colour = _errors_cm(runs[name]), colours[i % len(colours)]
        if len(err) < 3:
            continue
        kde_ax.scatter(err[:, 0], err[:, 1], s=2, alpha=0.25, color=colour, label=name)
        density = gaussian_kde(err.T)(np.vstack([gx.ravel(), gy.ravel()])).reshape(gx.shape)
        kde_ax.contour(gx, gy, density, levels=5, colors=colour, linewidths=0.8)
        ax = fig.add_subplot(grid[0:2, i + 1], sharex=kde_ax, sharey=kde_ax)
        ax.scatter(err[:, 0], err[:, 1], s=2, alpha=0.35, color=colour)
        centre, w, h, angle = confidence_ellipse(err)
        ax.add_patch(Ellipse(centre, w, h, angle=angle, fill=False, color="k", lw=1.2,
                             label=f"{CONFIDENCE:.0%} confidence"))
        ax.set_title(f"{name}: mean |dx| {np.abs(err[:, 0]).mean():.2f} cm, "
                     f"|dy| {np.abs(err[:, 1]).mean():.2f} cm", fontsize=9)
        ax.set_xlabel("dx (cm)")
        ax.legend(loc="upper right", fontsize=8)
        ax.set_aspect("equal")
        t = _col(runs[name], "t")
        ts = fig.add_subplot(grid[2, i + 1])
        base0 = runs[name][np.isfinite(_col(runs[name], "base_x"))][:1]
        b0 = (np.array([_col(base0, "base_x")[0], _col(base0, "base_y")[0]])
              if len(base0) else np.zeros(2))
        for j, axis, c in ((0, "x", "tab:blue"), (1, "y", "tab:orange")):
            ts.plot(t, (_col(runs[name], f"base_{axis}") - b0[j]) * 100, color=c,
                    lw=0.8, label=f"base {axis}")
            ts.plot(t, (_col(runs[name], f"pred_ext_{axis}") - b0[j]) * 100, color=c,
                    lw=0.8, ls=":", label=f"predicted {axis}")
            ts.plot(t, _col(runs[name], f"err_d{axis}") * 100, color=c, lw=0.8, alpha=0.5,
                    ls="--", label=f"error d{axis}")
        ts.set_xlabel("t (s)")
        ts.set_ylabel("cm")
        ts.legend(fontsize=6, ncol=3)
    kde_ax.set_xlim(-lim, lim)
    kde_ax.set_ylim(-lim, lim)
    kde_ax.set_aspect("equal")
    kde_ax.set_xlabel("dx (cm)")
    kde_ax.set_ylabel("dy (cm)")
    kde_ax.set_title("end-effector error, scatter + Gaussian KDE", fontsize=9)
    kde_ax.legend(fontsize=8, markerscale=4)
    if title:
        fig.suptitle(title)
    path = Path(path)
    save_png(fig, path, dpi=110)
    plt.close(fig)
    return path
