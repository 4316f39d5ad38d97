"""Configuration -> Cartesian error models (seed 001): a random forest from the joint angles to
the 3-D error, on the nominal error (GCE-Forest, seed 001 §4) or on the residual after
calibration (the hybrid), the seed's Table-2 report beside its MLP 6-150-75-3, and a flat
array form of the forest fast enough for one target per control cycle.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from sklearn.ensemble import ExtraTreesRegressor, RandomForestRegressor
from sklearn.metrics import mean_absolute_error, mean_squared_error, r2_score
from sklearn.neural_network import MLPRegressor
from sklearn.preprocessing import StandardScaler

N_TREES = 100
"""Seed 001 §4.2: GCE-Forest of 100 decision trees."""
MLP_LAYERS = (150, 75)
"""Seed 001 §4.2: GCEM-Net, 6-150-75-3, ReLU, Adam on the MSE."""
SEED001_TEST_SHARE = 0.2
"""Seed 001 §4.3.2: 80/20 split with a fixed random seed."""


@dataclass(frozen=True)
class ForestSpec:
    """Which forest: 'rf' (bootstrap, best split: seed 001) or 'et' (extremely randomised
    trees, Geurts, Ernst and Wehenkel 2006, Machine Learning 63: random split points, a
    smoother average for smooth error fields) and the share of features tried per split."""

    kind: str = "rf"
    max_features: float = 1.0


SEED001_SPEC = ForestSpec()
FOREST_CANDIDATES = (ForestSpec("rf", 1.0), ForestSpec("rf", 0.5), ForestSpec("et", 1.0),
                     ForestSpec("et", 0.5))
"""The residual-forest variants the cross-validation inside a training set chooses from."""


def make_forest(seed: int, n_jobs: int = 1, spec: ForestSpec = SEED001_SPEC):
    """A forest of N_TREES trees (seed 001 §4.2) of the given kind, other settings
    scikit-learn's defaults."""
    if spec.kind not in ("rf", "et"):
        raise ValueError(f"unknown forest kind {spec.kind!r} (rf or et)")
    model = RandomForestRegressor if spec.kind == "rf" else ExtraTreesRegressor
    return model(n_estimators=N_TREES, random_state=seed, n_jobs=n_jobs,
                 max_features=spec.max_features)


def fit_forest(q: np.ndarray, error_mm: np.ndarray, seed: int, n_jobs: int = 1,
               spec: ForestSpec = SEED001_SPEC):
    """A forest from joint vectors (N,n) to errors (N,3) mm."""
    return make_forest(seed, n_jobs, spec).fit(np.asarray(q), np.asarray(error_mm))


def cv_forest(q: np.ndarray, error_mm: np.ndarray, folds, seed: int, n_jobs: int = 1,
              candidates=FOREST_CANDIDATES) -> tuple[ForestSpec, dict]:
    """The candidate with the least mean validation error |e - f(q)| (mm) over folds, a list of
    (fit rows, validation rows) inside the training set: (spec, {spec: mean error})."""
    q, error_mm = np.asarray(q), np.asarray(error_mm)
    score = {}
    for spec in candidates:
        errs = [np.linalg.norm(error_mm[va] - fit_forest(q[fi], error_mm[fi], seed, n_jobs,
                                                         spec).predict(q[va]), axis=1)
                for fi, va in folds]
        score[spec] = float(np.mean(np.concatenate(errs)))
    return min(score, key=score.get), score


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
        for level in range(self.depth):
            go_left = xf[cols + feature[node]] <= threshold[node]
            nxt = base + np.where(go_left, left[node], right[node])
            # leaves point to themselves: stop once every path has reached one (most paths are
            # far shorter than the deepest tree), checked every few levels to keep it cheap
            if level % 4 == 3 and np.array_equal(nxt, node):
                break
            node = nxt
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
