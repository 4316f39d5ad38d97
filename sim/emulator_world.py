"""The emulated bus's servos mounted in the pymunk world (`sim.backend`), advanced in real
time, with the world's overhead camera served on a Unix socket (`stabilizer.devices.camera_socket`).

This is what makes `sim emulate` an emulated *arm*: the MX-64 and MX-28 on the pty are the
simulator's own calibrated servos under the world's loads, the wearer's motion moves the
base, and a client sees the camera frames at their delivery time. Built from the same
motion, seed and profile velocities as `stabilize --backend sim`, so the two runs face the
identical disturbance.
"""

from __future__ import annotations

import json
import os
import socket
import time
from collections import deque
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

from predict.motion import motion_from_spec
from sim.backend import SimCamera, SimConfig, make_sim
from sim.bus_server import Bus
from sim.servo_registers import ServoOnBus
from stabilizer.arm.joint_maps import PROFILE_VELOCITY_LIMITS
from stabilizer.devices.camera_socket import encode_message
from stabilizer.dynamixel.control_table import DEFAULT_BAUD


class WorldSession:
    """A SimBackend whose servos are on a Bus and whose clock is the wall clock.

    The clock starts when a camera client asks for frames (or at once without a camera
    link), so configuring the servos over the bus does not eat into the session.
    """

    def __init__(self, motion: str = "ar11", seed: int = 0, camera: str = "ideal",
                 duration_s: float = 60.0, camera_link: Path | None = None,
                 baud: int = DEFAULT_BAUD):
        trajectory = motion_from_spec(motion, duration_s, seed)
        self.sim = make_sim(SimConfig(motion=trajectory, camera=camera, seed=seed,
                                      duration_s=duration_s,
                                      profile_velocity=PROFILE_VELOCITY_LIMITS))
        self.bus = Bus({1: ServoOnBus(self.sim.pan), 2: ServoOnBus(self.sim.ext)}, baud)
        self.camera = camera
        self.link = Path(camera_link) if camera_link else None
        self._listener = self._client = None
        self._streaming = False
        self._pending: deque = deque()
        self._pool = ThreadPoolExecutor(max_workers=1) if camera == "render" else None
        self._k = 0
        self.frames_sent = 0
        self.t0_wall: float | None = None
        self.finished_wall: float | None = None
        if self.link is not None:
            self._listener = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
            self._listener.bind(str(self.link))
            self._listener.listen(1)
        else:
            self.t0_wall = time.monotonic()

    # -- hooks called by PtyEmulator's serve loop ----------------------------------------
    def fds(self) -> list:
        return [s for s in (self._listener, self._client) if s is not None]

    def advance(self) -> None:
        """Physics up to the wall clock (nothing before the clock starts)."""
        if self.t0_wall is not None:
            self.sim.advance_to(min(time.monotonic() - self.t0_wall, self.sim.cfg.duration_s + 1))

    def elapsed_s(self) -> float | None:
        """Seconds on the world clock (None before it starts)."""
        return None if self.t0_wall is None else time.monotonic() - self.t0_wall

    def timeout_s(self) -> float | None:
        return None  # the serve loop polls every physics step; emit_due keeps the schedule

    def on_readable(self, sock) -> None:
        if sock is self._listener:
            client, _ = self._listener.accept()
            if self._client is not None:  # one viewer at a time
                client.close()
                return
            self._client = client
            meta = self.sim.session_metadata(notes="emulated arm (sim emulate)")
            client.sendall(encode_message({"meta": _meta_dict(meta), "camera": self.camera}))
        elif sock is self._client:
            try:
                data = self._client.recv(64)
            except OSError:  # the client went away mid-stream
                data = b""
            if not data:
                self._drop_client()
            elif self.t0_wall is None:
                self.t0_wall = time.monotonic()
                self._streaming = True

    def _t_cap(self, k: int) -> float:
        cam = self.sim.camera
        return cam.phase_s + k * cam.period_s

    def emit_due(self) -> None:
        """Start each frame once its exposure is over (a rendered one on the worker thread,
        so the bus keeps being served) and send it at capture time + camera latency, the
        delivery time `stabilize --backend sim` uses."""
        if not self._streaming:
            return
        cfg, now = self.sim.cfg, time.monotonic() - self.t0_wall
        while self._t_cap(self._k) <= cfg.duration_s and \
                now >= self._t_cap(self._k) + cfg.exposure_s / 2 + 2 * cfg.physics_dt_s:
            k, t_cap = self._k, self._t_cap(self._k)
            job = (self._pool.submit(_frame_on(self.sim.camera.snapshot()), k, t_cap) if self._pool
                   else _Done(self.sim.camera.frame_at(k, t_cap)))
            self._pending.append((t_cap, job))
            self._k += 1
        while self._pending and now >= self._pending[0][0] + cfg.camera_latency_s and \
                self._pending[0][1].done():
            self._send(self._pending.popleft()[1].result())
        if not self._pending and self._t_cap(self._k) > cfg.duration_s:
            self._drop_client()

    def done(self, linger_s: float) -> bool:
        """The session is over: all frames sent (or, without a camera, the duration passed)
        at least linger_s ago."""
        if self.link is None and self.t0_wall is not None and self.finished_wall is None and \
                time.monotonic() - self.t0_wall > self.sim.cfg.duration_s:
            self.finished_wall = time.monotonic()
        return self.finished_wall is not None and time.monotonic() - self.finished_wall > linger_s

    def _send(self, frame) -> None:
        if frame.image is None:
            obs = frame.observation
            header = {"index": frame.index, "t": frame.t_s,
                      "base": None if obs.base_xy_m is None else list(map(float, obs.base_xy_m)),
                      "ee": None if obs.ee_xy_m is None else list(map(float, obs.ee_xy_m))}
            msg = encode_message(header)
        else:
            h, w = frame.image.shape
            msg = encode_message({"index": frame.index, "t": frame.t_s, "w": w, "h": h},
                                 frame.image)
        try:
            self._client.sendall(msg)
            self.frames_sent += 1
        except OSError:
            self._drop_client()

    def _drop_client(self) -> None:
        """The viewer is gone: the session is over (the bus keeps answering)."""
        if self._client is not None:
            self._client.close()
            self._client = None
        if self._streaming:
            self._streaming = False
            self._pending.clear()
            self.finished_wall = time.monotonic()

    def close(self) -> None:
        self._drop_client()
        if self._pool is not None:
            self._pool.shutdown(cancel_futures=True)
        if self._listener is not None:
            self._listener.close()
            self._listener = None
            if self.link is not None and self.link.exists():
                os.unlink(self.link)

    def truth_errors_cm(self) -> dict[str, float]:
        """Mean |dx|, |dy| (cm) of the true end-effector from its start over the session."""
        n = self.sim.truth.n
        if n < 2:
            return {}
        ee = np.c_[self.sim.truth.ee_x[:n], self.sim.truth.ee_y[:n]]
        err = np.abs(ee - self.sim.start_ee_m()) * 100
        return {"truth_mean_abs_dx_cm": float(err[:, 0].mean()),
                "truth_mean_abs_dy_cm": float(err[:, 1].mean()),
                "world_t_s": float(self.sim.t_s)}


def _frame_on(camera):
    """SimCamera.frame_at bound to a stand-in camera (SimCamera.snapshot)."""
    return lambda k, t_cap: SimCamera.frame_at(camera, k, t_cap)


class _Done:
    """An already computed result with the Future methods emit_due uses."""

    def __init__(self, value):
        self.value = value

    def done(self) -> bool:
        return True

    def result(self):
        return self.value


def _meta_dict(meta) -> dict:
    return json.loads(meta.to_json())
