"""kincal configuration->error forests (seed 001): the flat forest equals scikit-learn's, the
Table-2 report, splits that do not leak."""

import numpy as np
import pytest

from sysid.kincal.data import PoseSet, grid_groups, leak_fraction, split
from sysid.kincal.forest import (
    FlatForest,
    fit_forest,
    format_seed001_table,
    seed001_table,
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
def test_seed001_table_reports_both_models_on_both_sets():
    rng = np.random.default_rng(1)
    q = rng.uniform(-2, 2, (500, 6))
    e = np.column_stack([0.2 * np.sin(q[:, 0]), 0.3 * np.cos(q[:, 1]), 0.1 * q[:, 0]])
    e = e + rng.normal(0, 0.01, e.shape)
    table = seed001_table(q[:400], e[:400], q[400:], e[400:], seed=0, mlp_max_iter=40)
    assert set(table) == {"MLP", "GCE-Forest"}
    forest = table["GCE-Forest"]
    assert forest["test"]["r2"] > 0.8
    assert forest["train"]["rmse_mm"] < forest["test"]["rmse_mm"]
    text = format_seed001_table(table)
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
