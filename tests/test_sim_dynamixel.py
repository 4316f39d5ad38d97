"""SimDynamixel: control table semantics, calibration against Table 2, faults."""

import math

import control
import numpy as np
import pytest

from sim.dynamixel import MX28, MX64, ControlTableError, SimDynamixel
from stabilizer.dynamixel.control_table import ERR_OVERHEATING, ERR_OVERLOAD, RAD_PER_TICK
from sysid import paper


def test_model_numbers_and_defaults():
    pan, ext = SimDynamixel(MX64), SimDynamixel(MX28)
    assert pan.read(0, 2) == 311 and ext.read(0, 2) == 30
    assert pan["position_p_gain"] == 850 and pan["return_delay_time"] == 250
    assert pan["baud_rate"] == 1 and pan["torque_enable"] == 0


def test_control_table_rejections():
    s = SimDynamixel(MX64)
    with pytest.raises(ControlTableError, match="no control-table item"):
        s.read(5, 1)
    with pytest.raises(ControlTableError, match="has 4 bytes"):
        s.read(132, 2)
    with pytest.raises(ControlTableError, match="read-only"):
        s.write(132, 4, 0)
    s.write(64, 1, 1)
    with pytest.raises(ControlTableError, match="locked"):
        s.write(8, 1, 3)
    with pytest.raises(ControlTableError, match="out of range"):
        s.write(84, 2, 70000)


def test_goal_clamped_to_position_limits_and_encoder_quantised():
    s = SimDynamixel(MX64, theta0_rad=1000 * RAD_PER_TICK)
    s["min_position_limit"], s["max_position_limit"] = 900, 1100
    s["torque_enable"] = 1
    s["goal_position"] = 5000
    assert s["goal_position"] == 1100
    s.theta = 1000.4 * RAD_PER_TICK
    assert s["present_position"] == 1000
    s.theta = 1000.6 * RAD_PER_TICK
    assert s["present_position"] == 1001


@pytest.mark.parametrize("model", [MX64, MX28], ids=lambda m: m.name)
def test_calibrated_closed_loop_is_table2(model):
    """The linear part equals docs/reference.md's fitted polynomial, and the simulated shaft
    (P loop on the quantised encoder, exact discretisation at 1 ms) reproduces Table 2."""
    np.testing.assert_allclose(model.closed_loop_den()[1:], paper.TABLE2[model.name], rtol=1e-9)
    amp_ticks = 130 if model is MX64 else 652
    s = SimDynamixel(model, theta0_rad=2048 * RAD_PER_TICK)
    s["torque_enable"] = 1
    s["goal_position"] = 2048 + amp_ticks
    t = np.arange(3000) * 1e-3
    y = np.empty(len(t))
    for i in range(len(t)):
        s.step(1e-3)
        y[i] = (s.theta / RAD_PER_TICK - 2048) / amp_ticks
    info = control.step_info(y, t + 1e-3)
    row = paper.TABLE2_STEPS[model.name]
    rise, settle, overshoot, peak = (row[k] for k in paper.STEP_INFO_FIELDS[:4])
    assert info["RiseTime"] == pytest.approx(rise, rel=0.05)
    assert info["SettlingTime"] == pytest.approx(settle, rel=0.05)
    assert info["PeakTime"] == pytest.approx(peak, rel=0.05)
    assert abs(info["Overshoot"] - overshoot) < 1.5


@pytest.mark.parametrize("model", [MX64, MX28], ids=lambda m: m.name)
def test_drive_torque_speed_line_matches_datasheet(model):
    """Stalled: torque -> stall torque; free with a huge error: speed -> no-load speed."""
    s = SimDynamixel(model, hard_stops_rad=(-1e-9, 1e-9))
    s["torque_enable"] = 1
    s["goal_position"] = 4000
    for _ in range(300):
        s.step(1e-3)
    assert s.torque == pytest.approx(model.stall_torque_Nm, rel=0.01)
    free = SimDynamixel(model)
    free["torque_enable"] = 1
    free["goal_position"] = 10**6
    for _ in range(800):
        free.step(1e-3)
    assert free.omega == pytest.approx(model.no_load_speed_rad_s, rel=0.02)


def test_profile_velocity_limits_reference_speed():
    s = SimDynamixel(MX28)
    s["torque_enable"] = 1
    s["profile_velocity"] = 125                  # ~3.0 rad/s
    s["goal_position"] = round(2.0 / RAD_PER_TICK)
    speeds = []
    for _ in range(600):
        s.step(1e-3)
        speeds.append(s.omega)
    assert max(speeds) == pytest.approx(125 * 0.229 * 2 * math.pi / 60, rel=0.05)


def test_overload_trips_torque_off():
    s = SimDynamixel(MX28, hard_stops_rad=(-1e-9, 1e-9))
    s["torque_enable"] = 1
    s["goal_position"] = 4000
    for _ in range(1200):
        s.step(1e-3)
    assert s["hardware_error_status"] & ERR_OVERLOAD
    assert s["torque_enable"] == 0
    with pytest.raises(ControlTableError, match="reboot"):
        s["torque_enable"] = 1
    s.reboot()
    s["torque_enable"] = 1


def test_overheating_with_a_fast_thermal_model():
    from dataclasses import replace

    hot = replace(MX64, thermal_time_s=0.5)
    s = SimDynamixel(hot, hard_stops_rad=(-1e-9, 1e-9))
    s["torque_enable"] = 1
    s["goal_position"] = 300                     # saturating error below overload time
    peak = 0
    for _ in range(900):
        s.step(1e-3)
        peak = max(peak, s["present_temperature"])
    assert s["hardware_error_status"] & ERR_OVERHEATING
    assert s["torque_enable"] == 0 and peak >= 80


def test_present_current_units():
    pan, ext = SimDynamixel(MX64), SimDynamixel(MX28)
    pan.torque = ext.torque = -1.0
    amps = -1.0 / MX64.torque_constant_Nm_A
    raw = pan["present_current"]
    assert (raw - 65536 if raw > 32767 else raw) == round(amps / 3.36e-3)
    raw = ext["present_current"]
    assert (raw - 65536 if raw > 32767 else raw) == -400       # 0.1 % of 2.5 N m
