"""Lag-aware goals (--preview): Dynamixels take only goal positions, and each servo's closed
loop P(s) = B0 / (s^3 + A2 s^2 + A1 s + A0) trails its goal. Inverting P over the predicted
joint trajectory q(t) gives the goal that makes the servo arrive on time:
u = (A0 q + A1 q' + A2 q'' + q''') / B0, truncated here after q'' (the third derivative of a
predicted trajectory sampled at the camera rate is mostly noise).

Models come from `sysid --save` files (`num`, `den` in descending powers of s, `delay_s`);
docs/reference.md §2 gives the team's fits used when no file is given.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from stabilizer.kinematics import JointGoal, goal_for
from sysid.model_file import check_model_dict
from sysid.paper import TABLE2, TAU_D_S


class ModelFileError(ValueError):
    """A model file that is missing, not JSON, or not a third-order-or-lower lag model."""


@dataclass(frozen=True)
class ClosedLoopModel:
    """Closed-loop servo model B0 / (s^3 + A2 s^2 + A1 s + A0) and camera delay tau_d (s)."""

    b0: float
    a0: float
    a1: float
    a2: float
    delay_s: float = 0.0

    @property
    def group_delay_s(self) -> float:
        """Low-frequency group delay A1 / A0 of the closed loop (s)."""
        return self.a1 / self.a0


def table2_model(servo: str, delay_s: float = 0.0) -> ClosedLoopModel:
    """The paper's Table 2 closed loop of one servo (unit DC gain: B0 = A0)."""
    a2, a1, a0 = TABLE2[servo]
    return ClosedLoopModel(a0, a0, a1, a2, delay_s)


PAN_MODEL = table2_model("MX-64")
EXT_MODEL = table2_model("MX-28", delay_s=TAU_D_S)
"""The models used when no sysid file is given: Table 2 (DoF-1, DoF-3) and tau_d."""


def model_from_dict(d: dict) -> ClosedLoopModel:
    """ClosedLoopModel from a sysid model file: den = [1, A2, A1, A0] (degree 1..3),
    num = [B0]."""
    try:
        num = np.trim_zeros(np.atleast_1d(np.asarray(d["num"], float)), "f")
        den = np.trim_zeros(np.atleast_1d(np.asarray(d["den"], float)), "f")
        delay = float(d.get("delay_s", 0.0) or 0.0)
    except (KeyError, TypeError, ValueError) as exc:
        raise ModelFileError(f"model needs numeric num, den (and delay_s): {exc}") from None
    if not 2 <= den.size <= 4 or not np.all(np.isfinite(den)):
        raise ModelFileError(f"model den must be of degree 1..3, got {den.tolist()}")
    if num.size != 1 or not np.isfinite(num[0]):
        raise ModelFileError(f"model num must be a single gain B0 (no zeros), got {num.tolist()}")
    asc = (den / den[0])[::-1]                     # c0, c1, ... with the leading c_n = 1
    a2 = asc[2] if asc.size > 2 else 0.0
    return ClosedLoopModel(b0=float(num[0] / den[0]), a0=float(asc[0]), a1=float(asc[1]),
                      a2=float(a2), delay_s=delay)


def read_model_file(path: Path) -> tuple[ClosedLoopModel, dict]:
    """A sysid model file: the servo model and the raw dict (for horizon_steps etc.)."""
    try:
        d = json.loads(Path(path).read_text())
    except OSError as exc:
        raise ModelFileError(f"{path}: cannot read model file ({exc.strerror})") from None
    except json.JSONDecodeError as exc:
        raise ModelFileError(f"{path}: invalid JSON ({exc.msg} at line {exc.lineno})") from None
    try:
        check_model_dict(d)  # one validation for every model-file reader
        return model_from_dict(d), d
    except ValueError as exc:  # ModelFileError included
        raise ModelFileError(f"{path}: {exc}") from None


def inverse_goal(q: np.ndarray, dt_s: float, model: ClosedLoopModel) -> float:
    """Goal from three predicted joint values q[k-1], q[k], q[k+1] (dt apart): the closed loop
    inverted to second order, u = (A0 q + A1 q' + A2 q'') / B0."""
    qd = (q[2] - q[0]) / (2 * dt_s)
    qdd = (q[2] - 2 * q[1] + q[0]) / dt_s**2
    return float((model.a0 * q[1] + model.a1 * qd + model.a2 * qdd) / model.b0)


@dataclass(frozen=True)
class LagAwareShaper:
    """--preview: per joint, invert its servo model over the predicted trajectory at its
    horizon (the GoalShaper of stabilizer.loop)."""

    pan_model: ClosedLoopModel
    ext_model: ClosedLoopModel
    horizon_pan: int
    horizon_ext: int
    frame_period_s: float

    def shape(self, predicted_base_xy_m: Callable[[int], np.ndarray], target_xy_m: np.ndarray,
              previous_pan_rad: float) -> JointGoal:
        """Lag-compensated goals for both joints."""
        def joint_trajectory(k: int, which: str) -> np.ndarray:
            k = max(k, 1)                          # q' and q'' need q[k - 1] with k - 1 >= 0
            goals = [goal_for(predicted_base_xy_m(j), target_xy_m, previous_pan_rad)
                     for j in (k - 1, k, k + 1)]
            return np.array([getattr(g, which) for g in goals])

        pan = inverse_goal(joint_trajectory(self.horizon_pan, "pan_rad"), self.frame_period_s,
                           self.pan_model)
        ext = inverse_goal(joint_trajectory(self.horizon_ext, "ext_motor_rad"),
                           self.frame_period_s, self.ext_model)
        return JointGoal(pan, ext)
