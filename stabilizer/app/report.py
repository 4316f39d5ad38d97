"""The `stabilize` report as text: the Table-4 style table of the runs, the comparison
against none and the oracle, the bus round trip, and the --evaluate summary."""

from __future__ import annotations

from pathlib import Path

from stabilizer.app.backend_options import BackendOptions
from stabilizer.app.compare import chosen_run, run_label


def source_text(options: BackendOptions, replay: Path | None = None,
                replay_frames: int = 0) -> str:
    """Where the runs' disturbance and arm come from, for the header."""
    if replay is not None:
        return (f"replay of {replay} ({replay_frames} frames tracked), simulated arm, "
                f"{options.camera} camera")
    if options.kind == "dynamixel":
        return (f"Dynamixel bus {options.port} at {options.baud} baud, camera "
                f"{options.camera_device}")
    return (f"simulator, {options.motion} disturbance, {options.camera} camera, "
            f"seed {options.seed}")


def fitted_text(predictor_file: Path | None, n_training: int, fit_on: Path | str | None,
                fitted: bool) -> str:
    """Where the predictor came from, for the header."""
    if predictor_file is not None:
        return f"predictor read from {predictor_file}"
    if not fitted:
        return "no predictor to fit"
    return f"predictor fitted on {n_training} samples" + (f" of {fit_on}" if fit_on else "")


def gate_text(run: dict) -> str:
    """How the run's predictor was gated, for the header ('' for none and the oracle)."""
    pred = run.get("prediction")
    if pred is None:
        return ""
    if pred["gate"] is None:
        return ", no online gate" + (", paper's mean convention" if pred["demean"] is False
                                     else "")
    return f", online gate ({pred['gate']['mode']}, tau {pred['gate']['tau_s']:g} s)"


def table(runs: list[dict], header: str) -> str:
    """Human Table-4 style text."""
    lines = [header, "",
             f"{'configuration':<24}{'|dx| mean':>10}{'std':>8}{'|dy| mean':>11}{'std':>8}"
             f"{'frames':>8}{'lost':>6}{'clamped':>9}{'ext sat':>8}{'x RT':>7}",
             f"{'':<24}{'(cm)':>10}{'(cm)':>8}{'(cm)':>11}{'(cm)':>8}"]
    for r in runs:
        lines.append(f"{run_label(r):<24}{r['mean_abs_dx_cm']:>10.3f}{r['std_abs_dx_cm']:>8.3f}"
                     f"{r['mean_abs_dy_cm']:>11.3f}{r['std_abs_dy_cm']:>8.3f}{r['frames']:>8d}"
                     f"{r['dropped_frames']:>6d}{r['clamped_setpoints']:>9d}"
                     f"{r['extension_saturated']:>8d}{r['realtime_factor']:>7.1f}")
    return "\n".join(lines)


def comparison_text(runs: list[dict], c: dict) -> str:
    """The reductions against none (and the oracle's, and the gap closed) in one or two lines."""
    chosen = chosen_run(runs)
    lines = ["", f"reduction vs none ({run_label(chosen)}): x {c['reduction_x_pct']:.1f} %, "
                 f"y {c['reduction_y_pct']:.1f} %   (paper Table 4, AR k=2: "
                 f"{c['paper_reduction_x_pct']} % / {c['paper_reduction_y_pct']} %)"]
    if "gap_closed_x_pct" in c:
        lines.append(f"oracle (true future base, same controller) reduction: "
                     f"x {c['oracle_reduction_x_pct']:.1f} %, "
                     f"y {c['oracle_reduction_y_pct']:.1f} %;  none-to-oracle gap closed: "
                     f"x {c['gap_closed_x_pct']:.0f} %, y {c['gap_closed_y_pct']:.0f} %")
    return "\n".join(lines)


def bus_text(b: dict) -> str:
    """The Dynamixel bus round trip per tick."""
    return (f"bus round trip per tick: median {b.get('median_ms', 0):.2f} ms, "
            f"p95 {b.get('p95_ms', 0):.2f} ms, max {b.get('max_ms', 0):.2f} ms, "
            f"{b.get('retries', 0)} retries")


def evaluate_text(path: Path, out: dict) -> str:
    """--evaluate: the session's own errors."""
    return (f"stabilize --evaluate {path}: {out['frames']} frames, "
            f"{out['duration_s']:.1f} s, {out['dropped_frames']} with a tag missing\n"
            f"mean |dx| {out['mean_abs_dx_cm']:.3f} cm (std {out['std_abs_dx_cm']:.3f}), "
            f"mean |dy| {out['mean_abs_dy_cm']:.3f} cm (std {out['std_abs_dy_cm']:.3f})")
