"""Synthetic real-tracker-like recordings for tests and benchmarks: a Kinect-style skeleton
track of a hand, with irregular frame steps (15-40 ms), a share of dropped frames, long
pauses with no samples after which the hand rests elsewhere, and measurement noise, over the
paper's Table-3 AR(11) motion (predict.paper) at an absolute offset."""

from __future__ import annotations

import numpy as np

from predict.paper import PAPER_RATE_HZ, TABLE3, simulate_ar

KINECT_STEP_S = (0.015, 0.040)  # frame-to-frame interval, uniform
KINECT_DROP = 0.10  # share of frames dropped
KINECT_PAUSE_S = (20.0, 40.0)  # each pause: no frames at all
KINECT_NOISE_M = 0.0015  # skeleton joint jitter (std, m)
KINECT_OFFSET_M = (0.25, 1.10)  # the hand's position in the sensor frame (m)
KINECT_RELOCATE_M = 0.05  # after a pause the hand rests up to this far away (uniform, m)


def kinect_like(seed: int, active_s: float = 120.0, pauses: int = 2) -> tuple[np.ndarray,
                                                                                np.ndarray]:
    """(t_s, xy_m) of a Kinect-like hand track: active_s seconds of frames with `pauses` pauses
    at random times; returns the frames kept (dropped ones are absent, as a tracker logs)."""
    from scipy.interpolate import CubicSpline

    rng = np.random.default_rng(seed)
    steps = rng.uniform(*KINECT_STEP_S, int(active_s / KINECT_STEP_S[0]) + 1)
    t = np.cumsum(steps)
    t = t[t <= active_s]
    at = np.sort(rng.uniform(0.15 * active_s, 0.85 * active_s, pauses))
    lengths = rng.uniform(*KINECT_PAUSE_S, pauses)
    shift = np.zeros((len(t), 2))
    t_out = t.copy()
    for a, length in zip(at, lengths, strict=True):
        after = t > a
        t_out[after] += length
        shift[after] += rng.uniform(-KINECT_RELOCATE_M, KINECT_RELOCATE_M, 2)
    n_grid = int(t_out[-1] * PAPER_RATE_HZ) + 4
    grid = np.arange(n_grid) / PAPER_RATE_HZ
    motion = np.column_stack([simulate_ar(TABLE3[ax]["coefs"], TABLE3[ax]["sigma2"], n_grid,
                                          rng) for ax in ("x", "y")])
    xy = CubicSpline(grid, motion)(t_out) + shift + np.asarray(KINECT_OFFSET_M)
    xy += rng.normal(0.0, KINECT_NOISE_M, xy.shape)
    keep = rng.random(len(t_out)) >= KINECT_DROP
    return t_out[keep], xy[keep]
