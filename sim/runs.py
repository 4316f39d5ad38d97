"""Scripted simulator runs the CLI and the benchmarks share: a joint step test (encoder or
camera sensor), a recorded camera session and a recorded arm-calibration pose sweep. Pure
orchestration over `SimBackend`."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sim.backend import SimBackend, SimConfig, make_sim
from stabilizer.arm.joint_maps import EXT_MAP, PAN_MAP
from stabilizer.arm.kinematics import (
    EXT_MOTOR_RANGE_RAD,
    START_EXT_MOTOR_RAD,
    START_PAN_RAD,
    ik_planar,
    reach_to_motor,
    wrap_angle,
)
from stabilizer.arm.pose_sweep import SweepDriver
from stabilizer.interfaces import JointGoal
from stabilizer.session.writer import SessionWriter, record_frames
from stabilizer.vision.tracker import DetectorSettings

STEP_TIME_S = 0.5
"""Step tests command the step at 0.5 s (camera sensor: at the first frame delivery after it),
on a bus tick, as a step script writing in its bus cycle would: the bus adds only its 1 ms
transfer latency. A closed loop pays a further 0-20 ms waiting for the next tick."""

JOINTS = ("pan", "extension")

STEP_TRACKER_SETTINGS = DetectorSettings(quad_decimate=2.0, quad_sigma_px=0.0,
                                         decode_sharpening=0.0, max_hamming_bits=2)
"""The tracker settings of the rendered-camera step tests: the detector pupil-apriltags builds
by default (its binding truncates decode_sharpening 0.25 to 0; it accepts up to 2 corrected
bits), not the stabilizer tracker's own defaults."""


@dataclass
class StepRun:
    """A step response: times (s), goal u and measured y, both relative to the start pose."""

    t_s: np.ndarray
    u: np.ndarray
    y: np.ndarray
    joint: str
    sensor: str
    amplitude: float
    y_shaft: np.ndarray | None = None
    """Encoder probe runs only: the unquantised shaft angle (a simulator-only probe)."""


def step_start(joint: str, amplitude: float) -> tuple[float, float]:
    """Start pose of a step test: pan at the start pose; an extension step is centred in the
    DoF-3 travel so that it stays inside the rack's range."""
    if joint == "pan":
        return START_PAN_RAD, START_EXT_MOTOR_RAD
    lo, hi = EXT_MOTOR_RANGE_RAD
    start = START_EXT_MOTOR_RAD - amplitude / 2
    if not (lo <= start <= hi and lo <= start + amplitude <= hi):
        raise ValueError(f"extension step of {amplitude} rad does not fit the DoF-3 travel "
                         f"({hi - lo:.3f} rad)")
    return START_PAN_RAD, start


def run_step(joint: str, amplitude: float, sensor: str, duration_s: float, seed: int,
             rate_hz: float | None = None, camera: str = "ideal",
             profile_velocity: tuple[int, int] = (0, 0)) -> StepRun:
    """Step one joint by `amplitude` (rad of the joint's motor) at STEP_TIME_S and log it:
    encoder: present position from the bus samples (50 Hz), or probed at rate_hz;
    camera: joint value through IK from each frame's tag positions, stamped at delivery."""
    if joint not in JOINTS:
        raise ValueError(f"joint must be one of {JOINTS}, got {joint!r}")
    if duration_s <= STEP_TIME_S + 0.5:
        raise ValueError(f"duration must exceed {STEP_TIME_S + 0.5} s, got {duration_s}")
    pan0, ext0 = step_start(joint, amplitude)
    cfg = SimConfig(motion="none", seed=seed, camera=camera, duration_s=duration_s,
                    blur=False, start_pan_rad=pan0, start_ext_motor_rad=ext0,
                    profile_velocity=profile_velocity)
    t_step = STEP_TIME_S
    if sensor == "camera":
        t_step = cfg.bus_phase_s = _camera_step_time(cfg)
    sim = make_sim(cfg)
    goal = (JointGoal(pan0 + amplitude, ext0) if joint == "pan"
            else JointGoal(pan0, ext0 + amplitude))
    step = _StepGoal(sim, goal, t_step, amplitude)
    if sensor == "encoder":
        t, y, shaft = _encoder_response(sim, step, joint, (pan0, ext0), duration_s, rate_hz)
        return StepRun(t, step.u(t), y, joint, sensor, amplitude, shaft)
    if sensor != "camera":
        raise ValueError(f"sensor must be encoder or camera, got {sensor!r}")
    t, y = _camera_response(sim, step, joint, (pan0, ext0), camera)
    return StepRun(t, step.u(t), y, joint, sensor, amplitude)


def _camera_step_time(cfg: SimConfig) -> float:
    """When a camera-driven step script sends its goal: in the bus cycle that follows the
    first frame delivered after STEP_TIME_S, so that u steps exactly at a logged sample."""
    cam = make_sim(cfg).camera
    # first k with delivery t_k = phase + k T + latency >= STEP_TIME_S
    k = math.ceil((STEP_TIME_S - cfg.camera_latency_s - cam.phase_s) / cam.period_s)
    t_step = cam.phase_s + k * cam.period_s + cfg.camera_latency_s
    # rounded up to a physics step, where a bus tick can fall
    return math.ceil(t_step / cfg.physics_dt_s - 1e-9) * cfg.physics_dt_s


@dataclass
class _StepGoal:
    """The step's goal, sent at the first instant at or after t_step_s; u(t) records it."""

    sim: SimBackend
    goal: JointGoal
    t_step_s: float
    amplitude: float
    sent: bool = False

    def send_due(self, t_s: float) -> None:
        if not self.sent and t_s >= self.t_step_s - 1e-9:
            self.sim.arm.send(self.goal)
            self.sent = True

    def u(self, t: np.ndarray) -> np.ndarray:
        return np.where(t >= self.t_step_s - 1e-9, self.amplitude, 0.0)


def _encoder_response(sim: SimBackend, step: _StepGoal, joint: str, start: tuple[float, float],
                      duration_s: float, rate_hz: float | None):
    """(t, y, shaft) of the stepped joint from its encoder, relative to the start pose: the
    50 Hz bus samples (shaft None), or probed at rate_hz with the unquantised shaft too."""
    pan0, ext0 = start
    sim.advance_to(STEP_TIME_S)
    step.send_due(sim.t_s)
    if rate_hz is None:
        sim.advance_to(duration_s)
        log = sim.bus_log[1:]
        t = np.array([s.t_s for s in log])
        y = np.array([s.present_pan - pan0 if joint == "pan" else s.present_ext - ext0
                      for s in log])
        return t, y, None
    t = np.arange(0.0, duration_s, 1.0 / rate_hz)
    y = np.empty(len(t))
    shaft = np.empty(len(t))
    servo = sim.pan if joint == "pan" else sim.ext
    conv, ref = (PAN_MAP.to_rad, pan0) if joint == "pan" else (EXT_MAP.to_rad, ext0)
    for i, ti in enumerate(t):
        sim.advance_to(ti)
        y[i] = conv(servo["present_position"]) - ref
        shaft[i] = conv(0) + servo.theta - ref
    return np.round(t / sim.cfg.physics_dt_s) * sim.cfg.physics_dt_s, y, shaft


def _camera_response(sim: SimBackend, step: _StepGoal, joint: str, start: tuple[float, float],
                     camera: str):
    """(t, y) of the stepped joint seen by the camera: eq. 1 IK from each frame's tag
    positions (ideal, or tracked on the rendered frame), stamped at the frame's delivery."""
    pan0, ext0 = start
    tracker = None if camera == "ideal" else step_tracker(sim)
    rows = []
    for frame in sim.camera.frames():
        obs = frame.observation if tracker is None else tracker.observe(frame)
        t_del = sim.t_s
        if obs.base_xy_m is not None and obs.ee_xy_m is not None:
            theta, reach = ik_planar(obs.base_xy_m, obs.ee_xy_m)
            y = (wrap_angle(theta, pan0) - pan0 if joint == "pan"
                 else reach_to_motor(reach) - ext0)
            rows.append((t_del, y))
        step.send_due(t_del)
    t, y = (np.array(c) for c in zip(*rows, strict=True))
    return t, y


def step_tracker(sim: SimBackend):
    """The stabilizer's AprilTag tracker over the simulator camera's image->plane homography."""
    from stabilizer.vision.tracker import AprilTagTracker, HomographyPlane

    return AprilTagTracker(HomographyPlane(sim.camera.model.px_to_plane()), sim.cfg.base_tag_id,
                           sim.cfg.ee_tag_id, settings=STEP_TRACKER_SETTINGS)


def record_session(out: Path, cfg: SimConfig, hold_motors: bool, step: tuple[str, float] | None,
                   force: bool, progress: Callable[[float], None] | None = None) -> SimBackend:
    """Run the simulator with the rendered camera and write a recorded session (docs/design.md):
    video, frames.csv, truth.csv at the capture times, motors.csv at the bus samples."""
    if step is not None:
        pan0, ext0 = step_start(*step)
        cfg.start_pan_rad, cfg.start_ext_motor_rad = pan0, ext0
    cfg.torque_on = hold_motors or step is not None
    sim = make_sim(cfg)
    what = ("motors held" if hold_motors else "motors off") if step is None else \
        f"{step[0]} step of {step[1]} rad at {STEP_TIME_S} s"
    meta = sim.session_metadata(notes=f"sim record: {what}, motion {sim.motion.source}, "
                                      f"seed {cfg.seed}.")
    with SessionWriter(out, meta, force=force) as writer:
        sent = False
        for frame in record_frames(sim.camera.frames(), writer,
                                   truth_at=lambda t_s: sim.truth.at(t_s)[:2]):
            if step is not None and not sent and sim.t_s >= STEP_TIME_S:
                joint, amp = step
                sim.arm.send(JointGoal(cfg.start_pan_rad + (amp if joint == "pan" else 0.0),
                                       cfg.start_ext_motor_rad
                                       + (amp if joint == "extension" else 0.0)))
                sent = True
            if progress is not None:
                progress(frame.t_s)
        for s in sim.bus_log[1:]:
            writer.add_motors(s.t_s, s.goal_pan, s.present_pan, s.goal_ext, s.present_ext)
    return sim


def record_pose_sweep(out: Path, cfg: SimConfig, driver: SweepDriver, force: bool,
                      progress: Callable[[int], None] | None = None) -> SimBackend:
    """An arm-calibration pose sweep (stabilizer.arm.pose_sweep) on the simulator, recorded as
    a session (video, frames.csv, motors.csv at the 50 Hz bus samples, truth.csv)."""
    cfg.duration_s = driver.max_duration_s()
    cfg.motion, cfg.torque_on = "none", True
    sim = make_sim(cfg)
    meta = sim.session_metadata(notes=f"sim sweep: {len(driver.poses)} poses, settle "
                                      f"{driver.settle_s:g} s, {driver.frames_per_pose} "
                                      f"frames each, seed {cfg.seed}.")
    visited: list[int] = []
    with SessionWriter(out, meta, force=force) as writer:
        frames = record_frames(sim.camera.frames(), writer,
                               truth_at=lambda t_s: sim.truth.at(t_s)[:2])
        for _ in driver.drive(frames, sim.arm, visited):
            if progress is not None:
                progress(len(visited))
        for s in sim.bus_log[1:]:
            writer.add_motors(s.t_s, s.goal_pan, s.present_pan, s.goal_ext, s.present_ext)
    return sim
