"""SimBackend: Table 2 through the whole stack, bus timing, loads from the moving base,
determinism, interfaces."""

import math

import control
import numpy as np
import pytest

from predict.motion import series_motion
from sim.backend import SimConfig, make_sim
from sim.dynamixel import MX64
from sim.runs import run_step
from stabilizer.arm.kinematics import START_EXT_MOTOR_RAD, START_PAN_RAD
from stabilizer.interfaces import Actuators, FrameSource, JointGoal
from sysid.paper import STEP_INFO_FIELDS, TABLE2_STEPS

SERVO = {"pan": "MX-64", "extension": "MX-28"}


@pytest.mark.parametrize("joint, amp", [(j, TABLE2_STEPS[s]["step_rad"]) for j, s in SERVO.items()])
def test_step_through_bus_and_world_matches_table2(joint, amp):
    """Fine (1 kHz) probe of the world's joint: Table 2 within 5 % / 1.5 pp. The quantised
    encoder record is checked too, except the DoF-1 peak time (see the sim README)."""
    run = run_step(joint, amp, "encoder", 3.0, seed=0, rate_hz=1000)
    after = run.t_s >= 0.5
    t = run.t_s[after] - 0.5
    row = TABLE2_STEPS[SERVO[joint]]
    rise, settle, overshoot, peak = (row[k] for k in STEP_INFO_FIELDS[:4])
    for y, check_peak in ((run.y_shaft, True), (run.y, joint != "pan")):
        info = control.step_info(y[after] / amp, t)
        assert info["RiseTime"] == pytest.approx(rise, rel=0.05)
        assert info["SettlingTime"] == pytest.approx(settle, rel=0.05)
        assert abs(info["Overshoot"] - overshoot) < 1.5
        if check_peak:
            assert info["PeakTime"] == pytest.approx(peak, rel=0.05)


def test_goal_waits_for_bus_tick_then_latency():
    sim = make_sim(SimConfig(motion="none", camera="ideal", duration_s=1.0))
    sim.advance_to(0.105)                        # between ticks (0.10, 0.12)
    sim.arm.send(JointGoal(START_PAN_RAD + 0.1, START_EXT_MOTOR_RAD))
    sim.advance_to(0.1205)
    assert sim.pan["goal_position"] == 3072      # not yet: written at 0.120 + 1 ms
    sim.advance_to(0.1215)
    assert sim.pan["goal_position"] == 3072 + round(0.1 / (2 * math.pi / 4096))
    s = sim.arm.read()
    assert s.t_s == pytest.approx(0.121) and s.fault is None


def test_constant_base_acceleration_deflects_pan_as_newton_says():
    """Base accelerating at a along +x, arm along +y: the P loop settles at
    (m_link L/2 + m_slide d3) a / Kp (inertial load of the links in the base frame)."""
    a = 2.0
    t = np.linspace(0, 1.0, 400)
    motion = series_motion(t, np.column_stack([0.5 * a * t ** 2, 0 * t]))
    sim = make_sim(SimConfig(motion=motion, camera="ideal", duration_s=1.0))
    sim.advance_to(0.9)
    expected = (0.25 * 0.225 + 0.15 * 0.39) * a / MX64.kp_Nm_per_rad
    assert sim.truth.pan_rad[sim.truth.n - 1] - START_PAN_RAD == pytest.approx(expected,
                                                                               rel=0.06)


def test_interfaces_and_oracle():
    sim = make_sim(SimConfig(camera="ideal", duration_s=2.0, seed=3))
    camera: FrameSource = sim.camera             # checked structurally by the type checker
    arm: Actuators = sim.arm
    assert callable(camera.frames) and all(callable(getattr(arm, m))
                                           for m in ("send", "read", "close"))
    frames = list(sim.camera.frames())
    assert len(frames) == pytest.approx(2.0 * 26, abs=1)
    assert np.allclose(np.diff([f.t_s for f in frames]), 1 / 26)
    last = frames[-1]
    assert sim.t_s == pytest.approx(last.t_s + sim.cfg.camera_latency_s, abs=1e-3)
    np.testing.assert_allclose(last.observation.base_xy_m, sim.base_true_m(last.t_s),
                               atol=5 * sim.cfg.ideal_noise_m)
    assert list(sim.camera.frames()) == []                  # time only runs forward
    future = sim.base_true_m(sim.t_s + 0.5)
    assert future.shape == (2,)
    reach = np.hypot(*(sim.ee_true_m() - sim.base_true_m(sim.t_s)))
    assert reach == pytest.approx(0.57, abs=2e-3)            # motors hold the start pose


def test_same_seed_same_run_other_seed_differs():
    def trace(seed):
        sim = make_sim(SimConfig(camera="ideal", duration_s=1.5, seed=seed))
        return np.array([np.r_[f.observation.base_xy_m, f.observation.ee_xy_m]
                         for f in sim.camera.frames()])
    a, b, c = trace(5), trace(5), trace(6)
    assert np.array_equal(a, b)
    assert not np.allclose(a, c)


def test_non_finite_goal_rejected_at_send():
    sim = make_sim(SimConfig(motion="none", camera="ideal", duration_s=1.0))
    with pytest.raises(ValueError, match="finite"):
        sim.arm.send(JointGoal(float("nan"), 0.5))


def test_bad_config_is_rejected():
    with pytest.raises(ValueError, match="physics step"):
        SimConfig(physics_dt_s=0.002)
    with pytest.raises(ValueError, match="camera"):
        SimConfig(camera="fisheye")
