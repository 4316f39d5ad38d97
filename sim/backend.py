"""The simulator backend the closed loop runs against: a pymunk world, two simulated
Dynamixels on a 50 Hz bus, the wearer's motion and an overhead camera.

`make_sim(cfg)` gives a `SimBackend` with `.camera` (a FrameSource: iterating its frames
advances the world to each frame's delivery time), `.arm` (Actuators: goals go out at the
next bus tick, reads return the latest bus sample), `.base_true_m(t)` (the true base
position at any time, future included), `.base_tag_true_m(t)` (where the camera shows the base
tag then, without noise: the `oracle` predictor's truth), `.ee_true_m()`, `.t_s`,
`.session_metadata()` and a truth log.

Delay budget (defaults). It is set so that a camera-observed DoF-3 step, identified by sysid
against the encoder dynamics, gives a tau_d near the paper's (`sysid.paper.TAU_D_S`) with the
paper's horizon of 2 frames. The paper's figure sits 0.44 ms under the k = 2 boundary of 2
frames at 26 Hz, so the budget is centred ~2 ms lower, away from that boundary (the tau_d
it gives is in README's measured figures):
  - camera, capture (mid-exposure) to delivery, 72.5 ms: the rest of the 12 ms exposure
    (6 ms); sensor readout, USB transport and driver buffering (49.5 ms: an Astra-class
    UVC camera reads out in ~33 ms, plus driver/ROS queueing); tag detection (17 ms,
    docs/reference.md §7, 640x480 median);
  - bus: a goal waits for the next 50 Hz tick (0-20 ms, 10 ms on average in a closed loop;
    0 in `sim step`, which commands on a tick), then 1 ms of packet transfer and return
    delay before the servo applies it; positions are sampled in the same bus cycle. The
    encoder step contains the 1 ms too, so tau_d sees it only as the ~1 ms a delay-free
    third-order model cannot absorb;
  - motor lag: the calibrated drive lag (31.5 ms MX-64, 37.0 ms MX-28) is the third pole of
    the Table 2 dynamics, part of the identified model, not of tau_d.
A closed loop thus sees about 72.5 + 1 + 10 (mean bus wait) = 83.5 ms from capture to the
servo acting, plus the motor's own dynamics.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import asdict, dataclass, field, replace
from types import SimpleNamespace

import numpy as np

from predict.motion import Trajectory, motion_from_spec
from predict.paper import PAPER_RATE_HZ
from sim.as_built import AsBuilt, backlash, base_tag_position, distorted_plane, tag_positions
from sim.camera import PinholeCamera, TagRenderer
from sim.dynamixel import MX28, MX64, SimDynamixel
from sim.world import World
from stabilizer.arm.joint_maps import EXT_MAP, PAN_MAP
from stabilizer.arm.kinematics import (
    EXT_MOTOR_RANGE_RAD,
    EXTENSION_RANGE_M,
    PAN_RANGE_RAD,
    PINION_RADIUS_M,
    START_EXT_MOTOR_RAD,
    START_PAN_RAD,
    start_end_effector,
)
from stabilizer.dynamixel.control_table import RAD_PER_TICK
from stabilizer.interfaces import Frame, JointGoal, JointState, Observation
from stabilizer.session.meta import SessionMeta

BASE_NOMINAL_XY_M = (0.0, 0.0)
"""Plane origin at the base's start; the start pose puts the end-effector at (0, 0.57)."""


@dataclass
class SimConfig:
    """Everything that defines a simulated run (seconds, metres)."""

    motion: str | Trajectory = "ar"
    seed: int = 0
    camera: str = "render"
    duration_s: float = 60.0
    physics_dt_s: float = 1e-3
    bus_rate_hz: float = 50.0
    bus_latency_s: float = 0.001
    bus_phase_s: float = 0.0
    camera_phase_s: float | None = None
    """Capture time of frame 0 (s, within one period); None: drawn from the seed."""
    camera_rate_hz: float = PAPER_RATE_HZ
    exposure_s: float = 0.012
    transport_s: float = 0.0495
    processing_s: float = 0.017
    blur: bool = True
    noise_grey: float = 2.0
    ideal_noise_m: float = 3e-4
    frame_drop_prob: float = 0.0
    tag_size_m: float = 0.08
    base_tag_id: int = 0
    ee_tag_id: int = 1
    torque_on: bool = True
    profile_velocity: tuple[int, int] = (0, 0)
    """Profile velocity registers (pan, ext) written at start; 0 = unlimited (Table 2)."""
    start_pan_rad: float = START_PAN_RAD
    start_ext_motor_rad: float = START_EXT_MOTOR_RAD
    as_built: AsBuilt | None = None
    """The arm's true geometry and unmodelled effects (sim.as_built); None: the drawing's."""

    def __post_init__(self):
        if self.camera not in ("render", "ideal"):
            raise ValueError(f"camera must be 'render' or 'ideal', got {self.camera!r}")
        if not 0 < self.physics_dt_s <= 1e-3:
            raise ValueError(f"physics step must be in (0, 1 ms], got {self.physics_dt_s}")
        if self.duration_s <= 0:
            raise ValueError(f"duration must be positive, got {self.duration_s}")
        if self.base_tag_id == self.ee_tag_id:
            raise ValueError("base and end-effector tag ids must differ")
        if not 0 <= self.frame_drop_prob < 1:
            raise ValueError(f"frame drop probability must be in [0, 1), got "
                             f"{self.frame_drop_prob}")

    @property
    def camera_latency_s(self) -> float:
        """Capture (mid-exposure) to delivery: exposure tail + transport + detection."""
        return self.exposure_s / 2 + self.transport_s + self.processing_s


@dataclass
class TruthLog:
    """Per physics step (first n valid): time, base and end-effector plane positions (m),
    pan angle (rad), d3 (m) of the pymunk world."""

    t_s: np.ndarray
    base_xy_m: np.ndarray
    ee_x: np.ndarray
    ee_y: np.ndarray
    pan_rad: np.ndarray
    d3_m: np.ndarray
    n: int = 0

    def at(self, t_s) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Base, end-effector (m) and pan (rad) linearly interpolated at time(s) t_s (<= now)."""
        tt = self.t_s[:self.n]
        f = lambda col: np.interp(t_s, tt, col[:self.n])  # noqa: E731
        base = np.stack([f(self.base_xy_m[:, 0]), f(self.base_xy_m[:, 1])], -1)
        ee = np.stack([f(self.ee_x), f(self.ee_y)], -1)
        return base, ee, f(self.pan_rad)


@dataclass
class BusSample:
    """One bus cycle: sample time, goals (rad) and present positions (rad) of both joints."""

    t_s: float
    goal_pan: float
    present_pan: float
    goal_ext: float
    present_ext: float
    fault: str | None = None


class SimBackend:
    """World + servos + bus + camera, advanced on a fixed physics step (see module doc)."""

    def __init__(self, cfg: SimConfig):
        self.cfg = cfg
        seeds = np.random.SeedSequence(cfg.seed).spawn(4)
        motion = cfg.motion
        if isinstance(motion, str):
            motion = motion_from_spec(motion, cfg.duration_s, int(seeds[0].generate_state(1)[0]))
        self.motion: Trajectory = motion
        dt = cfg.physics_dt_s
        self._dt = dt
        n = int(math.ceil((cfg.duration_s + 2 * cfg.camera_latency_s + 0.1) / dt)) + 2
        t = np.arange(n) * dt
        self._base = self.motion.position(t) + np.asarray(BASE_NOMINAL_XY_M)
        self._base_x = self._base[:, 0].tolist()
        self._base_y = self._base[:, 1].tolist()
        accel = self.motion.acceleration(t)
        self._base_ax, self._base_ay = accel[:, 0].tolist(), accel[:, 1].tolist()
        self._n_max = n - 1
        self.pan = SimDynamixel(MX64, 1, theta0_rad=PAN_MAP.nearest_tick(cfg.start_pan_rad)
                                * RAD_PER_TICK)
        ext_stops = [EXT_MAP.nearest_tick(v) for v in EXT_MOTOR_RANGE_RAD]
        self.ext = SimDynamixel(MX28, 2, theta0_rad=EXT_MAP.nearest_tick(cfg.start_ext_motor_rad)
                                * RAD_PER_TICK,
                                hard_stops_rad=tuple(v * RAD_PER_TICK for v in ext_stops))
        # position limits at the nearest ticks of the joint range (extended position)
        pan_stops = [PAN_MAP.nearest_tick(v) for v in PAN_RANGE_RAD]
        for servo, (lo, hi), pv in ((self.pan, pan_stops, cfg.profile_velocity[0]),
                                    (self.ext, ext_stops, cfg.profile_velocity[1])):
            servo["min_position_limit"] = lo
            servo["max_position_limit"] = hi
            servo["profile_velocity"] = pv
            servo["torque_enable"] = int(cfg.torque_on)
        built = cfg.as_built
        self._pan_offset = 0.0 if built is None else built.pan_offset_rad
        self._play = 0.0 if built is None else built.backlash_rad
        self._radius = PINION_RADIUS_M if built is None else built.pinion_radius_m
        self._d3_zero = EXTENSION_RANGE_M[0] + (0.0 if built is None else built.ext_zero_m)
        self._link_motor = self.pan.theta - PAN_MAP.zero_shaft_rad
        """The motor-side pan angle the link follows (lags the motor within the backlash)."""
        self.world = World(self._base[0], self._pan_now(), self._d3_now())
        self._n = 0
        self._load_pan = 0.0
        self._load_ext = 0.0
        self.truth = TruthLog(t, self._base, np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n))
        ee0 = self.world.end_effector_xy()
        self.truth.ee_x[0], self.truth.ee_y[0] = ee0
        self.truth.pan_rad[0], self.truth.d3_m[0] = self.world.joints()
        self.truth.n = 1
        # bus
        self._bus_period = 1.0 / cfg.bus_rate_hz
        self._bus_k = 0
        self._next_tick_n = self._tick_step(0)
        self._pending_goal: JointGoal | None = None
        self._write_at_n: int | None = None
        self._write_goal: JointGoal | None = None
        self.bus_log: list[BusSample] = []
        self._sample_bus()
        self.camera = SimCamera(self, seeds[1], seeds[2])
        self.arm = SimArm(self)

    # ---- time
    @property
    def t_s(self) -> float:
        return self._n * self._dt

    def _pan_now(self) -> float:
        return self._link_motor + self._pan_offset

    def _d3_now(self) -> float:
        # rack and pinion: d3 = d3_0 + r (theta_ext - theta_ext,0)
        return self._d3_zero + self._radius * (self.ext.theta - EXT_MAP.zero_shaft_rad)

    def advance_to(self, t_s: float) -> None:
        """Run physics steps until the simulated time reaches t_s (rounded up to a step;
        capped at the configured duration plus the camera latency and 0.1 s)."""
        target = min(int(math.ceil(t_s / self._dt - 1e-9)), self._n_max)
        dt = self._dt
        pan, ext, world = self.pan, self.ext, self.world
        bx, by = self._base_x, self._base_y
        bax, bay = self._base_ax, self._base_ay
        truth = self.truth
        tex, tey, tp, td = truth.ee_x, truth.ee_y, truth.pan_rad, truth.d3_m
        pan_zero, ext_zero = PAN_MAP.zero_shaft_rad, EXT_MAP.zero_shaft_rad
        d3_min, r = self._d3_zero, self._radius
        pan_off, play = self._pan_offset, self._play
        link = self._link_motor
        while self._n < target:
            # bus events at the current instant come first: a goal sent now makes this tick
            if self._n >= self._next_tick_n:
                self._bus_tick()
            if self._write_at_n is not None and self._n >= self._write_at_n:
                self._bus_transfer()
            n0 = self._n
            n = n0 + 1
            pan.step(dt, self._load_pan)
            ext.step(dt, self._load_ext)
            motor = pan.theta - pan_zero
            # the link follows the motor within the backlash band, turned by the horn offset
            link = backlash(link, motor, play) if play else motor
            # d3 = d3_0 + r (theta_ext - theta_ext,0)
            load_pan, force, ee_x, ee_y, ang, d3w = world.step(
                dt, (bx[n0], by[n0]), (bx[n], by[n]), (bax[n], bay[n]),
                link + pan_off,
                d3_min + r * (ext.theta - ext_zero))
            self._load_pan = load_pan
            # the rack's force F loads the pinion with the torque F r
            self._load_ext = force * r
            self._n = n
            tex[n] = ee_x
            tey[n] = ee_y
            tp[n] = ang
            td[n] = d3w
        self._link_motor = link
        truth.n = self._n + 1

    # ---- bus
    def _bus_tick(self) -> None:
        """A 50 Hz bus cycle starts: the latest goal goes out, arriving after the latency."""
        self._write_goal, self._pending_goal = self._pending_goal, None
        self._write_at_n = self._n + int(round(self.cfg.bus_latency_s / self._dt))
        self._bus_k += 1
        self._next_tick_n = self._tick_step(self._bus_k)
        if self._write_at_n <= self._n:
            self._bus_transfer()

    def _tick_step(self, k: int) -> int:
        """Physics step index of bus tick k (ticks at bus_phase_s + k / bus_rate_hz)."""
        return int(round((self.cfg.bus_phase_s % self._bus_period + k * self._bus_period)
                         / self._dt))

    def _bus_transfer(self) -> None:
        """Sync write of the goals (if any) and sync read of the present positions."""
        self._write_at_n = None
        goal = self._write_goal
        if goal is not None:
            for servo, ticks in ((self.pan, PAN_MAP.nearest_tick(goal.pan_rad)),
                                 (self.ext, EXT_MAP.nearest_tick(goal.ext_motor_rad))):
                if servo["torque_enable"]:
                    servo["goal_position"] = ticks
        self._sample_bus()

    def _sample_bus(self) -> None:
        faults = [f"{s.model.name} id {s['id']}: hardware error {s['hardware_error_status']:#04x}"
                  for s in (self.pan, self.ext) if s["hardware_error_status"]]
        self.bus_log.append(BusSample(
            self.t_s, PAN_MAP.to_rad(self.pan["goal_position"]),
            PAN_MAP.to_rad(self.pan["present_position"]),
            EXT_MAP.to_rad(self.ext["goal_position"]), EXT_MAP.to_rad(self.ext["present_position"]),
            "; ".join(faults) or None))

    # ---- truth
    def base_true_m(self, t_s: float) -> np.ndarray:
        """True base position at any time t_s (past or future): the motion is known ahead."""
        return self.motion.position(t_s) + np.asarray(BASE_NOMINAL_XY_M)

    def base_tag_true_m(self, t_s: float) -> np.ndarray:
        """Where the camera shows the base tag at any time t_s, without its noise: what the
        loop measures as the base and predicts (the `oracle` predictor's truth). The true base
        for the drawing's arm; as built, its tag offset and the lens distortion on top."""
        base = self.base_true_m(t_s)
        built = self.cfg.as_built
        if built is None:
            return base
        return self.camera.apparent(base_tag_position(built, base))[0]

    def ee_true_m(self) -> np.ndarray:
        """True end-effector position now."""
        return np.array([self.truth.ee_x[self._n], self.truth.ee_y[self._n]])

    def start_ee_m(self) -> np.ndarray:
        """End-effector position of the nominal start pose (arm along +y, mid extension)."""
        return start_end_effector(BASE_NOMINAL_XY_M)

    def session_metadata(self, notes: str = "") -> SessionMeta:
        """session.json content for the rendered camera (intrinsics, plane homography, pose)."""
        cam = self.camera.model
        cfg = {k: v for k, v in asdict(self.cfg).items() if k != "motion"}
        cfg["motion"] = self.motion.source
        return SessionMeta(
            frame_width=cam.size_wh[0], frame_height=cam.size_wh[1],
            camera_matrix=cam.camera_matrix.tolist(),
            plane_homography_px_to_m=cam.px_to_plane().tolist(),
            camera_pose={"rvec": cam.rvec.tolist(), "tvec": cam.tvec.tolist()},
            tag_size_m=self.cfg.tag_size_m, base_tag_id=self.cfg.base_tag_id,
            ee_tag_id=self.cfg.ee_tag_id, nominal_rate_hz=self.cfg.camera_rate_hz,
            source="sim", notes=(notes + " " if notes else "") + f"sim config: {cfg}")


@dataclass
class SimArm:
    """Actuators on the simulated bus: send() queues a goal for the next bus tick."""

    backend: SimBackend
    sent: list = field(default_factory=list)

    def send(self, goal: JointGoal) -> None:
        """Queue goal (rad); the next 50 Hz bus cycle writes it (limits clamp in the servo)."""
        if not (math.isfinite(goal.pan_rad) and math.isfinite(goal.ext_motor_rad)):
            raise ValueError(f"joint goal must be finite, got {goal}")
        self.backend._pending_goal = goal
        self.sent.append((self.backend.t_s, goal))

    def read(self) -> JointState:
        """The latest bus sample of the present positions (with a fault, if any)."""
        s = self.backend.bus_log[-1]
        return JointState(s.t_s, s.present_pan, s.present_ext, s.fault)

    def close(self) -> None:
        """Torque off on both servos."""
        for servo in (self.backend.pan, self.backend.ext):
            servo["torque_enable"] = 0


class SimCamera:
    """FrameSource: frames at cfg.camera_rate_hz, delivered `camera_latency_s` after capture
    (mid-exposure)."""

    def __init__(self, backend: SimBackend, seed_render, seed_obs):
        self.backend = backend
        cfg = backend.cfg
        start_ee = backend.start_ee_m()
        centre = (0.5 * (BASE_NOMINAL_XY_M[0] + start_ee[0]),
                  0.5 * (BASE_NOMINAL_XY_M[1] + start_ee[1]))
        self.model = PinholeCamera.overhead(centre)
        self._rng = np.random.default_rng(seed_obs)
        self.period_s = 1.0 / cfg.camera_rate_hz
        drawn = float(self._rng.uniform(0.0, self.period_s))
        self.phase_s = drawn if cfg.camera_phase_s is None else cfg.camera_phase_s
        self.renderer = (TagRenderer(self.model, (cfg.base_tag_id, cfg.ee_tag_id),
                                     cfg.tag_size_m, cfg.noise_grey,
                                     int(seed_render.generate_state(1)[0]))
                         if cfg.camera == "render" else None)
        self.capture_t_s: list[float] = []
        self._next_k = 0

    def frames(self) -> Iterator[Frame]:
        """Frames in capture order until the configured duration; each advances the world.
        A second call continues after the last frame delivered (time only runs forward)."""
        b, cfg = self.backend, self.backend.cfg
        while True:
            k = self._next_k
            t_cap = self.phase_s + k * self.period_s
            if t_cap > cfg.duration_s:
                return
            b.advance_to(t_cap + cfg.camera_latency_s)
            self._next_k = k + 1
            dropped = cfg.frame_drop_prob > 0 and self._rng.random() < cfg.frame_drop_prob
            if not dropped:
                self.capture_t_s.append(t_cap)
                yield self.frame_at(k, t_cap)

    def snapshot(self) -> SimpleNamespace:
        """A stand-in camera over a snapshot of the truth log, for SimCamera.frame_at: a
        worker thread renders while physics keeps appending to the live log (frames() cannot
        be used: it advances the world itself)."""
        b = self.backend
        backend = SimpleNamespace(cfg=b.cfg, truth=replace(b.truth), _base=b._base)
        return SimpleNamespace(backend=backend, renderer=self.renderer, _rng=self._rng,
                               tags=self.tags)

    def frame_at(self, k: int, t_cap: float) -> Frame:
        """Frame k as captured at t_cap (the truth log must already reach t_cap + exposure)."""
        cfg = self.backend.cfg
        truth = self.backend.truth
        if self.renderer is None:
            base, ee, pan = truth.at(t_cap)
            if cfg.as_built is not None:
                base, ee = (v[0] for v in self.tags(base, ee, pan))
            noise = self._rng.normal(0.0, cfg.ideal_noise_m, 4)
            return Frame(k, t_cap, None, Observation(t_cap, base + noise[:2], ee + noise[2:]))
        n_sub = 1
        if cfg.blur:
            # enough sub-instants that a tag moves < 0.5 px between them
            _, ee0, _ = truth.at(t_cap - cfg.exposure_s / 2)
            _, ee1, _ = truth.at(t_cap + cfg.exposure_s / 2)
            b0 = self.backend._base[int(round((t_cap - cfg.exposure_s / 2) / cfg.physics_dt_s))]
            b1 = self.backend._base[int(round((t_cap + cfg.exposure_s / 2) / cfg.physics_dt_s))]
            move_m = max(np.hypot(*(ee1 - ee0)), np.hypot(*(b1 - b0)))
            n_sub = int(min(16, max(1, math.ceil(move_m / 0.0011))))
        times = (np.array([t_cap]) if n_sub == 1 else
                 t_cap + cfg.exposure_s * ((np.arange(n_sub) + 0.5) / n_sub - 0.5))
        base, ee, pan = truth.at(times)
        if cfg.as_built is not None:
            base, ee = self.tags(base, ee, pan)
        poses = [[(cfg.base_tag_id, base[i, 0], base[i, 1], 0.0),
                  (cfg.ee_tag_id, ee[i, 0], ee[i, 1], pan[i] - START_PAN_RAD)]
                 for i in range(n_sub)]
        return Frame(k, t_cap, self.renderer.render(poses))


    def tags(self, base_xy_m, ee_xy_m, link_rad) -> tuple[np.ndarray, np.ndarray]:
        """As-built arm: where the camera shows the base and end-effector tags (N,2) for the
        true pivot, end-effector point and link angle (tag offsets, then lens distortion)."""
        base, ee = tag_positions(self.backend.cfg.as_built, base_xy_m, ee_xy_m, link_rad)
        return self.apparent(base), self.apparent(ee)

    def apparent(self, xy_m) -> np.ndarray:
        """As-built arm: where the camera shows plane points (N,2) read through the session's
        plane homography (its lens distortion, sim.as_built.distorted_plane)."""
        return distorted_plane(xy_m, self.model.plane_to_px(), self.model.camera_matrix,
                               self.backend.cfg.as_built.distortion_k1)


def make_sim(cfg: SimConfig | None = None) -> SimBackend:
    """Build a simulator backend (world at the start pose, servos holding it)."""
    return SimBackend(cfg or SimConfig())
