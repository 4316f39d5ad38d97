"""Lag-aware goals: inverting the closed-loop servo model makes the servo (simulated with
python-control) track a known trajectory far better than sending the trajectory itself."""

from __future__ import annotations

import control
import numpy as np
import pytest

from predict.paper import PAPER_RATE_HZ
from stabilizer.arm.kinematics import START_PAN_RAD, start_end_effector
from stabilizer.control.loop import Horizon
from stabilizer.control.preview import (
    EXT_MODEL,
    PAN_MODEL,
    LagAwareShaper,
    inverse_goal,
    servo_model,
)
from sysid.model_file import ModelFileError, model_file_from_dict
from sysid.paper import TABLE2


def test_model_file_coefficients_and_group_delays():
    a2, a1, a0 = TABLE2["MX-64"]   # a file of the pan's model, scaled by 2
    m = servo_model(model_file_from_dict({"num": [2 * a0], "den": [2, 2 * a2, 2 * a1, 2 * a0],
                                          "delay_s": 0.05}))
    assert (m.b0, m.a0, m.a1, m.a2, m.delay_s) == pytest.approx(
        (PAN_MODEL.b0, PAN_MODEL.a0, PAN_MODEL.a1, PAN_MODEL.a2, 0.05))
    # low-frequency group delay A1/A0 ~ 0.12 s (pan), 0.23 s (extension)
    assert PAN_MODEL.group_delay_s == pytest.approx(0.116, abs=0.001)
    assert EXT_MODEL.group_delay_s == pytest.approx(0.233, abs=0.001)
    with pytest.raises(ModelFileError):
        model_file_from_dict({"num": [1, 2], "den": [1, 2, 3]}).all_pole()
    with pytest.raises(ModelFileError):
        model_file_from_dict({"den": [1, 2]})


@pytest.mark.parametrize("model", [PAN_MODEL, EXT_MODEL])
def test_inverse_goal_makes_the_servo_arrive_on_time(model):
    dt, fine = 1 / PAPER_RATE_HZ, 20
    q = lambda t: 0.3 * np.sin(2 * np.pi * 0.6 * t) + 0.1 * np.sin(2 * np.pi * 0.25 * t)  # noqa
    ticks = np.arange(0, 20, dt)
    plain = q(ticks + dt / 2)                                # ZOH half-sample lead for both
    shaped = np.array([inverse_goal(q(np.array([t - dt, t, t + dt]) + dt / 2), dt, model)
                       for t in ticks])
    sys = control.tf([model.b0], [1, model.a2, model.a1, model.a0])
    t_fine = np.arange(len(ticks) * fine) * dt / fine
    errs = []
    for u in (plain, shaped):
        y = control.forced_response(sys, t_fine, np.repeat(u, fine)).outputs
        keep = t_fine > 3
        errs.append(np.sqrt(np.mean((y[keep] - q(t_fine[keep])) ** 2)))
    assert errs[1] < errs[0] / 5


def test_shaper_on_a_standing_base_is_plain_ik():
    base = np.array([0.01, 0.02])
    target = start_end_effector(base)
    shaper = LagAwareShaper(PAN_MODEL, EXT_MODEL, 1 / PAPER_RATE_HZ)
    goal = shaper.shape(lambda k: base, target, START_PAN_RAD, Horizon(2, 4))
    assert goal.pan_rad == pytest.approx(START_PAN_RAD)
    from stabilizer.arm.kinematics import START_EXT_MOTOR_RAD
    assert goal.ext_motor_rad == pytest.approx(START_EXT_MOTOR_RAD)
