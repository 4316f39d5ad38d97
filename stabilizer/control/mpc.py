"""Model-predictive goals (--mpc): Dynamixels take only goal positions, so at each
camera frame choose the goal sequence whose predicted servo response best follows the
joint trajectory of the predicted base motion, within the joint limits, and send its first
goal.

Per joint, the closed loop P(s) = B0 / (s^3 + A2 s^2 + A1 s + A0) (docs/reference.md §2)
is discretised exactly (zero-order hold) at the frame period. A goal chosen from the frame
captured at t acts from t + lead_s (the camera delay tau_d of the extension model); the
response at the capture times t + k T that the goal can still influence is linear in the
goals: y = F x + G u, with x the model state when the goal acts. Each frame solves the
bounded least-squares problem (eq. MPC)

    min_u  sum_k (y_k - clip(r_k))^2 + lam sum_j (u_j - u_{j-1})^2,   u_lo <= u_j <= u_hi,

with r the joint trajectory (the IK of the loop's kinematics: eq. 1, or a calibrated build
under --arm-calibration) of the predicted base, clipped into the joint range
(the best any goal can do while the target is out of reach, which also makes the servo
leave a limit ahead of the predicted exit). The model state is advanced by the goals
actually sent (an internal model of the servo; no encoder feedback is needed).

SciPy (expm, lsq_linear) is imported where it is used: importing this module stays cheap.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from stabilizer.arm.kinematics import EXT_MOTOR_RANGE_RAD, PAN_RANGE_RAD
from stabilizer.arm.model import NOMINAL_ARM, ArmModel
from stabilizer.control.loop import Horizon
from stabilizer.control.preview import ClosedLoopModel
from stabilizer.interfaces import JointGoal
from sysid.stepinfo import horizon_steps


def state_space(model: ClosedLoopModel) -> tuple[np.ndarray, np.ndarray]:
    """Controllable canonical form of B0 / (s^3 + A2 s^2 + A1 s + A0): x = (y, y', y'')."""
    # x' = A x + b u, whose last row is y''' = -A0 y - A1 y' - A2 y'' + B0 u
    a = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [-model.a0, -model.a1, -model.a2]])
    b = np.array([0.0, 0.0, model.b0])
    return a, b


def zoh(a: np.ndarray, b: np.ndarray, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation x+ = Ad x + Bd u over dt_s (augmented expm)."""
    from scipy.linalg import expm

    n = len(a)
    m = np.zeros((n + 1, n + 1))
    m[:n, :n], m[:n, n] = a, b
    # expm([[A, b], [0, 0]] dt) = [[Ad, Bd], [0, 1]]: Ad = e^(A dt), Bd = int_0^dt e^(A s) ds b
    e = expm(m * dt_s)
    return e[:n, :n], e[:n, n]


def prediction_matrices(model: ClosedLoopModel, frame_period_s: float, lead_s: float,
                        n_out: int, n_moves: int) -> tuple[int, np.ndarray, np.ndarray]:
    """(k0, F, G): the response at capture times t + k T, k = k0 .. k0 + n_out - 1, is
    F x + G u for the state x when the next goal acts (t + lead_s) and goals u_0..u_{M-1}
    (one per frame, the last one held)."""
    a, b = state_space(model)
    ad, bd = zoh(a, b, frame_period_s)
    # the first capture a goal sent now can influence is at least one frame ahead
    k0 = max(1, horizon_steps(lead_s, 1.0 / frame_period_s))
    # goal j acts from t + lead_s + j T; capture k0 + j comes `phase` after that
    phase = k0 * frame_period_s - lead_s
    ap, bp = zoh(a, b, phase) if phase > 0 else (np.eye(3), np.zeros(3))
    f = np.zeros((n_out, 3))
    g = np.zeros((n_out, n_moves))
    sx = np.eye(3)                                  # state at switch j: sx @ x + su @ u
    su = np.zeros((3, n_moves))
    for j in range(n_out):
        uj = min(j, n_moves - 1)                    # the last move is held
        # y_{k0+j} = c (Ap x_j + bp u_j),  x_j = sx x + su u,  c = [1, 0, 0]
        f[j] = (ap @ sx)[0]
        g[j] = (ap @ su)[0]
        g[j, uj] += bp[0]
        # x_{j+1} = Ad x_j + Bd u_j
        su = ad @ su
        su[:, uj] += bd
        sx = ad @ sx
    return k0, f, g


@dataclass
class JointMPC:
    """Receding-horizon goals for one joint over its internal servo model (eq. MPC)."""

    model: ClosedLoopModel
    frame_period_s: float
    bounds_rad: tuple[float, float]
    lead_s: float | None = None
    """Capture to goal acting (s); None: the model's camera delay tau_d."""
    n_out: int = 14
    n_moves: int = 5
    move_weight: float = 0.5
    """lam of eq. MPC (tuned on seeds 1000-1002; smooths goals against prediction noise)."""
    state: np.ndarray | None = field(default=None, init=False)
    last_goal: float | None = field(default=None, init=False)

    def __post_init__(self):
        if self.lead_s is None:
            self.lead_s = self.model.delay_s
        self.k0, self.f, self.g = prediction_matrices(
            self.model, self.frame_period_s, self.lead_s, self.n_out, self.n_moves)
        self.ad, self.bd = zoh(*state_space(self.model), self.frame_period_s)
        d = np.eye(self.n_moves) - np.eye(self.n_moves, k=-1)      # u_j - u_{j-1}
        # eq. MPC as one least-squares system |lhs u - rhs|^2:
        #   lhs = [G; sqrt(lam) D],  rhs = [clip(r) - F x; sqrt(lam) (u_prev, 0, ..., 0)]
        self.lhs = np.vstack([self.g, np.sqrt(self.move_weight) * d])

    @property
    def horizons(self) -> range:
        """Frames ahead whose predicted joint value the optimisation uses."""
        return range(self.k0, self.k0 + self.n_out)

    def goal(self, reference_rad: np.ndarray, now_rad: float) -> float:
        """Next goal from the joint reference at self.horizons (now_rad: the joint value for
        the latest measured base, which starts the internal model at rest)."""
        from scipy.optimize import lsq_linear

        if self.state is None:
            self.state = np.array([now_rad, 0.0, 0.0])
            self.last_goal = now_rad
        else:
            # x_{k+1} = Ad x_k + Bd u_sent: the internal model advanced by the goal sent
            self.state = self.ad @ self.state + self.bd * self.last_goal
        r = np.clip(reference_rad, *self.bounds_rad)
        rhs = np.concatenate([r - self.f @ self.state,
                              np.sqrt(self.move_weight) * np.r_[self.last_goal,
                                                                np.zeros(self.n_moves - 1)]])
        # u* = argmin_u |lhs u - rhs|^2  s.t.  u_lo <= u_j <= u_hi  (bounded-variable LS)
        u = lsq_linear(self.lhs, rhs, bounds=self.bounds_rad, method="bvls").x
        self.last_goal = float(u[0])
        return self.last_goal


class MPCShaper:
    """--mpc: both joints by JointMPC over the predicted base trajectory (the
    GoalShaper of stabilizer.control.loop). Keeps the internal servo models between frames.
    The lead (capture to goal acting) is the extension model's camera delay tau_d
    (docs/reference.md §2) unless given; the references are the IK of `arm`, the loop's
    kinematics (--arm-calibration). The joint bounds are the motor ranges the loop clamps to
    (stabilizer.arm.kinematics.clamp_goal), whatever the build."""

    def __init__(self, pan_model: ClosedLoopModel, ext_model: ClosedLoopModel,
                 frame_period_s: float, lead_s: float | None = None, n_out: int = 14,
                 n_moves: int = 5,
                 move_weight: float = 0.5, arm: ArmModel = NOMINAL_ARM):
        self.arm = arm
        lead_s = ext_model.delay_s if lead_s is None else lead_s
        kw = dict(lead_s=lead_s, n_out=n_out, n_moves=n_moves, move_weight=move_weight)
        self.pan = JointMPC(pan_model, frame_period_s, PAN_RANGE_RAD, **kw)
        self.ext = JointMPC(ext_model, frame_period_s, EXT_MOTOR_RANGE_RAD, **kw)

    def shape(self, predicted_base_xy_m: Callable[[int], np.ndarray], target_xy_m: np.ndarray,
              previous_pan_rad: float, horizon: Horizon) -> JointGoal:
        """MPC goals for both joints from the predicted base at the horizons they need (its
        own k0 .. k0 + n_out - 1; the loop's horizon is not used)."""
        goal_for = self.arm.goal_for
        now = goal_for(predicted_base_xy_m(0), target_xy_m, previous_pan_rad)
        goals = [goal_for(predicted_base_xy_m(k), target_xy_m, previous_pan_rad)
                 for k in self.pan.horizons]
        pan = self.pan.goal(np.array([g.pan_rad for g in goals]), now.pan_rad)
        ext = self.ext.goal(np.array([g.ext_motor_rad for g in goals]), now.ext_motor_rad)
        return JointGoal(pan, ext)
