"""The small interfaces between the parts of the data path (docs/design.md):
frame source -> tracker -> predictor -> kinematics -> actuators -> log.

Every backend (simulator, recorded session, live camera, real servos) implements these;
the loop in `stabilizer.control.loop` is written against them only.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import Protocol

import numpy as np


@dataclass(frozen=True)
class JointGoal:
    """Setpoints for the two planar joints: pan angle Theta1 (rad) and DoF-3 motor angle (rad)."""

    pan_rad: float
    ext_motor_rad: float


@dataclass(frozen=True)
class Observation:
    """What the camera saw at capture time t_s: plane positions (m), None for a tag not seen;
    seen_ids lists every tag id decoded in the frame (including ids that are neither)."""

    t_s: float
    base_xy_m: np.ndarray | None
    ee_xy_m: np.ndarray | None
    seen_ids: tuple[int, ...] = ()


@dataclass(frozen=True)
class Frame:
    """One camera frame: capture time, grey image (None for the ideal camera, which measures
    plane positions directly and puts them in `observation`)."""

    index: int
    t_s: float
    image: np.ndarray | None
    observation: Observation | None = None


class FrameSource(Protocol):
    """Yields frames in capture order: sim camera, video file, live camera."""

    def frames(self) -> Iterator[Frame]: ...


class Tracker(Protocol):
    """Turns a frame into plane positions of the base and end-effector tags."""

    def observe(self, frame: Frame) -> Observation: ...


@dataclass(frozen=True)
class JointState:
    """Joint readings at time t_s: pan (rad), DoF-3 motor angle (rad), fault text or None."""

    t_s: float
    pan_rad: float
    ext_motor_rad: float
    fault: str | None = None


class Actuators(Protocol):
    """The two planar servos: goals in, joint states out; close() turns torque off."""

    def send(self, goal: JointGoal) -> None: ...

    def read(self) -> JointState: ...

    def close(self) -> None: ...


@dataclass(frozen=True)
class TrackedSession:
    """Per-frame capture times (s) and tag positions (m, NaN where not seen)."""

    t_s: np.ndarray
    base_xy_m: np.ndarray
    ee_xy_m: np.ndarray
    seen_ids: frozenset
