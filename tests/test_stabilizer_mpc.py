"""Model-predictive goals: the prediction matrices against python-control's simulation of the
servo model, the bounds, tracking on a known trajectory, and the closed loop on the sim."""

from __future__ import annotations

import control
import numpy as np
import pytest

from predict.paper import PAPER_RATE_HZ
from stabilizer.arm.kinematics import EXT_MOTOR_RANGE_RAD, START_EXT_MOTOR_RAD, START_PAN_RAD
from stabilizer.control.loop import Horizon
from stabilizer.control.mpc import JointMPC, MPCShaper, prediction_matrices
from stabilizer.control.preview import EXT_MODEL, PAN_MODEL, LagAwareShaper


@pytest.mark.parametrize("model", [PAN_MODEL, EXT_MODEL])
def test_prediction_matrices_match_python_control(model):
    period, lead, n_out, n_moves = 0.04, 0.09, 10, 4
    k0, f, g = prediction_matrices(model, period, lead, n_out, n_moves)
    assert k0 == 3
    x0 = np.array([0.2, -1.0, 5.0])                       # (y, y', y'') when u_0 acts
    u = np.array([0.5, -0.3, 0.8, 0.1])
    # python-control: state-space in the same coordinates, inputs switching every period
    a = [[0, 1, 0], [0, 0, 1], [-model.a0, -model.a1, -model.a2]]
    sys = control.ss(a, [[0], [0], [model.b0]], [[1, 0, 0]], [[0]])
    dt = 1e-4
    t = np.arange(0, (n_out + 1) * period, dt)
    step = np.minimum(np.floor(t / period + 1e-9).astype(int), n_moves - 1)
    y = control.forced_response(sys, t, u[step], X0=x0).outputs
    at = k0 * period - lead + period * np.arange(n_out)   # capture times after u_0 acts
    expected = y[np.rint(at / dt).astype(int)]
    assert f @ x0 + g @ u == pytest.approx(expected, abs=2e-3)


def test_goals_stay_in_bounds_and_follow_a_reachable_trajectory():
    period = 1 / PAPER_RATE_HZ
    mpc = JointMPC(EXT_MODEL, period, EXT_MOTOR_RANGE_RAD)
    q = lambda t: START_EXT_MOTOR_RAD + 0.4 * np.sin(2 * np.pi * 0.5 * t)  # noqa: E731
    ticks = np.arange(0, 12, period)
    goals = np.array([mpc.goal(q(t + period * np.array(list(mpc.horizons))), q(t))
                      for t in ticks])
    assert np.all((goals >= EXT_MOTOR_RANGE_RAD[0]) & (goals <= EXT_MOTOR_RANGE_RAD[1]))
    # simulate the servo: goal of the frame captured at t acts from t + lead
    sys = control.tf([EXT_MODEL.b0], [1, EXT_MODEL.a2, EXT_MODEL.a1, EXT_MODEL.a0])
    fine = 1e-3
    t_fine = np.arange(0, ticks[-1], fine)
    idx = np.clip(np.floor((t_fine - mpc.lead_s) / period).astype(int), 0, len(goals) - 1)
    u_mpc = np.where(t_fine >= mpc.lead_s, goals[idx], q(0))
    u_plain = np.where(t_fine >= mpc.lead_s, q(ticks[idx]), q(0))
    keep = t_fine > 3
    rms = []
    for u in (u_mpc, u_plain):
        y = q(0) + control.forced_response(sys, t_fine, u - q(0)).outputs  # at rest at q(0)
        rms.append(np.sqrt(np.mean((y[keep] - q(t_fine[keep])) ** 2)))
    assert rms[0] < rms[1] / 5


def test_a_reference_beyond_the_limit_pins_the_goal_at_the_limit():
    mpc = JointMPC(EXT_MODEL, 1 / PAPER_RATE_HZ, EXT_MOTOR_RANGE_RAD)
    hi = EXT_MOTOR_RANGE_RAD[1]
    for _ in range(60):
        g = mpc.goal(np.full(mpc.n_out, hi + 1.0), hi - 0.2)
    assert g == pytest.approx(hi)
    assert mpc.state[0] == pytest.approx(hi, abs=1e-3)


def test_shaper_on_a_standing_base_holds_the_start_pose():
    from stabilizer.arm.kinematics import start_end_effector
    base = np.array([0.01, -0.02])
    target = start_end_effector(base)
    shaper = MPCShaper(PAN_MODEL, EXT_MODEL, 1 / PAPER_RATE_HZ)
    for _ in range(5):
        goal = shaper.shape(lambda k: base, target, START_PAN_RAD, Horizon(2, 2))
    assert goal.pan_rad == pytest.approx(START_PAN_RAD, abs=1e-9)
    assert goal.ext_motor_rad == pytest.approx(START_EXT_MOTOR_RAD, abs=1e-9)


def test_closed_loop_with_the_oracle_beats_the_inverse_preview():
    """On the simulator with the true future base, MPC goals leave less error than the
    second-order model inversion (seeded, ideal camera, 30 s)."""
    from stabilizer.app.backends import BackendOptions, make_backend
    from stabilizer.control.loop import LoopConfig, run_loop
    from stabilizer.control.metrics import table4
    from stabilizer.control.predictor_choice import OraclePredictor

    means = {}
    for name in ("preview", "mpc"):
        b = make_backend(BackendOptions(camera="ideal", seed=1001, duration_s=30.0))
        shaper = (MPCShaper(PAN_MODEL, EXT_MODEL, b.frame_period_s) if name == "mpc" else
                  LagAwareShaper(PAN_MODEL, EXT_MODEL, b.frame_period_s))
        log = run_loop(b.frames(), b.tracker, OraclePredictor(b.base_true_m, b.frame_period_s),
                       b.arm, LoopConfig(Horizon(4, 6), shaper=shaper), say=None)
        b.arm.close()
        m = table4(np.c_[log.column("err_dx"), log.column("err_dy")])
        means[name] = (m["mean_abs_dx_cm"], m["mean_abs_dy_cm"])
    assert means["mpc"][0] < 0.95 * means["preview"][0]
    assert means["mpc"][1] < means["preview"][1]


def test_lead_is_the_extension_models_camera_delay():
    """The goal chosen from a frame acts tau_d after its capture (the model's delay_s): the
    first frame it can influence is ceil(tau_d / T) ahead, at least one."""
    from dataclasses import replace

    shaper = MPCShaper(PAN_MODEL, EXT_MODEL, 1 / PAPER_RATE_HZ)
    assert shaper.pan.lead_s == shaper.ext.lead_s == EXT_MODEL.delay_s
    assert shaper.ext.k0 == shaper.pan.k0 == 2            # tau_d 76.48 ms x 26 Hz = 1.99 frames
    assert MPCShaper(PAN_MODEL, replace(EXT_MODEL, delay_s=0.1), 1 / PAPER_RATE_HZ).ext.k0 == 3
    assert MPCShaper(PAN_MODEL, replace(EXT_MODEL, delay_s=0.0), 1 / PAPER_RATE_HZ).ext.k0 == 1
