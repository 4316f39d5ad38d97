"""The wearer's motion: base deviation (x, y) in plane metres as a smooth function of time.

Sources: the paper's AR(11) models (Table 3, seeded; the default), a recorded trajectory
(motion CSV `t,x,y` or a `.trc` marker file, read by `predict.io`), a sum of sines, or any
time series given as arrays (replay of a recorded session). Samples are interpolated by a
C2 cubic spline so the kinematic base can be driven by a continuous velocity at the
physics step (docs/reference.md §8: drive by velocity, never teleport).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from predict.paper import PAPER_RATE_HZ, TABLE3, simulate_ar


class MotionError(ValueError):
    """A motion source cannot be built (bad spec, unreadable or too short recording)."""


@dataclass
class Trajectory:
    """Base deviation from its start, as a C2 spline of samples; held constant outside."""

    t_s: np.ndarray
    xy_m: np.ndarray
    source: str

    def __post_init__(self):
        t = np.asarray(self.t_s, dtype=float)
        xy = np.asarray(self.xy_m, dtype=float)
        if t.ndim != 1 or xy.shape != (len(t), 2) or len(t) < 4:
            raise MotionError(f"{self.source}: need at least 4 samples of t and (x, y)")
        if not np.all(np.diff(t) > 0):
            raise MotionError(f"{self.source}: times must strictly increase")
        self.t_s, self.xy_m = t, xy
        # scipy.interpolate imports scipy.optimize: only when a motion is built, not for --help
        from scipy.interpolate import CubicSpline

        self._spline = CubicSpline(t, xy, axis=0, bc_type="natural")

    @property
    def end_s(self) -> float:
        return float(self.t_s[-1])

    def position(self, t_s) -> np.ndarray:
        """Deviation (m) at time(s) t_s (spline; clamped to the sampled interval)."""
        return self._spline(np.clip(t_s, self.t_s[0], self.t_s[-1]))

    def acceleration(self, t_s) -> np.ndarray:
        """Second derivative of the spline (m/s^2); zero outside the sampled interval."""
        t = np.asarray(t_s, dtype=float)
        inside = ((t >= self.t_s[0]) & (t <= self.t_s[-1]))[..., None]
        return np.where(inside, self._spline(t, 2), 0.0)


def ar_motion(duration_s: float, seed: int, scale: float = 1.0) -> Trajectory:
    """The paper's AR(11) motion (Table 3) at its 26 Hz sampling rate, x and y independent,
    from rest at t = 0 (a camera at another rate samples the spline between the samples)."""
    rng_x, rng_y = (np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(2))
    n = int(np.ceil(duration_s * PAPER_RATE_HZ)) + 2
    t = np.arange(n) / PAPER_RATE_HZ
    # the paper's series include the rest sample x_0 = 0; drop it (the ramp below starts at rest)
    xy = np.column_stack([simulate_ar(TABLE3[ax]["coefs"], TABLE3[ax]["sigma2"], n + 1, rng)[1:]
                          for ax, rng in (("x", rng_x), ("y", rng_y))])
    # the series starts at rest: the first innovation is a step, smooth it in over 0.5 s
    ramp = np.clip(t / 0.5, 0, 1)[:, None] ** 2
    return Trajectory(t, scale * xy * ramp, f"ar11(seed={seed})")


def sines_motion(duration_s: float, amplitudes_m=((0.05, 0.03),), freqs_hz=(0.4,),
                 phases_rad=((0.0, 1.5708),), rate_hz: float = 100.0) -> Trajectory:
    """Sum of sines per axis: sum_i A_i sin(2 pi f_i t + phi_i) - its value at t = 0."""
    t = np.arange(int(np.ceil(duration_s * rate_hz)) + 2) / rate_hz
    amp, ph = np.asarray(amplitudes_m, float), np.asarray(phases_rad, float)
    xy = sum(amp[i] * np.sin(2 * np.pi * f * t[:, None] + ph[i]) for i, f in enumerate(freqs_hz))
    return Trajectory(t, xy - xy[0], "sines")


def still_motion(duration_s: float) -> Trajectory:
    """No motion: the base stays at its start (step tests)."""
    t = np.linspace(0.0, max(duration_s, 1.0), 4)
    return Trajectory(t, np.zeros((4, 2)), "still")


def series_motion(t_s, xy_m, source: str = "series") -> Trajectory:
    """A recorded base trajectory (absolute or deviation) as deviation from its first sample;
    missing samples (NaN) are bridged linearly, time re-based to start at 0."""
    t = np.asarray(t_s, dtype=float)
    xy = np.array(xy_m, dtype=float)
    for j in range(2):
        good = np.isfinite(xy[:, j])
        if good.sum() < 4:
            raise MotionError(f"{source}: fewer than 4 valid samples")
        xy[:, j] = np.interp(t, t[good], xy[good, j])
    return Trajectory(t - t[0], xy - xy[0], source)


def recorded_motion(path, marker: str | None = None) -> Trajectory:
    """A motion CSV, .trc marker file or session directory, read with predict.io."""
    from clikit import BadInput
    from predict.io import read_motion

    try:
        m = read_motion(path, marker)
    except BadInput as exc:
        raise MotionError(str(exc)) from None
    return series_motion(m.t_s, m.xy_m, m.source)


MOTION_ALIASES = {"ar11": "ar"}
"""Other names of the motion specs (`ar11`: the paper's Table-3 AR(11) models)."""


def motion_from_spec(spec: str, duration_s: float, seed: int) -> Trajectory:
    """CLI spec: `ar` or `ar11` (default), `sines`, `none`, `FILE.csv`, `FILE.trc:MARKER` or a
    session dir."""
    spec = MOTION_ALIASES.get(spec, spec)
    if spec == "ar":
        return ar_motion(duration_s + 1.0, seed)
    if spec == "sines":
        return sines_motion(duration_s + 1.0)
    if spec == "none":
        return still_motion(duration_s + 1.0)
    path, _, marker = spec.partition(".trc:")
    if marker:
        return recorded_motion(path + ".trc", marker)
    if spec.lower().endswith(".trc"):  # the marker is part of the spec: there is no --marker
        raise MotionError(f"{spec}: a .trc motion names its marker: {spec}:MARKER")
    return recorded_motion(spec)
