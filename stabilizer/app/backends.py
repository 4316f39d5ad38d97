"""Where the loop runs: a small factory from options (stabilizer.app.backend_options) to a
backend (camera frames, tracker, actuators, and for the simulator the true base motion for
the oracle).

Three backends: the embedded simulator (`sim`), a recorded session (replay) and real
servos with a live camera (`dynamixel`, wired in `stabilizer.app.hardware`).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from predict.paper import N_TRAIN
from stabilizer.app.backend_options import FOV_HALF_M, BackendOptions
from stabilizer.arm.joint_maps import PROFILE_VELOCITY_LIMITS
from stabilizer.interfaces import Actuators, Frame, Observation, Tracker
from stabilizer.session.meta import SessionMeta
from stabilizer.session.writer import SessionWriter, record_frames
from stabilizer.vision.tracker import AprilTagTracker, HomographyPlane

TRAINING_SEED_OFFSET = 100_003
"""The training realisation of a seeded disturbance uses seed + this: never the scored one."""


class BackendError(ValueError):
    """A backend cannot be built from the options (bad motion source, unknown backend)."""


class PassThroughTracker:
    """The ideal camera measures plane positions itself; frames carry the observation."""

    def observe(self, frame: Frame) -> Observation:
        return frame.observation if frame.observation is not None else \
            Observation(frame.t_s, None, None)


class _GoalTap:
    """Actuators that remember the last goal sent (for motors.csv)."""

    def __init__(self, arm: Actuators):
        self.arm, self.last_goal = arm, None

    def send(self, goal) -> None:
        self.last_goal = goal
        self.arm.send(goal)

    def read(self):
        return self.arm.read()

    def close(self) -> None:
        self.arm.close()


@dataclass
class Backend:
    """A runnable backend: frames (iterating advances the world), tracker, actuators."""

    frames: Callable[[], Iterator[Frame]]
    tracker: Tracker
    arm: Actuators
    frame_period_s: float
    n_frames: int
    base_true_m: Callable[[float], np.ndarray] | None
    metadata: SessionMeta | None
    ee_true_m: Callable[[], np.ndarray] | None = None
    ee_target_xy_m: tuple[float, float] | None = None
    """Hold the end-effector here (m); None: the nominal start pose from the first base."""
    ee_true_at: Callable[[np.ndarray], np.ndarray] | None = None
    """Simulator: the true end-effector (N,2, m) at past times (s)."""
    base_tag_true_m: Callable[[float], np.ndarray] | None = None
    """Simulator: where the camera shows the base tag at any time (s), without noise: the
    base the loop measures, so the oracle's (base_true_m is the pivot; they differ on an
    as-built arm by its tag offset and the lens distortion)."""

    def recording(self, frames: Iterator[Frame], target: Path, force: bool) -> Iterator[Frame]:
        """Pass frames through while writing them (and truth, motors) as a session; the
        goals the loop sends are tapped from `arm`."""
        if self.metadata is None:
            raise BackendError("this backend cannot record sessions")
        self.arm = tap = _GoalTap(self.arm)
        return self._record(frames, SessionWriter(target, self.metadata, force=force), tap)

    def _record(self, frames, writer: SessionWriter, tap: _GoalTap) -> Iterator[Frame]:
        def motors_after(frame: Frame):
            state, goal = self.arm.read(), tap.last_goal
            return None if goal is None else (goal.pan_rad, state.pan_rad, goal.ext_motor_rad,
                                              state.ext_motor_rad)

        truth_at = None
        if self.base_true_m is not None and self.ee_true_m is not None:
            def truth_at(t_s: float):
                return self.base_true_m(t_s), self.ee_true_m()
        with writer:
            yield from record_frames(frames, writer, truth_at, motors_after)


def _sim_backend(options: BackendOptions) -> Backend:
    """The embedded simulator (sim.backend)."""
    from predict.motion import MotionError, motion_from_spec, series_motion
    from sim.as_built import as_built
    from sim.backend import SimConfig, make_sim

    try:
        if options.motion_xy_m is not None:
            motion = series_motion(options.motion_t_s, options.motion_xy_m, source="replay")
        else:
            motion = motion_from_spec(options.motion, options.duration_s, options.seed)
    except (MotionError, OSError) as exc:
        raise BackendError(str(exc)) from None
    sim = make_sim(SimConfig(motion=motion, camera=options.camera, seed=options.seed,
                             duration_s=options.duration_s,
                             profile_velocity=PROFILE_VELOCITY_LIMITS,
                             camera_rate_hz=options.camera_rate_hz,
                             as_built=None if options.as_built is None
                             else as_built(options.as_built)))
    meta = sim.session_metadata()
    meta = meta if isinstance(meta, SessionMeta) else SessionMeta.from_dict(meta)
    if options.camera == "ideal":
        tracker: Tracker = PassThroughTracker()
    else:
        tracker = AprilTagTracker(HomographyPlane(meta.homography()), meta.base_tag_id,
                                  meta.ee_tag_id, family=meta.tag_family)
    period = 1.0 / meta.nominal_rate_hz
    return Backend(frames=sim.camera.frames, tracker=tracker, arm=sim.arm,
                   frame_period_s=period, n_frames=int(options.duration_s / period),
                   base_true_m=sim.base_true_m, metadata=meta,
                   ee_true_m=getattr(sim, "ee_true_m", None),
                   ee_true_at=lambda t_s: sim.truth.at(t_s)[1],
                   base_tag_true_m=sim.base_tag_true_m)


def _dynamixel_backend(options: BackendOptions) -> Backend:
    """Real servos (dynamixel-sdk) and a camera (stabilizer.app.hardware)."""
    from stabilizer.app.hardware import HardwareConfigError, dynamixel_parts

    try:
        p = dynamixel_parts(options)
    except HardwareConfigError as exc:
        raise BackendError(str(exc)) from None
    return Backend(frames=p.frames, tracker=p.tracker or PassThroughTracker(), arm=p.arm,
                   frame_period_s=p.frame_period_s, n_frames=p.n_frames, base_true_m=None,
                   metadata=p.metadata, ee_target_xy_m=p.ee_target_xy_m)


def make_backend(options: BackendOptions) -> Backend:
    """The backend named by options.kind: `sim` or `dynamixel`."""
    if options.kind == "sim":
        return _sim_backend(options)
    if options.kind == "dynamixel":
        return _dynamixel_backend(options)
    raise BackendError(f"unknown backend {options.kind!r} (available: sim, dynamixel)")


def training_series(options: BackendOptions, fit_s: float | None):
    """The predictor's training data, its rate, the run's options and the time from which
    the run is scored: a separate seeded realisation of a synthetic disturbance
    (paper-size, N_TRAIN samples; scored throughout), or the first fit_s seconds of a
    recorded one (see recorded_split); sampled at the camera rate options.camera_rate_hz."""
    from predict.motion import MOTION_ALIASES, MotionError, motion_from_spec

    rate = options.camera_rate_hz
    try:
        if MOTION_ALIASES.get(options.motion, options.motion) == "ar":
            n = N_TRAIN
            motion = motion_from_spec("ar", n / rate, options.seed + TRAINING_SEED_OFFSET)
            t = np.arange(n) / rate
            return np.array([motion.position(ti) for ti in t]), rate, options, 0.0
        full = motion_from_spec(options.motion, options.duration_s, options.seed)
    except (MotionError, OSError) as exc:
        raise BackendError(str(exc)) from None
    t = np.arange(0, full.end_s, 1 / rate)
    xy = np.array([full.position(ti) for ti in t])
    return recorded_split(options, t, xy, fit_s, options.motion)


def recorded_split(options: BackendOptions, t_s: np.ndarray, xy_m: np.ndarray,
                   fit_s: float | None, name: str):
    """A recorded disturbance (scaled by options.scale), sampled at options.camera_rate_hz:
    the predictor is fitted on its first fit_s seconds (default: a third, at most 30 s); the
    loop runs from the recording's start (the wearer at rest) for fit_s + duration seconds
    and is scored after fit_s."""
    t = np.asarray(t_s, float) - t_s[0]
    xy = np.asarray(xy_m, float) - xy_m[0]
    xy = xy * motion_scale(xy, options.scale)
    rate = float(options.camera_rate_hz)
    if fit_s is None:
        fit_s = min(30.0, t[-1] / 3)
    n_fit = int(round(fit_s * rate))
    if (fit_s > 0 and n_fit < 40) or t[-1] - fit_s < 1.0:
        raise BackendError(f"{name}: {t[-1]:.1f} s is too short to fit on {fit_s:g} s "
                           f"(at least 40 frames) and score at least 1 s after it")
    duration = min(options.duration_s + fit_s, float(t[-1]) - 1e-6)
    run = replace(options, motion_t_s=t, motion_xy_m=xy, duration_s=duration)
    return xy[:n_fit], rate, run, float(fit_s)


def motion_scale(deviation_xy_m: np.ndarray, scale: float | str) -> float:
    """A number, or "fov": the factor that fits the largest deviation into +/- FOV_HALF_M."""
    if scale == "fov":
        return float(min(1.0, FOV_HALF_M / np.nanmax(np.abs(deviation_xy_m))))
    return float(scale)
