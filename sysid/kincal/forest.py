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
    """Which tree ensemble: 'rf' (bootstrap, best split: seed 001), 'et' (extremely randomised
    trees, Geurts, Ernst and Wehenkel 2006, Machine Learning 63: random split points, a
    smoother average for smooth error fields) or 'gb' (gradient-boosted trees per axis,
    Friedman 2001, Annals of Statistics 29(5): each tree fits what the others leave, so an
    additive joint-by-joint error is built up term by term where an average of deep trees
    blurs it); max_features: the share of features tried per split (rf and et)."""

    kind: str = "rf"
    max_features: float = 1.0


GB_ITERATIONS = 300
"""Boosting iterations per axis (scikit-learn's learning rate 0.1 and 31 leaves per tree)."""


class BoostedTrees:
    """Gradient-boosted trees, one HistGradientBoostingRegressor per output axis."""

    def __init__(self, seed: int):
        self.seed = seed
        self.models_: list = []

    def fit(self, q: np.ndarray, error_mm: np.ndarray) -> BoostedTrees:
        """Fit one booster per column of error_mm (N,3)."""
        from sklearn.ensemble import HistGradientBoostingRegressor
        self.models_ = [HistGradientBoostingRegressor(max_iter=GB_ITERATIONS,
                                                      early_stopping=False,
                                                      random_state=self.seed
                                                      ).fit(q, error_mm[:, i])
                        for i in range(error_mm.shape[1])]
        return self

    def predict(self, q: np.ndarray) -> np.ndarray:
        """Predicted errors (N,3) mm."""
        q = np.atleast_2d(q)
        return np.column_stack([m.predict(q) for m in self.models_])


SEED001_SPEC = ForestSpec()
FOREST_CANDIDATES = (ForestSpec("rf", 0.5), ForestSpec("et", 1.0), ForestSpec("gb", 1.0))
"""The residual-model variants the cross-validation inside a training set chooses from (one
per family: seed 001's forest with half the joints per split, which beat all six on the
grid's folds, extra trees, boosting; a longer list costs a fit per fold each)."""


def make_forest(seed: int, n_jobs: int = 1, spec: ForestSpec = SEED001_SPEC):
    """A forest of N_TREES trees (seed 001 §4.2) of the given kind, other settings
    scikit-learn's defaults."""
    if spec.kind not in ("rf", "et", "gb"):
        raise ValueError(f"unknown forest kind {spec.kind!r} (rf, et or gb)")
    if spec.kind == "gb":
        return BoostedTrees(seed)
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
    boosted: bool = False
    """Sum of the trees plus offset (boosting, float64 features) instead of their mean."""
    offset: np.ndarray | None = None

    @classmethod
    def from_sklearn(cls, forest) -> FlatForest:
        """Copy the node arrays of every tree (leaves point to themselves)."""
        if isinstance(forest, BoostedTrees):
            return cls._from_boosted(forest)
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

    @classmethod
    def _from_boosted(cls, boosted: BoostedTrees) -> FlatForest:
        """The boosters' trees, each writing its leaf value into its own axis."""
        trees = [(axis, pred[0].nodes) for axis, m in enumerate(boosted.models_)
                 for pred in m._predictors]
        m = max(len(nodes) for _, nodes in trees)
        n_out = len(boosted.models_)
        left = np.tile(np.arange(m), (len(trees), 1))
        right = left.copy()
        feature = np.zeros((len(trees), m), np.int64)
        threshold = np.zeros((len(trees), m))
        value = np.zeros((len(trees), m, n_out))
        depth = 0
        for i, (axis, nodes) in enumerate(trees):
            n = len(nodes)
            leaf = nodes["is_leaf"].astype(bool)
            left[i, :n] = np.where(leaf, np.arange(n), nodes["left"])
            right[i, :n] = np.where(leaf, np.arange(n), nodes["right"])
            feature[i, :n] = np.where(leaf, 0, nodes["feature_idx"])
            threshold[i, :n] = np.where(leaf, np.inf, nodes["num_threshold"])
            value[i, :n, axis] = np.where(leaf, nodes["value"], 0.0)
            depth = max(depth, int(nodes["depth"].max()))
        offset = np.array([float(np.ravel(mm._baseline_prediction)[0])
                           for mm in boosted.models_])
        return cls(left, right, feature, threshold, value, depth, True, offset)

    def predict(self, x: np.ndarray) -> np.ndarray:
        """Mean over trees of the leaf values for rows x (N, n_features) -> (N, n_out)."""
        # scikit-learn's forests compare float32 features with their thresholds: do the same
        # (its boosters compare float64)
        x = np.atleast_2d(x).astype(np.float64)
        if not self.boosted:
            x = x.astype(np.float32).astype(np.float64)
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
        leaves = self.value.reshape(n_trees * m, -1)[node]
        return leaves.sum(axis=0) + self.offset if self.boosted else leaves.mean(axis=0)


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
