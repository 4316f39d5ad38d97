"""kincal configuration->error forests: the flat forest equals scikit-learn's, the
Table-2 report, splits that do not leak."""

import numpy as np
import pytest

from sysid.kincal.data import PoseSet, grid_groups, leak_fraction, split
from sysid.kincal.residual_models import (
    FlatForest,
    fit_forest,
    forest_mlp_table,
    format_forest_mlp_table,
)


def _field(q):
    return np.column_stack([0.2 * np.sin(q[:, 0]) + 0.1 * q[:, 1], 0.3 * np.cos(q[:, 2]),
                            0.1 * q[:, 3] * q[:, 4]])


def test_flat_forest_predicts_exactly_like_scikit_learn():
    rng = np.random.default_rng(0)
    q = rng.uniform(-2, 2, (400, 6))
    forest = fit_forest(q, _field(q), seed=1)
    flat = FlatForest.from_sklearn(forest)
    qt = rng.uniform(-2, 2, (50, 6))
    assert np.allclose(flat.predict(qt), forest.predict(qt), atol=1e-12)
    assert np.allclose(flat.predict(qt[3]), forest.predict(qt[3:4]), atol=1e-12)


@pytest.mark.filterwarnings("ignore::sklearn.exceptions.ConvergenceWarning")
def test_forest_mlp_table_reports_both_models_on_both_sets():
    rng = np.random.default_rng(1)
    q = rng.uniform(-2, 2, (500, 6))
    e = np.column_stack([0.2 * np.sin(q[:, 0]), 0.3 * np.cos(q[:, 1]), 0.1 * q[:, 0]])
    e = e + rng.normal(0, 0.01, e.shape)
    table = forest_mlp_table(q[:400], e[:400], q[400:], e[400:], seed=0, mlp_max_iter=40)
    assert set(table) == {"MLP", "GCE-Forest"}
    forest = table["GCE-Forest"]
    assert forest["test"]["r2"] > 0.8
    assert forest["train"]["rmse_mm"] < forest["test"]["rmse_mm"]
    text = format_forest_mlp_table(table)
    assert "Training Set" in text and "Test Set" in text and "R^2" in text


def test_splits_grouped_and_chronological_do_not_leak():
    rng = np.random.default_rng(2)
    points = rng.uniform(0, 1000, (40, 3))
    rows = np.repeat(points, 5, axis=0)  # every point measured 5 times (series A style)
    poses = PoseSet(rng.uniform(-1, 1, (200, 6)), rows, grid_groups(rows), "t")
    tr, te = split(poses, "random:0.5", 0)
    assert leak_fraction(poses, tr, te) > 0.8
    tr, te = split(poses, "grouped:0.5", 0)
    assert leak_fraction(poses, tr, te) == 0.0 and len(tr) == 100
    tr, te = split(poses, "chrono:0.25", 0)
    assert list(tr) == list(range(50)) and list(te) == list(range(50, 200))


def _smooth_field(q):
    """A smooth, periodic joint-space error field (mm) of the kind a geometric model leaves."""
    return np.column_stack([0.15 * np.sin(q[:, 1] + q[:, 2]) + 0.05 * np.cos(2 * q[:, 0]),
                            0.10 * np.cos(q[:, 1]) * np.sin(q[:, 3]),
                            0.12 * np.sin(q[:, 4]) + 0.04 * np.cos(q[:, 2] - q[:, 5])])


def test_gaussian_process_recovers_a_known_smooth_field_where_trees_step():
    from sysid.kincal.residual_models import GP_SPEC
    rng = np.random.default_rng(3)
    q = rng.uniform(-2.5, 2.5, (320, 6))  # D-sized training set
    y = _smooth_field(q) + rng.normal(0, 0.01, (320, 3))
    qt = rng.uniform(-2.5, 2.5, (400, 6))
    truth = _smooth_field(qt)
    spread = np.linalg.norm(truth - truth.mean(axis=0), axis=1).mean()
    gp_err = np.linalg.norm(fit_forest(q, y, 0, spec=GP_SPEC).predict(qt) - truth, axis=1)
    rf_err = np.linalg.norm(fit_forest(q, y, 0).predict(qt) - truth, axis=1)
    assert gp_err.mean() < 0.1 * spread and gp_err.mean() < 0.5 * rf_err.mean()


def test_gaussian_process_posterior_mean_is_scikit_learns_for_the_same_kernel():
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import RBF, WhiteKernel
    from sklearn.gaussian_process.kernels import ConstantKernel as C

    from sysid.kincal.residual_models import GaussianProcessField, GPKernel, gp_features
    rng = np.random.default_rng(4)
    q = rng.uniform(-2, 2, (150, 6))
    y = _smooth_field(q) + rng.normal(0, 0.01, (150, 3))
    kernels = tuple(GPKernel(0.5 + i, tuple(rng.uniform(0.5, 3.0, 12)), 1e-3 * (i + 1))
                    for i in range(3))
    gp = GaussianProcessField(0, None, kernels).fit(q, y)
    qt = rng.uniform(-2, 2, (40, 6))
    x, xt = gp_features(q), gp_features(qt)
    mu, sd = x.mean(axis=0), x.std(axis=0)
    for i, k in enumerate(kernels):
        ref = GaussianProcessRegressor(C(k.amplitude, "fixed") * RBF(np.array(k.length_scales),
                                                                     "fixed")
                                       + WhiteKernel(k.noise, "fixed"), optimizer=None,
                                       normalize_y=True).fit((x - mu) / sd, y[:, i])
        assert np.allclose(gp.predict(qt)[:, i], ref.predict((xt - mu) / sd), atol=1e-9)
    # a prismatic joint is a feature as it is, an angle its sine and cosine
    assert gp_features(q[:2], (True, False, True, True, True, True)).shape == (2, 11)


def test_gaussian_process_is_offered_to_the_cross_validation_for_small_sets_only():
    from sysid.kincal.residual_models import FOREST_CANDIDATES, GP_MAX_TRAIN, residual_candidates
    assert residual_candidates(316)[-1].kind == "gp"
    assert residual_candidates(GP_MAX_TRAIN + 1) == FOREST_CANDIDATES
    assert residual_candidates(10, [True, False])[-1].revolute == (True, False)
