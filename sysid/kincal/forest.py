"""Configuration -> Cartesian error models (seed 001): a random forest from the joint angles to
the 3-D error, on the nominal error (GCE-Forest, seed 001 §4) or on the residual after
calibration (the hybrid), the seed's Table-2 report beside its MLP 6-150-75-3, and a flat
array form of the forest fast enough for one target per control cycle.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from sklearn.ensemble import RandomForestRegressor
from sklearn.metrics import mean_absolute_error, mean_squared_error, r2_score
from sklearn.neural_network import MLPRegressor
from sklearn.preprocessing import StandardScaler

N_TREES = 100
"""Seed 001 §4.2: GCE-Forest of 100 decision trees."""
MLP_LAYERS = (150, 75)
"""Seed 001 §4.2: GCEM-Net, 6-150-75-3, ReLU, Adam on the MSE."""
SEED001_TEST_SHARE = 0.2
"""Seed 001 §4.3.2: 80/20 split with a fixed random seed."""


def make_forest(seed: int, n_jobs: int = 1) -> RandomForestRegressor:
    """The seed-001 forest: 100 trees, everything else scikit-learn's defaults."""
    return RandomForestRegressor(n_estimators=N_TREES, random_state=seed, n_jobs=n_jobs)


def fit_forest(q: np.ndarray, error_mm: np.ndarray, seed: int, n_jobs: int = 1
               ) -> RandomForestRegressor:
    """A forest from joint vectors (N,n) to errors (N,3) mm."""
    return make_forest(seed, n_jobs).fit(np.asarray(q), np.asarray(error_mm))


@dataclass(frozen=True)
class FlatForest:
    """All trees of a fitted forest in padded arrays, evaluated for all trees at once."""

    left: np.ndarray
    right: np.ndarray
    feature: np.ndarray
    threshold: np.ndarray
    value: np.ndarray
    depth: int

    @classmethod
    def from_sklearn(cls, forest: RandomForestRegressor) -> FlatForest:
        """Copy the node arrays of every tree (leaves point to themselves)."""
        trees = [t.tree_ for t in forest.estimators_]
        m = max(t.node_count for t in trees)
        n_out = trees[0].value.shape[1]
        left = np.tile(np.arange(m), (len(trees), 1))
        right = left.copy()
        feature = np.zeros((len(trees), m), np.int64)
        threshold = np.zeros((len(trees), m))
        value = np.zeros((len(trees), m, n_out))
        for i, t in enumerate(trees):
            n = t.node_count
            leaf = t.children_left[:n] < 0
            left[i, :n] = np.where(leaf, np.arange(n), t.children_left[:n])
            right[i, :n] = np.where(leaf, np.arange(n), t.children_right[:n])
            feature[i, :n] = np.where(leaf, 0, t.feature[:n])
            threshold[i, :n] = np.where(leaf, np.inf, t.threshold[:n])
            value[i, :n] = t.value[:n, :, 0]
        depth = max(t.max_depth for t in trees)
        return cls(left, right, feature, threshold, value, depth)

    def predict(self, x: np.ndarray) -> np.ndarray:
        """Mean over trees of the leaf values for rows x (N, n_features) -> (N, n_out)."""
        # scikit-learn compares float32 features with its thresholds: do the same
        x = np.atleast_2d(x).astype(np.float32).astype(np.float64)
        n_trees, m = self.left.shape
        n = x.shape[0]
        left, right = self.left.ravel(), self.right.ravel()
        feature, threshold = self.feature.ravel(), self.threshold.ravel()
        base = (np.arange(n_trees) * m)[:, None]
        node = np.broadcast_to(base, (n_trees, n)).copy()  # flat indices of the roots
        xf = x.ravel()
        cols = (np.arange(n) * x.shape[1])[None, :]
        for _ in range(self.depth):
            go_left = xf[cols + feature[node]] <= threshold[node]
            node = base + np.where(go_left, left[node], right[node])
        return self.value.reshape(n_trees * m, -1)[node].mean(axis=0)


def scores(y_true: np.ndarray, y_pred: np.ndarray) -> dict:
    """Seed 001 Table 2 metrics: R^2 (mean over the axes), RMSE and MAE over all components."""
    return {"r2": float(r2_score(y_true, y_pred)),
            "rmse_mm": float(np.sqrt(mean_squared_error(y_true, y_pred))),
            "mae_mm": float(mean_absolute_error(y_true, y_pred))}


def seed001_table(q_train, e_train, q_test, e_test, seed: int, n_jobs: int = 1,
                  mlp_max_iter: int = 2000) -> dict:
    """Seed 001 Table 2: the MLP 6-150-75-3 and the GCE-Forest, R^2 / RMSE / MAE on the
    training and the test set, inputs and targets z-scored with the training statistics."""
    xs, ys = StandardScaler().fit(q_train), StandardScaler().fit(e_train)
    xt, yt = xs.transform(q_train), ys.transform(e_train)
    models = {
        "MLP": MLPRegressor(hidden_layer_sizes=MLP_LAYERS, activation="relu", solver="adam",
                            max_iter=mlp_max_iter, random_state=seed),
        "GCE-Forest": make_forest(seed, n_jobs),
    }
    table = {}
    for name, model in models.items():
        model.fit(xt, yt)
        table[name] = {
            "train": scores(e_train, ys.inverse_transform(model.predict(xt))),
            "test": scores(e_test, ys.inverse_transform(model.predict(xs.transform(q_test)))),
        }
    return table


def format_seed001_table(table: dict) -> str:
    """The report in seed 001's Table-2 layout."""
    lines = ["Model       Dataset        R^2      RMSE (mm)  MAE (mm)"]
    for name, sets in table.items():
        for label, key in (("Training Set", "train"), ("Test Set", "test")):
            s = sets[key]
            lines.append(f"{name:<11} {label:<13} {s['r2']:8.4f} {s['rmse_mm']:10.4f} "
                         f"{s['mae_mm']:9.4f}")
    return "\n".join(lines)
