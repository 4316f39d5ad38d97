"""The `--compare` experiment: the user's configuration with no prediction and the oracle
around it, run on one setup (same seed: the identical disturbance), each run's short label,
and the reductions against none with the share of the none-to-oracle gap closed.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from clikit import FailedCheck
from stabilizer.app.runs import METRIC_KEYS, NONE_SPEC, RunSpec, Setup, run_spec
from stabilizer.control.loop import Horizon
from stabilizer.control.metrics import PAPER_TABLE4, gap_closed_pct, reduction_pct


def run_specs(predict: str, horizon: Horizon | None, preview: bool, mpc: bool,
              compare: bool, feedforward: bool = False) -> tuple[RunSpec, list[RunSpec]]:
    """(the user's configuration, every configuration to run): with compare, none and the
    oracle around it (each once; the error models only in the user's)."""
    user = NONE_SPEC if predict == "none" and not feedforward else \
        RunSpec(predict, horizon, preview, mpc, feedforward)
    if not compare:
        return user, [user]
    specs = [NONE_SPEC, user, RunSpec("oracle", horizon, preview, mpc)]
    return user, [s for i, s in enumerate(specs) if s not in specs[:i]]


def run_all(user: RunSpec, specs: list[RunSpec], setup: Setup, record: Path | None = None,
            force: bool = False) -> list[dict]:
    """Every spec on the same setup (the user's recorded to `record`); runs whose metrics are
    not finite fail the check."""
    runs = []
    for spec in specs:
        runs.append(run_spec(spec, setup, record if spec == user else None, force))
        runs[-1]["chosen"] = spec == user
    for r in runs:
        if not all(np.isfinite(r[k]) for k in METRIC_KEYS):
            raise FailedCheck(f"{run_label(r)}: the end-effector was never measured; no metrics")
    return runs


def run_label(run: dict) -> str:
    """Short name of a run's configuration: `ar k=2 preview`, `ar mpc`, `none`."""
    ff = " +error-model" if run.get("error_model") else ""
    if run.get("mpc"):
        return run["predict"] + " mpc" + ff
    h = run["horizon"]
    h = f"{h[0]},{h[1]}" if isinstance(h, list) else str(h)
    name = run["predict"] + ("" if run["predict"] == "none" else f" k={h}")
    return name + (" preview" if run.get("preview") else "") + ff


def chosen_run(runs: list[dict]) -> dict:
    """The user's configuration among the runs (--compare adds none and oracle)."""
    return next(r for r in runs if r["chosen"])


def comparison(runs: list[dict]) -> dict:
    """Reductions of the chosen configuration against none, and the gap closed to oracle."""
    by: dict[str, dict] = {}
    for r in runs:  # the first run of a name: none before `none --error-model`
        by.setdefault(r["predict"], r)
    none, chosen = by["none"], chosen_run(runs)
    out = {f"reduction_{a}_pct": reduction_pct(none[f"mean_abs_d{a}_cm"],
                                               chosen[f"mean_abs_d{a}_cm"]) for a in "xy"}
    if "oracle" in by:
        o = by["oracle"]
        for a in "xy":
            out[f"oracle_reduction_{a}_pct"] = reduction_pct(none[f"mean_abs_d{a}_cm"],
                                                             o[f"mean_abs_d{a}_cm"])
        for a in "xy":
            out[f"gap_closed_{a}_pct"] = gap_closed_pct(
                none[f"mean_abs_d{a}_cm"], chosen[f"mean_abs_d{a}_cm"], o[f"mean_abs_d{a}_cm"])
    out["paper_reduction_x_pct"] = PAPER_TABLE4["reduction_x_pct"]
    out["paper_reduction_y_pct"] = PAPER_TABLE4["reduction_y_pct"]
    return out
