"""kincal error-model additions: joint-angle harmonics (analytic Jacobian, compiled chain,
recovery), cross-validation folds that do not leak and the model choice they make, the
backfitted smooth field, the forest variants and the compensation's fixed point."""

import numpy as np
import pytest

from sysid.kincal import robots
from sysid.kincal.chain import fk, jacobians
from sysid.kincal.chain_fit import FitOptions, calibrate, errors_mm
from sysid.kincal.compensation import MAX_PASSES, compensate
from sysid.kincal.compiled_chain import compile_chain
from sysid.kincal.data import PoseSet, grid_groups
from sysid.kincal.dh import build_chain
from sysid.kincal.residual_models import (
    FOREST_CANDIDATES,
    FlatForest,
    ForestSpec,
    cv_forest,
    fit_forest,
)
from sysid.kincal.select import cv_folds, select_options
from sysid.kincal.smooth import backfit
from sysid.kincal.synth import as_built, measure, random_joints


def _fd(chain, params, q, h=1e-6):
    jp = np.stack([(fk(chain, params + d, q) - fk(chain, params - d, q)) / (2 * h)
                   for d in np.eye(len(params)) * h], axis=2)
    jq = np.stack([(fk(chain, params, q + d) - fk(chain, params, q - d)) / (2 * h)
                   for d in np.eye(q.shape[1]) * h], axis=2)
    return jp, jq


@pytest.mark.parametrize("table", [robots.UR10, robots.WEARABLE])
def test_harmonic_terms_have_the_analytic_jacobian(table):
    chain = build_chain(table, harmonics=2)
    names = [p.name for p in chain.params if p.group == "harmonic"]
    n_rev = sum(lk.joint == "R" for lk in table.links)
    assert len(names) == 4 * n_rev and "h_theta2_sin1" in names
    rng = np.random.default_rng(2)
    params = chain.nominal + rng.normal(0, 1e-2, len(chain.nominal))
    q = rng.uniform(-2, 2, (5, chain.n_joints))
    _, jp, jq = jacobians(chain, params, q)
    fjp, fjq = _fd(chain, params, q)
    assert np.allclose(jp, fjp, atol=2e-5 * np.abs(fjp).max())
    assert np.allclose(jq, fjq, atol=2e-5 * np.abs(fjq).max())


def test_harmonic_term_is_an_angle_error_of_its_joint():
    # c sin(q2) on joint 2 moves the tool exactly as turning joint 2 by c sin(q2) does
    chain = build_chain(robots.UR10, harmonics=1)
    params = chain.nominal.copy()
    params[chain.names.index("h_theta2_sin1")] = 0.01
    q = np.array([[0.1, -0.8, 1.1, 0.3, -0.5, 0.7]])
    turned = q.copy()
    turned[0, 1] += 0.01 * np.sin(q[0, 1])
    assert np.allclose(fk(chain, params, q), fk(chain, chain.nominal, turned), atol=1e-9)


def test_compiled_chain_with_harmonics_equals_the_general_one():
    chain = build_chain(robots.UR10, gravity=True, harmonics=2).with_base0(np.eye(4))
    rng = np.random.default_rng(5)
    params = chain.nominal + rng.normal(0, 1e-3, len(chain.nominal))
    q = rng.uniform(-2, 2, (6, 6))
    p, _ = compile_chain(chain, params).position_and_jacobian(q)
    assert np.allclose(p, fk(chain, params, q), atol=1e-9)


def test_harmonic_errors_are_recovered_and_the_geometric_model_cannot():
    robot = as_built(robots.UR10, 3, harmonics=1)
    train = measure(robot, random_joints(300, 6, 4), 0.02, 5)
    q_test = random_joints(500, 6, 6)
    truth = robot.position(q_test)
    with_h = calibrate(robots.UR10, train, FitOptions(harmonics=1))
    without = calibrate(robots.UR10, train)
    e_h = errors_mm(with_h.predict(q_test), truth)["mean_mm"]
    e_0 = errors_mm(without.predict(q_test), truth)["mean_mm"]
    assert e_h < 0.03 and 3 * e_h < e_0


def _poses(n, seed):
    q = random_joints(n, 6, seed)
    groups = np.repeat(np.arange(n // 4), 4)[:n]
    return PoseSet(q, np.zeros((n, 3)), groups, "folds")


def test_cv_folds_do_not_leak():
    poses = _poses(120, 1)
    for fit_rows, val_rows in cv_folds(poses, "grouped", 3, 0):
        assert not set(poses.groups[fit_rows]) & set(poses.groups[val_rows])
        assert len(fit_rows) + len(val_rows) == 120
    folds = cv_folds(poses, "chrono", 3, 0)
    assert all(fit_rows.max() < val_rows.min() for fit_rows, val_rows in folds)
    parts = [set(v) for _, v in cv_folds(poses, "random", 3, 0)]
    assert set.union(*parts) == set(range(120)) and sum(map(len, parts)) == 120


def test_cross_validation_picks_harmonics_only_where_the_robot_has_them():
    candidates = [FitOptions(harmonics=h) for h in (0, 1)]
    for harmonics in (1, 0):
        robot = as_built(robots.UR10, 7, harmonics=harmonics, angle_rad=1e-3)
        train = measure(robot, random_joints(240, 6, 8), 0.05, 9)
        best, scored = select_options(robots.UR10, train, candidates, "random")
        assert len(scored) == 2 and all(np.isfinite(s) for _, s in scored)
        if harmonics:
            assert best.harmonics == 1
        else:  # no harmonic error: the extra terms cannot beat the plain model by much
            assert scored[1][1] > 0.97 * scored[0][1]


def test_backfitted_smooth_field_models_a_joint_space_field():
    robot = as_built(robots.UR10, 11, field_amplitude_mm=0.2)
    train = measure(robot, random_joints(1500, 6, 12, span_rad=2.5), 0.02, 13)
    q_test = random_joints(400, 6, 14, span_rad=2.5)
    truth = robot.position(q_test)
    cal, field = backfit(robots.UR10, train)
    plain = calibrate(robots.UR10, train)
    e_field = errors_mm(cal.predict(q_test) + field.predict(q_test), truth)
    e_plain = errors_mm(plain.predict(q_test), truth)
    assert e_field["max_mm"] < 0.05 and e_plain["mean_mm"] > 0.1


def _field(q):
    return np.column_stack([0.2 * np.sin(q[:, 0]) + 0.1 * q[:, 1], 0.3 * np.cos(q[:, 2]),
                            0.1 * q[:, 3] * q[:, 4]])


def test_forest_variants_flat_form_and_cross_validated_choice():
    q = random_joints(400, 6, 1)
    y = _field(q)
    et = fit_forest(q, y, 1, spec=ForestSpec("et", 0.5))
    q_new = random_joints(50, 6, 2)
    assert np.allclose(FlatForest.from_sklearn(et).predict(q_new), et.predict(q_new))
    poses = PoseSet(q, y, grid_groups(q * 1e3), "field")
    spec, score = cv_forest(q, y, cv_folds(poses, "random", 3, 0), 0,
                            candidates=FOREST_CANDIDATES)
    assert spec in FOREST_CANDIDATES and set(score) == set(FOREST_CANDIDATES)
    # every variant beats predicting the mean field, the chosen one is the best of them
    baseline = np.linalg.norm(y - y.mean(axis=0), axis=1).mean()
    assert score[spec] == min(score.values()) and max(score.values()) < 0.8 * baseline
    with pytest.raises(ValueError):
        fit_forest(q, y, 0, spec=ForestSpec("gbm"))


def test_compensation_reaches_the_fixed_point_on_a_forest():
    robot = as_built(robots.UR10, 1, field_amplitude_mm=0.2)
    train = measure(robot, random_joints(1000, 6, 4, span_rad=2.5), 0.02, 5)
    cal = calibrate(robots.UR10, train)
    flat = FlatForest.from_sklearn(fit_forest(train.q, train.xyz_mm - cal.predict(train.q), 0))
    q = random_joints(30, 6, 6, span_rad=2.0)
    target = cal.predict(q) + 0.3
    result = compensate(compile_chain(cal.chain, cal.params), q, target, flat.predict)
    assert 1 <= result.passes < MAX_PASSES
    # the reported miss is against the forest at the returned joints
    miss = np.linalg.norm(cal.predict(result.q) + flat.predict(result.q) - target, axis=1)
    assert np.allclose(miss, result.miss_mm, atol=1e-6) and miss.max() < 5e-3


def test_gaussian_process_residual_round_trips_through_the_calibration_file(tmp_path):
    from sysid.kincal import model_file
    from sysid.kincal.residual_models import GaussianProcessField
    robot = as_built(robots.UR10, 2, field_amplitude_mm=0.2)
    train = measure(robot, random_joints(300, 6, 7, span_rad=2.5), 0.02, 8)
    cal = calibrate(robots.UR10, train)
    res = train.xyz_mm - cal.predict(train.q)
    out = model_file.CalFile(cal, model_file.ResidualData(train.q, res, 3, kind="gp",
                                                          revolute=(True,) * 6))
    q = random_joints(20, 6, 9, span_rad=2.0)
    before = out.predict(q)
    path = tmp_path / "cal.json"
    path.write_text(model_file.dumps(out))
    back = model_file.load(path)
    assert back.residual.kind == "gp" and back.residual.kernels == out.forest().kernels
    assert np.allclose(back.predict(q), before, atol=1e-9)
    assert isinstance(back.flat_forest(), GaussianProcessField)
    # the GP is a better residual model than none on the synthetic truth
    truth = robot.position(q)
    assert (np.linalg.norm(before - truth, axis=1).mean()
            < 0.5 * np.linalg.norm(cal.predict(q) - truth, axis=1).mean())
