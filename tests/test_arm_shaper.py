"""`--preview` and `--mpc` over the loop's kinematics: with the seeded build
as the `--arm-calibration` file their goals put the simulator's true end-effector on the
target; with the drawing's values in that file they are today's eq.-1 shapers, bit for bit."""

from __future__ import annotations

import json

import numpy as np
import pytest

from sim.as_built import as_built
from sim.backend import SimConfig, make_sim
from stabilizer.arm import kinematics as kin
from stabilizer.arm.calibration import FORMAT, load_arm_calibration
from stabilizer.arm.model import NOMINAL_PARAMS, PARAM_NAMES, end_effector_m
from stabilizer.control.loop import Horizon
from stabilizer.control.mpc import MPCShaper
from stabilizer.control.preview import EXT_MODEL, PAN_MODEL, LagAwareShaper, inverse_goal
from stabilizer.dynamixel.control_table import RAD_PER_TICK
from tests.test_arm_calibration import true_params

PERIOD_S = 1.0 / SimConfig().camera_rate_hz
TICK_AT_REACH_MM = RAD_PER_TICK * kin.motor_to_reach(kin.START_EXT_MOTOR_RAD) * 1e3
"""One pan encoder tick at the start pose's reach (0.87 mm): what a goal is rounded to."""


def calibration_file(path, params: np.ndarray):
    """A minimal `stabilize-calibrate --arm --save` file holding params, read back as the
    loop reads it."""
    path.write_text(json.dumps({"format": FORMAT, "params": np.asarray(params).tolist(),
                                "parameters": [{"name": n} for n in PARAM_NAMES]}))
    return load_arm_calibration(path)


def shaper(kind: str, arm):
    return (MPCShaper(PAN_MODEL, EXT_MODEL, PERIOD_S, arm=arm) if kind == "mpc"
            else LagAwareShaper(PAN_MODEL, EXT_MODEL, PERIOD_S, arm=arm))


@pytest.mark.parametrize("kind", ["preview", "mpc"])
@pytest.mark.parametrize("build", [2, 4])
def test_the_true_build_lands_the_true_end_effector_on_its_target(kind, build, tmp_path):
    # Truth: the simulator's end-effector (its as-built geometry, servos, backlash), the wearer
    # still, the base tag where the build puts it (no camera: the IK is under test).
    built = as_built(build)
    arms = {"true": calibration_file(tmp_path / "true.json", true_params(built)),
            "nominal": calibration_file(tmp_path / "nominal.json", NOMINAL_PARAMS)}
    miss_mm = {}
    for label, arm in arms.items():
        sim = make_sim(SimConfig(motion="none", camera="ideal", duration_s=4.0, as_built=built))
        tag = sim.base_true_m(0.0) + np.asarray(built.base_tag_xy_m)
        target = sim.ee_true_m() + np.array([0.03, -0.02])   # 3.6 cm from the start pose
        s, previous, seen = shaper(kind, arm), kin.START_PAN_RAD, []
        for k in range(int(4.0 / PERIOD_S)):
            goal = s.shape(lambda _k, b=tag: b, target, previous, Horizon(2, 2))
            sim.arm.send(goal)
            previous = goal.pan_rad
            sim.advance_to((k + 1) * PERIOD_S)
            if (k + 1) * PERIOD_S >= 3.0:                     # settled
                seen.append(sim.ee_true_m())
        miss_mm[label] = float(np.linalg.norm(np.mean(seen, axis=0) - target) * 1e3)
        if label == "true":   # the goal in the build's own geometry, no servo in between
            np.testing.assert_allclose(end_effector_m(true_params(built), tag, goal.pan_rad,
                                                      goal.ext_motor_rad), target, atol=1e-9)
    # within one pan tick at the reach (the goal's rounding to a tick, the servo's hunting;
    # measured 0.53 / 0.33 mm); the drawing misses by 4.8 / 3.3 mm
    assert miss_mm["true"] < TICK_AT_REACH_MM < 2.5 < miss_mm["nominal"], miss_mm


def today_preview(base, target, previous, horizon):
    """The --preview goal as it was before the kinematics became the shaper's: eq. 1."""
    def q(k, which):
        k = max(k, 1)
        return np.array([getattr(kin.goal_for(base(j), target, previous), which)
                         for j in (k - 1, k, k + 1)])
    return (inverse_goal(q(horizon.pan, "pan_rad"), PERIOD_S, PAN_MODEL),
            inverse_goal(q(horizon.ext, "ext_motor_rad"), PERIOD_S, EXT_MODEL))


def test_the_nominal_file_reproduces_todays_shapers_exactly(tmp_path):
    arm = calibration_file(tmp_path / "nominal.json", NOMINAL_PARAMS)
    assert arm.source != "nominal"                            # read from the file
    rng = np.random.default_rng(5)
    preview, mpc = shaper("preview", arm), shaper("mpc", arm)
    reference = MPCShaper(PAN_MODEL, EXT_MODEL, PERIOD_S)     # its JointMPCs fed eq. 1 below
    previous = kin.START_PAN_RAD
    for frame in range(60):
        drift = rng.normal(0, 0.01, 2)
        base = lambda k, d=drift, f=frame: d + 0.002 * np.array([np.sin(0.3 * (f + k)),  # noqa: E731
                                                                 np.cos(0.2 * (f + k))])
        target = np.array([0.0, 0.57]) + rng.normal(0, 0.02, 2)
        horizon = Horizon(int(rng.integers(0, 6)), int(rng.integers(0, 6)))
        g = preview.shape(base, target, previous, horizon)
        assert (g.pan_rad, g.ext_motor_rad) == today_preview(base, target, previous, horizon)
        g = mpc.shape(base, target, previous, horizon)
        now = kin.goal_for(base(0), target, previous)
        refs = [kin.goal_for(base(k), target, previous) for k in reference.pan.horizons]
        expected = (reference.pan.goal(np.array([r.pan_rad for r in refs]), now.pan_rad),
                    reference.ext.goal(np.array([r.ext_motor_rad for r in refs]),
                                       now.ext_motor_rad))
        assert (g.pan_rad, g.ext_motor_rad) == expected
        previous = g.pan_rad


@pytest.mark.parametrize("controller", ["--preview", "--mpc"])
def test_stabilize_runs_the_shapers_on_the_calibrated_build(controller, tmp_path, capsys):
    # End to end through the camera: the oracle wearer still; the loop's target is the true
    # start point and the true end-effector stays on it only with the build's kinematics.
    from stabilizer.app.stabilize_cli import main as stabilize_main

    calibration_file(tmp_path / "arm.json", true_params(as_built(0)))
    out = {}
    for label, extra in (("nominal", []), ("true", ["--arm-calibration", tmp_path / "arm.json"])):
        code = stabilize_main([str(a) for a in (
            "--as-built", 0, "--seed", 0, "--motion", "none", "--predict", "oracle",
            "--camera", "ideal", "--duration", 3, controller, "--json", *extra)])
        out[label] = json.loads(capsys.readouterr().out)
        assert code == 0 and out[label]["error_source"] == "truth"
        assert out[label][controller.lstrip("-")] is True
    assert out["true"]["arm_kinematics"] == str(tmp_path / "arm.json")
    # the lens distortion at the base tag (<= 0.3 mm) and the camera; the drawing: its tag
    # offset of (-2.2, +2.8) mm and more (measured 0.25 / 4.3 mm with either controller)
    assert out["true"]["target_error_mm"] < 0.6 < 2.0 < out["nominal"]["target_error_mm"]
