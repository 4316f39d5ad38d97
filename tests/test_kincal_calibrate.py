"""kincal calibration: synthetic recovery with known truth, identifiability,
ill-conditioning, outliers, and a quick check on the real UR10 data."""

import numpy as np
import pytest

from sysid.kincal import robots
from sysid.kincal.chain import fk, fk_frames
from sysid.kincal.chain_fit import FitOptions, calibrate, errors_mm, rotation_residual_rad
from sysid.kincal.data import DataError, load_ipa, split
from sysid.kincal.lm_fit import CalibrationFailed
from sysid.kincal.synth import as_built, measure, random_joints

SERIES_B = "robot_accuracy/ipa/Series_B/measurements_joint_configurations.csv"


def _recover(seed, n=200, noise=0.02):
    robot = as_built(robots.UR10, seed)
    cal = calibrate(robots.UR10, measure(robot, random_joints(n, 6, 100 + seed), noise, 7 + seed))
    return robot, cal


def test_synthetic_recovery_errors_and_standardised_parameters():
    # +/-0.5 mm / 0.5 mrad errors, 200 poses, 0.02 mm noise: held-out error under 0.05 mm and
    # standardised errors of the identified parameters ~ N(0, 1) against the equivalent truth
    z = []
    for seed in range(3):
        robot, cal = _recover(seed)
        q_test = random_joints(300, 6, 50 + seed)
        assert errors_mm(cal.predict(q_test), robot.position(q_test))["mean_mm"] < 0.05
        # the truth in the same reduced parameterisation: noise-free fit, same fixed set, frame
        big = measure(robot, random_joints(1500, 6, 60 + seed), 0.0, 0)
        ref = calibrate(robots.UR10, big, FitOptions(reject_outliers=False,
                                                     fixed=cal.unidentifiable), cal.chain.base0)
        idx = [cal.chain.names.index(n) for n in cal.identifiable]
        z.extend((cal.params[idx] - ref.params[idx]) / cal.std[idx])
    z = np.array(z)
    assert abs(z.mean()) < 0.2
    assert 0.7 < z.std() < 1.3


def test_position_only_redundancies_are_named_and_fixed():
    _, cal = _recover(0, n=80)
    fixed = set(cal.unidentifiable)
    # d1 ~ base z, theta1 ~ base rz, offsets along the parallel axes 2-4 add up: one of each
    assert len(fixed & {"d1", "base_z"}) == 1
    assert len(fixed & {"theta1", "base_rz"}) == 1
    assert len(fixed & {"d2", "d3", "d4"}) == 2
    assert len(cal.identifiable) + len(cal.unidentifiable) == len(cal.chain.params)
    assert np.all(cal.std[[cal.chain.names.index(n) for n in fixed]] == 0)


def test_poor_excitation_fails_without_prior_and_fits_with_one():
    robot = as_built(robots.UR10, 5)
    q = np.array([0.3, -1.2, 1.4, -1.8, -1.5, 0.2]) + random_joints(60, 6, 8, span_rad=0.05)
    poses = measure(robot, q, 0.02, 9)
    with pytest.raises(CalibrationFailed, match="ill-conditioned"):
        calibrate(robots.UR10, poses)
    cal = calibrate(robots.UR10, poses, FitOptions(prior_sigma=1.0))
    assert cal.converged
    assert errors_mm(cal.predict(q), poses.xyz_mm)["mean_mm"] < 0.1


def test_outliers_are_rejected_and_reported():
    robot = as_built(robots.UR10, 3)
    poses = measure(robot, random_joints(150, 6, 11), 0.02, 12)
    bad = [5, 40, 99]
    poses.xyz_mm[bad] += [3.0, -2.0, 1.0]
    cal = calibrate(robots.UR10, poses)
    assert list(cal.outliers) == bad
    assert cal.n_train == 147
    q_test = random_joints(200, 6, 13)
    assert errors_mm(cal.predict(q_test), robot.position(q_test))["mean_mm"] < 0.05


def test_too_few_poses_is_a_data_error():
    robot = as_built(robots.UR10, 1)
    with pytest.raises(DataError, match="too few"):
        calibrate(robots.UR10, measure(robot, random_joints(6, 6, 1), 0.02, 1))


def test_gravity_terms_recover_a_compliant_robot():
    robot = as_built(robots.UR10, 4, gravity=True)
    gi = [i for i, p in enumerate(robot.chain.params) if p.group == "gravity"]
    params = robot.params.copy()
    truth = np.array([2e-3, 1e-3, -1e-3, 5e-4])  # rad per m of gravity moment
    assert len(gi) == len(truth)
    params[gi] = truth
    robot = type(robot)(robot.chain, params)
    q = random_joints(200, 6, 21)
    poses = measure(robot, q, 0.02, 22)
    geometric = calibrate(robots.UR10, poses)
    compliant = calibrate(robots.UR10, poses, FitOptions(gravity=True))
    q_test = random_joints(200, 6, 23)
    e_geo = errors_mm(geometric.predict(q_test), robot.position(q_test))["mean_mm"]
    e_grav = errors_mm(compliant.predict(q_test), robot.position(q_test))["mean_mm"]
    assert e_grav < 0.05 < e_geo
    got = compliant.params[[compliant.chain.names.index(robot.chain.names[i]) for i in gi]]
    assert np.allclose(got, truth, atol=2e-4)


def test_orientation_rows_recover_the_tool_frame():
    # a probe mounted turned by -90 deg about the flange z plus +/-0.5 mrad errors, 0.02 mm and
    # 0.02 mrad noise: the held-out tool frame (orientation never seen in training) is
    # predicted against the truth, and the orientation pins parameters positions leave loose
    robot = as_built(robots.UR10, 6, probe_rz_rad=-np.pi / 2)
    poses = measure(robot, random_joints(200, 6, 31), 0.02, 32, rot_noise_rad=2e-5)
    positions = calibrate(robots.UR10, poses)
    both = calibrate(robots.UR10, poses, FitOptions(orientation_weight=1.0))
    assert len(both.identifiable) > len(positions.identifiable)
    q_test = random_joints(300, 6, 33)
    assert errors_mm(both.predict(q_test), robot.position(q_test))["mean_mm"] < 0.05
    predicted = fk_frames(both.chain, both.params, q_test)[:, :3, :3] @ both.tool_alignment
    miss = np.linalg.norm(rotation_residual_rad(predicted, robot.rotation(q_test)), axis=1)
    assert miss.mean() < 2e-5  # rad: the order of the measurement noise
    # standardised errors against the noise-free refit in the same frame (the tool rotation
    # is relative to each fit's own probe alignment, as the base to its registration)
    big = measure(robot, random_joints(1500, 6, 34), 0.0, 0, rot_noise_rad=0.0)
    ref = calibrate(robots.UR10, big, FitOptions(reject_outliers=False, orientation_weight=1.0,
                                                 fixed=both.unidentifiable), both.chain.base0)
    idx = [both.chain.names.index(n) for n in both.identifiable if not n.startswith("tool_r")]
    z = (both.params[idx] - ref.params[idx]) / both.std[idx]
    assert np.abs(z).max() < 4.5 and 0.6 < z.std() < 1.4
    with pytest.raises(DataError, match="no measured orientations"):
        calibrate(robots.UR10, measure(robot, q_test, 0.02, 1), FitOptions(orientation_weight=1))


def test_harmonic_prior_shrinks_only_the_harmonics():
    # order-4 joint harmonics of +/-0.5 mrad: a 1 mrad prior on them keeps the fit unbiased
    # (held-out error at the noise), a vanishing one holds them at zero and leaves the rest
    robot = as_built(robots.UR10, 7, harmonics=4)
    poses = measure(robot, random_joints(400, 6, 41), 0.02, 42)
    q_test = random_joints(300, 6, 43)
    loose = calibrate(robots.UR10, poses, FitOptions(harmonics=4, harmonic_prior_sigma=1.0))
    assert errors_mm(loose.predict(q_test), robot.position(q_test))["mean_mm"] < 0.05
    tight = calibrate(robots.UR10, poses, FitOptions(harmonics=4, harmonic_prior_sigma=1e-6))
    h = list(tight.chain.harmonic_params)
    assert np.abs(tight.params[h]).max() < 1e-6
    geometric = calibrate(robots.UR10, poses)  # the same model as harmonics held at zero
    assert np.abs(tight.predict(q_test) - geometric.predict(q_test)).max() < 1e-3
    # a harmonic prior does not regularise a poorly excited geometry
    q = np.array([0.3, -1.2, 1.4, -1.8, -1.5, 0.2]) + random_joints(60, 6, 8, span_rad=0.05)
    with pytest.raises(CalibrationFailed, match="ill-conditioned"):
        calibrate(robots.UR10, measure(robot, q, 0.02, 9),
                  FitOptions(harmonics=1, harmonic_prior_sigma=1.0))


def test_real_series_b_calibration_beats_nominal(shared_data):
    poses = load_ipa(shared_data / SERIES_B)
    train, test = split(poses, "random:0.3", 0)
    cal = calibrate(robots.UR10, poses.take(train))
    from sysid.kincal.chain_fit import registered_chain
    nom = registered_chain(robots.UR10, poses.take(train))
    e_nom = errors_mm(fk(nom, nom.nominal, poses.q[test]), poses.xyz_mm[test])["mean_mm"]
    e_cal = errors_mm(cal.predict(poses.q[test]), poses.xyz_mm[test])["mean_mm"]
    assert e_nom > 2.0  # docs/reference.md §9: 2.85 mm nominal after registration
    assert e_cal < 0.45
    assert len(cal.identifiable) == 25
