"""Streaming helpers shared by the predictors: dropped-frame detection from timestamps and
validity of one camera sample. Plain-Python scalar math: on 2-12 element state it is faster
than numpy (benchmarks/predict_bench.py measures the per-tick cost)."""

from __future__ import annotations

import math

MAX_COAST_S = 2.0  # beyond this a gap is not coasted further; the model state is held


def sample_xy(xy) -> tuple[float, float] | None:
    """(x, y) floats, or None for a dropped frame (None or any NaN coordinate)."""
    if xy is None:
        return None
    x, y = float(xy[0]), float(xy[1])
    if math.isnan(x) or math.isnan(y):
        return None
    return x, y


def frames_skipped(t_last_s: float | None, t_s: float, rate_hz: float) -> int:
    """Frames missing between two updates, from their timestamps (0 for consecutive frames)."""
    if t_last_s is None or not rate_hz or not math.isfinite(t_s):
        return 0
    n = int(round((t_s - t_last_s) * rate_hz)) - 1
    return max(0, min(n, int(MAX_COAST_S * rate_hz)))


def dot(w: tuple[float, ...], h: list[float]) -> float:
    """w . h for short sequences (pure Python; h newest first, may be longer than w)."""
    s = 0.0
    for a, b in zip(w, h, strict=False):
        s += a * b
    return s


def pause_frames(rate_hz: float) -> int:
    """A run of missing frames this long is a pause, not a dropout: the series splits into
    segments there (fitted together, never interpolated or coasted across; the level is
    re-estimated after it)."""
    return max(1, int(MAX_COAST_S * rate_hz))


class Level:
    """The level the AR deviations are taken from, streamed: the running mean of the
    measurements since reset (exponential once more than `window` samples are in, the
    length the training means were taken over), or with demean=False the paper's anchor,
    the first measurement."""

    def __init__(self, demean: bool, window: int) -> None:
        self.demean = demean
        self.window = max(1, int(window))
        self.reset()

    def reset(self) -> None:
        self.value: tuple[float, float] | None = None
        self._n = 0

    def update(self, s: tuple[float, float]) -> None:
        if self.value is None:
            self.value, self._n = s, 1
        elif self.demean:
            self._n = min(self._n + 1, self.window)
            # L_n = L_{n-1} + (s - L_{n-1}) / n, n capped at window (then exponential)
            a = 1.0 / self._n
            self.value = (self.value[0] + a * (s[0] - self.value[0]),
                          self.value[1] + a * (s[1] - self.value[1]))


class Coasting:
    """The update() prologue of the history-based predictors (AR family, RLS): coast over
    dropped frames and track the level (`Level`) the deviations are taken from; after a pause
    (`pause_frames`) the level starts afresh. Subclasses define _coast() (one frame on the
    model) and keep rate_hz, _t_last, _gap and _level."""

    rate_hz: float
    _t_last: float | None
    _gap: int
    _level: Level

    def _coast(self) -> None:
        raise NotImplementedError

    def _measured(self, t_s: float, xy_m) -> tuple[float, float] | None:
        """The frame's (x, y) in metres after coasting the frames missed since the last update;
        None (and one more frame coasted) when this frame is itself dropped."""
        s = sample_xy(xy_m)
        for _ in range(frames_skipped(self._t_last, t_s, self.rate_hz)):
            self._coast()
        self._t_last = t_s
        if s is None:
            self._coast()
            return None
        if self._gap >= pause_frames(self.rate_hz):
            self._level.reset()
        self._level.update(s)
        return s
