"""Recorded camera sessions in the experiment: tracked from their video (`--replay`) and
evaluated on their own (`--evaluate`: the session's Table-4 errors and a log for the plots).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from clikit import FailedCheck, progress_bar
from stabilizer.app.runs import METRIC_KEYS, setup_errors
from stabilizer.control.loop import LOG_COLUMNS
from stabilizer.control.metrics import table4
from stabilizer.interfaces import TrackedSession
from stabilizer.session.mcap_import import open_session
from stabilizer.session.tag_track import recorded_errors, track_session


def track(path: Path) -> tuple[TrackedSession, float]:
    """A recorded session (directory or MCAP) tracked from its frames, and its nominal camera
    rate (Hz)."""
    with setup_errors():
        session = open_session(path)
        bar = progress_bar(len(session.frame_t_s), "tracking", "frame")
        try:
            tracked = track_session(session, progress=bar.update)
        finally:
            bar.close()
    return tracked, float(session.meta.nominal_rate_hz)


@dataclass(frozen=True)
class Replay:
    """A recorded session to replay: its tracked tags, nominal camera rate (Hz) and name."""

    tracked: TrackedSession
    rate_hz: float
    name: str


def evaluate_session(path: Path, tracked: TrackedSession) -> tuple[dict, np.ndarray]:
    """--evaluate: the session's own Table-4 errors from its video, and the error series."""
    err = recorded_errors(tracked)
    m = table4(err)
    if not np.isfinite(m["mean_abs_dx_cm"]):
        raise FailedCheck(f"{path}: too few end-effector sightings to evaluate")
    lost = int(np.sum(~np.all(np.isfinite(tracked.base_xy_m), axis=1)
                      | ~np.all(np.isfinite(tracked.ee_xy_m), axis=1)))
    out = {"session": str(path), "frames": len(tracked.t_s),
           "duration_s": float(tracked.t_s[-1] - tracked.t_s[0]),
           **{k: m[k] for k in METRIC_KEYS}, "dropped_frames": lost, "samples": m["samples"]}
    return out, err


def evaluate_log(tracked: TrackedSession, err: np.ndarray) -> np.ndarray:
    """A LOG_COLUMNS array of a recorded session (for the plots): times, base, errors."""
    log = np.full((len(tracked.t_s), len(LOG_COLUMNS)), np.nan)
    for name, col in (("t", tracked.t_s), ("base_x", tracked.base_xy_m[:, 0]),
                      ("base_y", tracked.base_xy_m[:, 1]), ("err_dx", err[:, 0]),
                      ("err_dy", err[:, 1])):
        log[:, LOG_COLUMNS.index(name)] = col
    return log
