"""Lag-aware goals (--preview): Dynamixels take only goal positions, and each servo's closed
loop P(s) = B0 / (s^3 + A2 s^2 + A1 s + A0) trails its goal. Inverting P over the predicted
joint trajectory q(t) gives the goal that makes the servo arrive on time:
u = (A0 q + A1 q' + A2 q'' + q''') / B0, truncated here after q'' (the third derivative of a
predicted trajectory sampled at the camera rate is mostly noise).

Models come from `sysid --save` files, read by sysid.model_file (`num`, `den`, `delay_s`);
docs/reference.md §2 gives the team's fits used when no file is given.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from stabilizer.arm.model import NOMINAL_ARM, ArmModel
from stabilizer.control.loop import Horizon
from stabilizer.interfaces import JointGoal
from sysid.paper import TABLE2, TAU_D_S

if TYPE_CHECKING:
    from sysid.model_file import ModelFile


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
    # Table 2 lists s^3 + A2 s^2 + A1 s + A0 as (A2, A1, A0)
    a2, a1, a0 = TABLE2[servo]
    return ClosedLoopModel(a0, a0, a1, a2, delay_s)


PAN_MODEL = table2_model("MX-64")
EXT_MODEL = table2_model("MX-28", delay_s=TAU_D_S)
"""The models used when no sysid file is given: Table 2 (DoF-1, DoF-3) and tau_d."""


def servo_model(f: ModelFile) -> ClosedLoopModel:
    """The ClosedLoopModel of a model file read by sysid.model_file.read_model_file."""
    b0, a0, a1, a2 = f.all_pole()
    return ClosedLoopModel(b0=b0, a0=a0, a1=a1, a2=a2, delay_s=f.delay_s)


def inverse_goal(q: np.ndarray, dt_s: float, model: ClosedLoopModel) -> float:
    """Goal from three predicted joint values q[k-1], q[k], q[k+1] (dt apart): the closed loop
    inverted to second order, u = (A0 q + A1 q' + A2 q'') / B0.

    A joint at rest needs its own value as the goal (unit DC gain); on a ramp of 1 rad/s the
    goal of Table 2's MX-64 leads by its group delay A1 / A0 = 0.1165 s:

    >>> from predict.paper import PAPER_RATE_HZ
    >>> t = 1 / PAPER_RATE_HZ
    >>> inverse_goal(np.array([0.5, 0.5, 0.5]), t, PAN_MODEL)
    0.5
    >>> round(inverse_goal(np.array([-t, 0.0, t]), t, PAN_MODEL), 4)
    0.1165
    """
    # q'_k = (q_{k+1} - q_{k-1}) / 2T,  q''_k = (q_{k+1} - 2 q_k + q_{k-1}) / T^2  (central)
    qd = (q[2] - q[0]) / (2 * dt_s)
    qdd = (q[2] - 2 * q[1] + q[0]) / dt_s**2
    # u = (A0 q + A1 q' + A2 q'' + q''') / B0, truncated after q''
    return float((model.a0 * q[1] + model.a1 * qd + model.a2 * qdd) / model.b0)


@dataclass(frozen=True)
class LagAwareShaper:
    """--preview: per joint, invert its servo model over the predicted trajectory at its
    horizon (the GoalShaper of stabilizer.control.loop); the joint trajectory is the IK of
    `arm`, the loop's kinematics (the drawing's, or a calibrated build: --arm-calibration)."""

    pan_model: ClosedLoopModel
    ext_model: ClosedLoopModel
    frame_period_s: float
    arm: ArmModel = NOMINAL_ARM

    def shape(self, predicted_base_xy_m: Callable[[int], np.ndarray], target_xy_m: np.ndarray,
              previous_pan_rad: float, horizon: Horizon) -> JointGoal:
        """Lag-compensated goals for both joints at the loop's horizon."""
        def joint_trajectory(k: int, which: str) -> np.ndarray:
            k = max(k, 1)                          # q' and q'' need q[k - 1] with k - 1 >= 0
            goals = [self.arm.goal_for(predicted_base_xy_m(j), target_xy_m, previous_pan_rad)
                     for j in (k - 1, k, k + 1)]
            return np.array([getattr(g, which) for g in goals])

        pan = inverse_goal(joint_trajectory(horizon.pan, "pan_rad"), self.frame_period_s,
                           self.pan_model)
        ext = inverse_goal(joint_trajectory(horizon.ext, "ext_motor_rad"),
                           self.frame_period_s, self.ext_model)
        return JointGoal(pan, ext)
