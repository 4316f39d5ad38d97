"""The wearable arm's build calibration: the planar model against paper
Table 1 (kincal's pan + extension chain) and eq. 1, recovery of seeded builds (sim.as_built,
independent truth), identifiability, the file `stabilize --arm-calibration` reads, and the
as-built simulator's geometry."""

from __future__ import annotations

import json

import numpy as np
import pytest

from clikit import BadInput, FailedCheck
from sim.as_built import AsBuilt, as_built, backlash, distorted_plane, tag_positions
from sim.backend import SimConfig, make_sim
from stabilizer.arm import kinematics as kin
from stabilizer.arm.calibration import (
    FORMAT,
    MEASURED_ON_PART,
    StillPoses,
    calibrate_arm,
    load_arm_calibration,
    monte_carlo,
    report,
)
from stabilizer.arm.model import (
    NOMINAL_ARM,
    NOMINAL_PARAMS,
    PARAM_NAMES,
    ArmModel,
    end_effector_jacobian,
    end_effector_m,
    tag_offset_jacobian,
    tag_offset_m,
)
from stabilizer.arm.pose_sweep import sweep_poses
from sysid.kincal.chain import fk
from sysid.kincal.dh import build_chain
from sysid.kincal.robots import WEARABLE_PAN_EXT


def true_params(built: AsBuilt) -> np.ndarray:
    """A seeded build in the model's parameter order."""
    d = built.as_dict()
    return np.array([d["base_tag_x_m"], d["base_tag_y_m"], d["pan_offset_rad"], d["ext_zero_m"],
                     d["pinion_radius_m"], 0.0, d["ee_tag_lateral_m"]])


def synthetic_sweep(params: np.ndarray, n: int, noise_m: float, seed: int) -> StillPoses:
    """Tags of a sweep through the model itself with Gaussian tag noise (no simulator)."""
    q = sweep_poses(n, seed)
    rng = np.random.default_rng(seed + 1)
    base = np.array([0.01, -0.02]) + rng.normal(0, noise_m, (n, 2))
    ee = base + tag_offset_m(params, q[:, 0], q[:, 1]) + rng.normal(0, noise_m, (n, 2))
    true_ee = end_effector_m(params, np.array([0.01, -0.02]), q[:, 0], q[:, 1])
    return StillPoses(q[:, 0], q[:, 1], base, ee, np.full(n, 5), true_ee)


def test_nominal_model_is_paper_table1_and_eq1():
    q = sweep_poses(25, 3)
    d3_mm = (kin.EXTENSION_RANGE_M[0] + kin.PINION_RADIUS_M * q[:, 1]) * 1e3
    chain = build_chain(WEARABLE_PAN_EXT, base=False, tool=False)
    table1 = fk(chain, chain.nominal, np.c_[q[:, 0], d3_mm])[:, :2] * 1e-3
    ours = end_effector_m(NOMINAL_PARAMS, np.zeros(2), q[:, 0], q[:, 1])
    np.testing.assert_allclose(ours, table1, atol=1e-12)
    rng = np.random.default_rng(0)
    for _ in range(20):
        base, target = rng.normal(0, 0.05, 2), rng.normal([0, 0.55], 0.05)
        prev = float(rng.uniform(0.5, 2.5))
        assert NOMINAL_ARM.goal_for(base, target, prev) == kin.goal_for(base, target, prev)
        np.testing.assert_array_equal(NOMINAL_ARM.start_end_effector(base),
                                      kin.start_end_effector(base))


def test_jacobians_match_differences():
    p = true_params(as_built(4)) + np.array([0, 0, 0, 0, 0, 0.001, -0.002])
    q = sweep_poses(7, 1)
    ee = lambda params, pan, ext: end_effector_m(params, np.zeros(2), pan, ext)  # noqa: E731
    for analytic, forward in ((tag_offset_jacobian, tag_offset_m),
                              (end_effector_jacobian, ee)):
        j = analytic(p, q[:, 0], q[:, 1])
        for i in range(len(p)):
            d = np.zeros(len(p))
            d[i] = 1e-7
            num = (forward(p + d, q[:, 0], q[:, 1]) - forward(p - d, q[:, 0], q[:, 1])) / 2e-7
            np.testing.assert_allclose(j[:, :, i], num, atol=1e-7)


def test_ik_lands_the_true_end_effector_and_tags_give_it_back():
    p = true_params(as_built(2)) + np.array([0, 0, 0, 0, 0, 0.0015, -0.001])
    arm = ArmModel(p)
    base_tag, target = np.array([0.02, -0.01]), np.array([0.05, 0.58])
    goal = arm.goal_for(base_tag, target)
    np.testing.assert_allclose(end_effector_m(p, base_tag, goal.pan_rad, goal.ext_motor_rad),
                               target, atol=1e-12)
    ee_tag = base_tag + tag_offset_m(p, goal.pan_rad, goal.ext_motor_rad)
    np.testing.assert_allclose(arm.end_effector_from_tags(ee_tag, base_tag), target, atol=1e-12)


@pytest.mark.parametrize("seed", range(5))
def test_recovers_seeded_build(seed):
    truth = true_params(as_built(seed))
    cal = calibrate_arm(synthetic_sweep(truth, 40, 1e-4, seed))
    assert set(cal.unidentifiable) == set(MEASURED_ON_PART)
    idx = [PARAM_NAMES.index(n) for n in cal.identifiable]
    assert np.all(np.abs(cal.params[idx] - truth[idx]) < 4.5 * cal.std[idx])
    q = sweep_poses(30, seed + 50)
    err = np.linalg.norm(end_effector_m(cal.params, np.zeros(2), q[:, 0], q[:, 1])
                         - end_effector_m(truth, np.zeros(2), q[:, 0], q[:, 1]), axis=1)
    nominal = np.linalg.norm(end_effector_m(NOMINAL_PARAMS, np.zeros(2), q[:, 0], q[:, 1])
                             - end_effector_m(truth, np.zeros(2), q[:, 0], q[:, 1]), axis=1)
    assert err.mean() < 0.1e-3 < 1e-3 < nominal.mean()


def test_standard_deviations_are_calibrated():
    truth = true_params(as_built(7))
    z = []
    for k in range(40):
        cal = calibrate_arm(synthetic_sweep(truth, 40, 1e-4, 100 + k))
        idx = [PARAM_NAMES.index(n) for n in cal.identifiable]
        z.append((cal.params[idx] - truth[idx]) / cal.std[idx])
    z = np.array(z)
    assert abs(z.mean()) < 0.2
    assert 0.75 < z.std() < 1.25


def test_monte_carlo_agrees_with_linearisation():
    truth = true_params(as_built(1))
    poses = synthetic_sweep(truth, 40, 1e-4, 9)
    cal = calibrate_arm(poses)
    mc = monte_carlo(cal, poses.pan_rad, poses.ext_motor_rad, draws=4000, seed=3)
    np.testing.assert_allclose(mc["u_m"], mc["u_linearised_m"], rtol=0.05)
    assert 1.85 < min(mc["k"]) and max(mc["k"]) < 2.1


def test_identifiability_names_the_confounded_tag_offsets():
    truth = true_params(as_built(3))
    poses = synthetic_sweep(truth, 40, 1e-4, 3)
    along = calibrate_arm(poses, fixed=("ee_tag_lateral_m",), required=())
    assert len(along.unidentifiable) == 2
    assert {"ext_zero_m", "ee_tag_along_m"} & set(along.unidentifiable)
    lateral = calibrate_arm(poses, fixed=("ee_tag_along_m",))
    pairs = {frozenset((a, b)) for a, b, _ in lateral.correlations()}
    assert frozenset(("pan_offset_rad", "ee_tag_lateral_m")) in pairs


def test_a_sweep_without_pan_motion_is_ill_conditioned():
    truth = true_params(as_built(0))
    poses = synthetic_sweep(truth, 30, 1e-4, 0)
    flat = StillPoses(np.full(30, kin.START_PAN_RAD), poses.ext_motor_rad, poses.base_tag_xy_m,
                      poses.base_tag_xy_m + tag_offset_m(truth, kin.START_PAN_RAD,
                                                         poses.ext_motor_rad), poses.frames)
    with pytest.raises(FailedCheck, match="does not identify"):
        calibrate_arm(flat)
    narrow = StillPoses(kin.START_PAN_RAD + 0.002 * (poses.pan_rad - kin.START_PAN_RAD),
                        poses.ext_motor_rad, poses.base_tag_xy_m, poses.ee_tag_xy_m,
                        poses.frames)
    with pytest.raises(FailedCheck, match="ill-conditioned"):
        calibrate_arm(narrow)
    with pytest.raises(BadInput, match="too few"):
        calibrate_arm(StillPoses(*(a[:3] for a in (poses.pan_rad, poses.ext_motor_rad,
                                                   poses.base_tag_xy_m, poses.ee_tag_xy_m,
                                                   poses.frames))))


def test_tags_of_another_arm_fail_the_fit_check():
    truth = true_params(as_built(0))
    truth[4] *= 1.3                                   # a 30 % larger pinion than any build
    poses = synthetic_sweep(truth, 30, 1e-4, 0)
    wrong = StillPoses(poses.pan_rad, poses.ext_motor_rad, poses.base_tag_xy_m,
                       poses.ee_tag_xy_m + 0.004 * np.sin(7 * poses.pan_rad)[:, None],
                       poses.frames)
    with pytest.raises(FailedCheck, match="miss the fitted arm"):
        calibrate_arm(wrong)


def test_calibration_file_round_trip_and_refusals(tmp_path):
    truth = true_params(as_built(5))
    poses = synthetic_sweep(truth, 40, 1e-4, 5)
    cal = calibrate_arm(poses)
    doc = report(cal, poses, "synthetic", None)
    # the base tag carries 0.1 mm noise per axis: 0.125 mm mean is the floor
    assert doc["truth"]["calibrated_mean_mm"] < 0.2 < 1.0 < doc["truth"]["nominal_mean_mm"]
    good = tmp_path / "arm.json"
    good.write_text(json.dumps(doc))
    np.testing.assert_array_equal(load_arm_calibration(good).params, cal.params)
    for name, change in (("format", {"format": "kincal-calibration/1"}),
                         ("radius", {"params": [*cal.params[:4], 0.09, 0.0, 0.0]}),
                         ("offset", {"params": [0.05, *cal.params[1:]]}),
                         ("nan", {"params": [float("nan"), *cal.params[1:]]})):
        bad = tmp_path / f"{name}.json"
        bad.write_text(json.dumps({**doc, **change}))
        with pytest.raises(BadInput):
            load_arm_calibration(bad)
    (tmp_path / "junk.json").write_text("{")
    with pytest.raises(BadInput, match="not an arm calibration"):
        load_arm_calibration(tmp_path / "junk.json")
    assert doc["format"] == FORMAT


def test_backlash_is_a_dead_band():
    link = 0.0
    out = []
    for motor in (0.0, 1e-4, 5e-4, 3e-4, 0.0, -5e-4):
        link = backlash(link, motor, 4e-4)
        out.append(link)
    np.testing.assert_allclose(out, [0.0, 0.0, 3e-4, 3e-4, 2e-4, -3e-4], atol=1e-15)


def test_distortion_moves_points_radially_and_not_the_centre():
    cam = make_sim(SimConfig(motion="none", camera="ideal", duration_s=0.1)).camera.model
    h, k = cam.plane_to_px(), cam.camera_matrix
    centre = np.linalg.solve(h, [k[0][2], k[1][2], 1.0])
    centre = centre[:2] / centre[2]
    far = centre + np.array([[0.4, 0.0], [0.0, -0.3]])
    np.testing.assert_allclose(distorted_plane(centre, h, k, 0.02), [centre], atol=1e-12)
    moved = distorted_plane(far, h, k, 0.02) - far
    radial = far - centre
    assert np.all(np.sum(moved * radial, axis=1) > 0)          # barrel-out for k1 > 0
    assert np.allclose(moved[:, 0] * radial[:, 1] - moved[:, 1] * radial[:, 0], 0.0, atol=1e-12)
    np.testing.assert_array_equal(distorted_plane(far, h, k, 0.0), far)


def test_as_built_sim_geometry_is_the_seeded_truth():
    built = as_built(6)
    sim = make_sim(SimConfig(motion="none", camera="ideal", duration_s=1.0, ideal_noise_m=0.0,
                             as_built=built))
    frames = list(sim.camera.frames())
    pan = sim.pan.theta - sim_zero(sim, "pan")
    ext = sim.ext.theta - sim_zero(sim, "ext")
    p = true_params(built)
    base_tag = np.asarray(built.base_tag_xy_m)          # the pivot is at the plane origin
    np.testing.assert_allclose(sim.ee_true_m(), end_effector_m(p, base_tag, pan, ext),
                               atol=2e-6)
    obs = frames[-1].observation
    base_tag, ee_tag = tag_positions(built, np.zeros(2), sim.ee_true_m(),
                                     np.array([pan + built.pan_offset_rad]))
    h, k = sim.camera.model.plane_to_px(), sim.camera.model.camera_matrix
    np.testing.assert_allclose(obs.base_xy_m, distorted_plane(base_tag, h, k,
                                                              built.distortion_k1)[0], atol=1e-6)
    np.testing.assert_allclose(obs.ee_xy_m, distorted_plane(ee_tag, h, k,
                                                            built.distortion_k1)[0], atol=1e-5)
    assert np.linalg.norm(obs.ee_xy_m - sim.ee_true_m()) > 1e-4   # the camera sees the tag


def sim_zero(sim, joint: str) -> float:
    """Shaft angle of the joint's zero (the tick maps of stabilizer.dynamixel.control_table)."""
    from stabilizer.arm.joint_maps import EXT_MAP, PAN_MAP

    return (PAN_MAP if joint == "pan" else EXT_MAP).zero_shaft_rad


def test_a_zero_error_build_is_the_nominal_sim():
    zero = AsBuilt(0, 0.0, (0.0, 0.0), 0.0, kin.PINION_RADIUS_M, 0.0, 0.0, 0.0)
    runs = []
    for built in (None, zero):
        sim = make_sim(SimConfig(motion="ar", camera="ideal", duration_s=2.0, seed=4,
                                 as_built=built))
        obs = [f.observation for f in sim.camera.frames()]
        runs.append((np.array([o.ee_xy_m for o in obs]), sim.truth.ee_x[:sim.truth.n].copy()))
    np.testing.assert_array_equal(runs[0][0], runs[1][0])
    np.testing.assert_array_equal(runs[0][1], runs[1][1])


def test_the_oracle_base_is_the_base_tag_the_camera_shows():
    # The loop measures the base tag, not the pivot; the oracle must predict that. Truth: the
    # seeded build's tag offset, and the rendered frames through the AprilTag tracker (the
    # same wearer and seed on the drawing's arm takes out the tracker's own bias).
    from stabilizer.app.backends import BackendOptions, make_backend

    built = as_built(0)                                  # base tag (-2.2, +2.8) mm off
    seen, oracle = [], []
    for build in (0, None):
        backend = make_backend(BackendOptions(motion="none", seed=0, duration_s=0.6,
                                              as_built=build))
        seen.append(np.mean([backend.tracker.observe(f).base_xy_m for f in backend.frames()],
                            axis=0))
        oracle.append(backend.base_tag_true_m(0.3))
        pivot = backend.base_true_m(0.3)
    np.testing.assert_allclose(seen[0] - seen[1], oracle[0] - oracle[1], atol=1.5e-4)
    np.testing.assert_array_equal(oracle[1], pivot)      # the drawing's arm: the pivot
    np.testing.assert_allclose(oracle[0] - pivot, built.base_tag_xy_m,
                               atol=5e-4)                # + the lens distortion (<= 0.3 mm)
    drawing = make_sim(SimConfig(motion="ar", seed=3, camera="ideal", duration_s=1.0))
    for t in (0.0, 0.4, 2.5):                            # the future too
        np.testing.assert_array_equal(drawing.base_tag_true_m(t), drawing.base_true_m(t))


@pytest.mark.parametrize("kinematics", ["nominal", "true build"])
def test_oracle_loop_holds_the_true_end_effector_of_an_as_built_arm(kinematics, tmp_path,
                                                                     capsys):
    # A still wearer and a perfect predictor: the end-effector must stay where it started
    # (the simulator's true end-effector), whatever the kinematics; it moved by the tag
    # offset (2.7 / 2.9 mm) when the oracle fed the pivot in place of the base tag.
    from stabilizer.app.stabilize_cli import main as stabilize_main

    extra = []
    if kinematics == "true build":
        poses = synthetic_sweep(true_params(as_built(0)), 40, 1e-5, 0)
        doc = report(calibrate_arm(poses), poses, "synthetic", None)
        doc["params"] = true_params(as_built(0)).tolist()
        (tmp_path / "arm.json").write_text(json.dumps(doc))
        extra = ["--arm-calibration", str(tmp_path / "arm.json")]
    code = stabilize_main(["--as-built", "0", "--seed", "0", "--motion", "none", "--predict",
                           "oracle", "--duration", "3", "--json", *extra])
    out = json.loads(capsys.readouterr().out)
    assert code == 0 and out["error_source"] == "truth"
    assert out["mean_abs_dx_cm"] < 0.05 and out["mean_abs_dy_cm"] < 0.05
    if kinematics == "true build":
        assert out["target_error_mm"] < 0.6             # the lens distortion at the base tag
