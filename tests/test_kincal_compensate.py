"""kincal feedforward compensation: on a synthetic as-built UR10 the corrected joints land on
the commanded points (measured on the synthetic truth)."""

import numpy as np

from sysid.kincal import robots
from sysid.kincal.chain_fit import calibrate
from sysid.kincal.compensation import compensate
from sysid.kincal.compiled_chain import compile_chain
from sysid.kincal.synth import as_built, measure, random_joints


def test_compensated_joints_land_on_the_commanded_points():
    robot = as_built(robots.UR10, 0)
    cal = calibrate(robots.UR10, measure(robot, random_joints(200, 6, 1), 0.02, 2))
    q_cmd = random_joints(100, 6, 3, span_rad=2.5)
    # commanded points: where the nominal model says q_cmd goes (in the measurement frame)
    target = cal.chain.base0[:3, :3] @ np.zeros(3) + robot.position(q_cmd) + [0.7, -0.4, 0.3]
    result = compensate(compile_chain(cal.chain, cal.params), q_cmd, target)
    assert result.miss_mm.max() < 1e-3
    landed = robot.position(result.q)
    assert np.linalg.norm(landed - target, axis=1).max() < 0.05
    before = np.linalg.norm(robot.position(q_cmd) - target, axis=1)
    assert before.min() > 0.5


def test_compensation_with_a_residual_model_is_a_fixed_point():
    robot = as_built(robots.UR10, 1)
    cal = calibrate(robots.UR10, measure(robot, random_joints(100, 6, 4), 0.02, 5))
    q = random_joints(10, 6, 6, span_rad=2.0)
    target = cal.predict(q) + 0.2

    def shift(qq):
        return 0.05 * np.sin(qq[:, :3])

    result = compensate(compile_chain(cal.chain, cal.params), q, target, shift)
    assert np.linalg.norm(cal.predict(result.q) + shift(result.q) - target, axis=1).max() < 1e-3
