"""The calibration report figure: error before/after per pose, the parameter table (deviation
with its standard deviation) and the sensitivity bars per parameter group and axis."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from clikit import atomic_path  # noqa: E402


def plot_report(path, calfile, sensitivity: list[dict]) -> None:
    """Write the three-panel report PNG atomically."""
    r = calfile.report
    fig, axes = plt.subplots(3, 1, figsize=(11, 12))
    ax = axes[0]
    per = r.get("per_pose_mm", {})
    for key in ("nominal", "calibrated", "compensated"):
        if key in per:
            ax.plot(per[key], ".", ms=3, label=f"{key} (mean {np.mean(per[key]):.3f} mm)")
    ax.set_xlabel(f"pose ({r.get('scored_on', '')} set)")
    ax.set_ylabel("position error (mm)")
    ax.set_yscale("log")
    ax.legend()
    ax.set_title(f"{r.get('robot', '')} {r.get('model', '')}: error per pose")
    ax = axes[1]
    cal = calfile.cal
    scale = cal.chain.unit_scale()
    dev = (cal.params - cal.chain.nominal) / scale
    std = cal.std / scale
    x = np.arange(len(dev))
    fixed = np.array([n in cal.unidentifiable for n in cal.chain.names])
    ax.bar(x[~fixed], dev[~fixed], yerr=2 * std[~fixed], capsize=2, label="identified (2 std)")
    ax.bar(x[fixed], dev[fixed], color="lightgray", label="fixed (unidentifiable)")
    ax.set_xticks(x, cal.chain.names, rotation=90, fontsize=7)
    ax.set_ylabel("deviation from nominal (mm or mrad)")
    ax.set_yscale("symlog", linthresh=0.1)
    ax.legend()
    ax = axes[2]
    if sensitivity:
        groups = [s["group"] for s in sensitivity]
        impact = np.array([s["impact_mm"] for s in sensitivity])
        w = 0.27
        for i, axis in enumerate("xyz"):
            ax.bar(np.arange(len(groups)) + (i - 1) * w, impact[:, i], w, label=axis)
        ax.set_xticks(np.arange(len(groups)), groups)
        ax.set_ylabel("RMS impact of the identified errors (mm)")
        ax.legend()
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=90)
    plt.close(fig)
