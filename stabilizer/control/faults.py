"""Fault injection for tests and experiments: a tracker wrapper that loses tags at random
(a fraction of frames) or in bursts, losing the base, the end-effector or both."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from stabilizer.interfaces import Frame, Observation, Tracker


class DroppingTracker:
    """Wraps a tracker: each frame is lost with probability `rate`; a loss lasts `burst`
    frames; a lost frame misses the base, the end-effector or both (equally likely)."""

    def __init__(self, tracker: Tracker, rate: float, burst: int = 1, seed: int = 0):
        if not 0 <= rate < 1 or burst < 1:
            raise ValueError(f"drop rate must be in [0, 1) and burst >= 1, got {rate}, {burst}")
        self.tracker, self.rate, self.burst = tracker, rate, burst
        self.rng = np.random.default_rng(seed)
        self._left = 0
        self._which = 0
        self.dropped = 0

    def observe(self, frame: Frame) -> Observation:
        obs = self.tracker.observe(frame)
        if self._left == 0 and self.rate > 0:
            # Burst start probability p with p b / (1 - p + p b) = rate: `rate` of frames lost.
            p = self.rate / (self.burst * (1 - self.rate) + self.rate)
            if self.rng.random() < p:
                self._left, self._which = self.burst, int(self.rng.integers(3))
        if self._left == 0:
            return obs
        self._left -= 1
        self.dropped += 1
        lose_base, lose_ee = self._which in (0, 2), self._which in (1, 2)
        return replace(obs, base_xy_m=None if lose_base else obs.base_xy_m,
                       ee_xy_m=None if lose_ee else obs.ee_xy_m)
