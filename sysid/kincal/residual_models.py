"""Configuration -> Cartesian error models: the configuration-to-error forest of "Data-Driven
Method for Robotic Trajectory Error Prediction and Compensation Based on Digital Twin"
(Machines 2025, 13(9), 771; KUKA KR4 R600; "the forest study" below), a random forest from the
joint angles to the 3-D error, on the nominal error (GCE-Forest, its §4) or on the residual
after calibration (the hybrid); its Table-2 report beside its MLP 6-150-75-3; a flat array
form of the forest fast enough for one target per control cycle; and a Gaussian process on
the joint angles' sines and cosines for the residual of small training sets.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from scipy.linalg import cho_factor, cho_solve
from sklearn.ensemble import ExtraTreesRegressor, RandomForestRegressor
from sklearn.exceptions import ConvergenceWarning
from sklearn.metrics import mean_absolute_error, mean_squared_error, r2_score
from sklearn.neural_network import MLPRegressor
from sklearn.preprocessing import StandardScaler

N_TREES = 100
"""The forest study §4.2: GCE-Forest of 100 decision trees."""
MLP_LAYERS = (150, 75)
"""The forest study §4.2: GCEM-Net, 6-150-75-3, ReLU, Adam on the MSE."""
FOREST_TEST_SHARE = 0.2
"""The forest study §4.3.2: 80/20 split with a fixed random seed."""


@dataclass(frozen=True)
class ForestSpec:
    """Which residual model: 'rf' (bootstrap, best split: the forest study's), 'et'
    (extremely randomised trees, Geurts, Ernst and Wehenkel 2006, Machine Learning 63: random
    split points, a smoother average for smooth error fields), 'gb' (gradient-boosted trees
    per axis, Friedman 2001, Annals of Statistics 29(5): each tree fits what the others leave,
    so an additive joint-by-joint error is built up term by term where an average of deep
    trees blurs it) or 'gp' (GaussianProcessField); max_features: the share of features tried per
    split (rf and et); revolute: which joints are angles (the GP's sin/cos features; None:
    all)."""

    kind: str = "rf"
    max_features: float = 1.0
    revolute: tuple[bool, ...] | None = None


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


GP_MAX_TRAIN = 2000
"""Training poses up to which the Gaussian process is offered: its exact solve is cubic in N
(a 6,000-pose fit would take longer than kincal fit's 10 s), and above this the forests have
the data they need."""
GP_HYPER_ROWS = 400
"""Rows (a seeded subsample) the kernel hyperparameters are fitted on (maximum marginal
likelihood, cubic in these rows); the process is then solved on all rows with that kernel."""
GP_JITTER = 1e-10
"""Added to the kernel's diagonal (scikit-learn's GaussianProcessRegressor default alpha)."""


def gp_features(q: np.ndarray, revolute=None) -> np.ndarray:
    """[sin q, cos q] of the revolute joints, the other joints as they are: the forward
    kinematics and the gear and bearing errors of a revolute joint are periodic in its angle,
    so the kernel sees 1 rad and 1 rad + 2 pi as the same pose."""
    q = np.atleast_2d(np.asarray(q, float))
    rev = np.ones(q.shape[1], bool) if revolute is None else np.asarray(revolute, bool)
    return np.hstack([np.sin(q[:, rev]), np.cos(q[:, rev]), q[:, ~rev]])


@dataclass(frozen=True)
class GPKernel:
    """One axis's kernel a exp(-|x - x'|^2 / 2 l^2) + noise delta (ARD squared exponential plus
    white noise, in z-scored features and targets)."""

    amplitude: float
    length_scales: tuple[float, ...]
    noise: float


class GaussianProcessField:
    """Gaussian-process regression of the 3-D error on gp_features (Rasmussen and Williams 2006,
    Gaussian Processes for Machine Learning, §2.2 and §5.4): one ARD squared-exponential plus
    white-noise kernel per axis, its hyperparameters by maximum marginal likelihood on the
    training rows only (scikit-learn), then the exact posterior mean on every row. A smooth
    error field from a few hundred poses is interpolated where trees step."""

    def __init__(self, seed: int, revolute=None, kernels: tuple[GPKernel, ...] | None = None):
        self.seed = seed
        self.revolute = revolute
        self.kernels = kernels

    def fit(self, q: np.ndarray, error_mm: np.ndarray) -> GaussianProcessField:
        """Fit on joint vectors (N,n) and errors (N,3) mm (kernels fitted unless given)."""
        x = gp_features(q, self.revolute)
        y = np.asarray(error_mm, float)
        self.x_mean_, self.x_std_ = x.mean(axis=0), _safe_std(x)
        self.y_mean_, self.y_std_ = y.mean(axis=0), _safe_std(y)
        xs, ys = (x - self.x_mean_) / self.x_std_, (y - self.y_mean_) / self.y_std_
        if self.kernels is None:
            self.kernels = self._fit_kernels(xs, ys)
        self.z_, self.alpha_ = [], []
        for k, col in zip(self.kernels, ys.T):
            z = xs / np.asarray(k.length_scales)
            gram = k.amplitude * np.exp(-0.5 * _sqdist(z, z))
            gram[np.diag_indices_from(gram)] += k.noise + GP_JITTER
            self.z_.append(z)
            self.alpha_.append(cho_solve(cho_factor(gram, lower=True), col))
        # per axis, stacked for one batched product at prediction time
        self.z_, self.alpha_ = np.stack(self.z_), np.stack(self.alpha_)
        self.zz_ = np.sum(self.z_ ** 2, axis=2)
        self.scales_ = np.array([k.length_scales for k in self.kernels])
        self.amplitudes_ = np.array([k.amplitude for k in self.kernels])
        return self

    def _fit_kernels(self, xs: np.ndarray, ys: np.ndarray) -> tuple[GPKernel, ...]:
        """Per axis, the marginal-likelihood kernel on at most GP_HYPER_ROWS seeded rows."""
        from sklearn.gaussian_process import GaussianProcessRegressor
        from sklearn.gaussian_process.kernels import RBF, WhiteKernel
        from sklearn.gaussian_process.kernels import ConstantKernel as C
        rows = np.arange(len(xs))
        if len(rows) > GP_HYPER_ROWS:
            rows = np.sort(np.random.default_rng(self.seed).choice(len(xs), GP_HYPER_ROWS,
                                                                   replace=False))
        out = []
        for col in ys.T:
            kernel = (C(1.0, (1e-2, 1e2)) * RBF(np.ones(xs.shape[1]), (1e-2, 1e3))
                      + WhiteKernel(0.1, (1e-6, 1.0)))
            with warnings.catch_warnings():
                # a length scale at its upper bound is ARD switching an irrelevant feature
                # off: the intended outcome, not a failed fit
                warnings.simplefilter("ignore", ConvergenceWarning)
                k = GaussianProcessRegressor(kernel, alpha=GP_JITTER, random_state=self.seed
                                             ).fit(xs[rows], col[rows]).kernel_
            out.append(GPKernel(float(k.k1.k1.constant_value),
                                tuple(float(v) for v in np.atleast_1d(k.k1.k2.length_scale)),
                                float(k.k2.noise_level)))
        return tuple(out)

    def predict(self, q: np.ndarray) -> np.ndarray:
        """Posterior mean errors (N,3) mm at joint vectors q (all axes in one batched
        product: one target costs tens of microseconds)."""
        xs = (gp_features(q, self.revolute) - self.x_mean_) / self.x_std_
        xl = xs[None, :, :] / self.scales_[:, None, :]  # (axes, M, F)
        d2 = (np.sum(xl ** 2, axis=2)[:, :, None] + self.zz_[:, None, :]
              - 2.0 * xl @ self.z_.transpose(0, 2, 1))
        kx = self.amplitudes_[:, None, None] * np.exp(-0.5 * np.maximum(d2, 0.0))
        return (kx @ self.alpha_[:, :, None])[:, :, 0].T * self.y_std_ + self.y_mean_


def _safe_std(a: np.ndarray) -> np.ndarray:
    """Column standard deviations, 1 where a column is constant."""
    s = a.std(axis=0)
    return np.where(s > 0, s, 1.0)


def _sqdist(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Squared Euclidean distances (N,M) between the rows of a (N,F) and b (M,F)."""
    d = (a * a).sum(axis=1)[:, None] + (b * b).sum(axis=1)[None, :] - 2.0 * a @ b.T
    return np.maximum(d, 0.0)


FOREST_SPEC = ForestSpec()
"""The forest study's residual model: a random forest of N_TREES trees, every joint per split."""
GP_SPEC = ForestSpec("gp")
FOREST_CANDIDATES = (ForestSpec("rf", 0.5), ForestSpec("et", 1.0), ForestSpec("gb", 1.0))
"""The tree variants the cross-validation inside a training set chooses from (one per family:
the study's forest with half the joints per split, which beat all six on the grid's folds,
extra trees, boosting; a longer list costs a fit per fold each)."""


def residual_candidates(n_train: int, revolute=None) -> tuple[ForestSpec, ...]:
    """The residual models cross-validation chooses among for n_train poses: the trees, and
    the Gaussian process up to GP_MAX_TRAIN poses."""
    rev = None if revolute is None else tuple(bool(r) for r in revolute)
    gp = (ForestSpec("gp", revolute=rev),) if n_train <= GP_MAX_TRAIN else ()
    return FOREST_CANDIDATES + gp


def make_forest(seed: int, n_jobs: int = 1, spec: ForestSpec = FOREST_SPEC):
    """A residual model of the given kind: a forest of N_TREES trees (the forest study §4.2, other
    settings scikit-learn's defaults), boosted trees or the Gaussian process."""
    if spec.kind not in ("rf", "et", "gb", "gp"):
        raise ValueError(f"unknown residual model kind {spec.kind!r} (rf, et, gb or gp)")
    if spec.kind == "gb":
        return BoostedTrees(seed)
    if spec.kind == "gp":
        return GaussianProcessField(seed, spec.revolute)
    model = RandomForestRegressor if spec.kind == "rf" else ExtraTreesRegressor
    return model(n_estimators=N_TREES, random_state=seed, n_jobs=n_jobs,
                 max_features=spec.max_features)


def fit_forest(q: np.ndarray, error_mm: np.ndarray, seed: int, n_jobs: int = 1,
               spec: ForestSpec = FOREST_SPEC):
    """A forest from joint vectors (N,n) to errors (N,3) mm."""
    return make_forest(seed, n_jobs, spec).fit(np.asarray(q), np.asarray(error_mm))


def cv_forest(q: np.ndarray, error_mm: np.ndarray, folds, seed: int, n_jobs: int = 1,
              candidates=None) -> tuple[ForestSpec, dict]:
    """The candidate with the least mean validation error |e - f(q)| (mm) over folds, a list of
    (fit rows, validation rows) inside the training set: (spec, {spec: mean error});
    candidates default to residual_candidates(len(q)) (all joints revolute)."""
    q, error_mm = np.asarray(q), np.asarray(error_mm)
    if candidates is None:
        candidates = residual_candidates(len(q))
    score = {}
    for spec in candidates:
        errs = [np.linalg.norm(error_mm[va] - fit_forest(q[fi], error_mm[fi], seed, n_jobs,
                                                         spec).predict(q[va]), axis=1)
                for fi, va in folds]
        score[spec] = float(np.mean(np.concatenate(errs)))
    return min(score, key=score.get), score


def _padded(n_trees: int, m: int, n_out: int):
    """Node arrays of n_trees trees padded to m nodes: every node its own child (a leaf),
    feature 0, threshold 0, value 0 (N_trees, m[, n_out])."""
    left = np.tile(np.arange(m), (n_trees, 1))
    return (left, left.copy(), np.zeros((n_trees, m), np.int64), np.zeros((n_trees, m)),
            np.zeros((n_trees, m, n_out)))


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
        left, right, feature, threshold, value = _padded(
            len(trees), max(t.node_count for t in trees), trees[0].value.shape[1])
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
        left, right, feature, threshold, value = _padded(
            len(trees), max(len(nodes) for _, nodes in trees), len(boosted.models_))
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

    @cached_property
    def _flat(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Roots, children (node 2k: left, 2k+1: right), features, thresholds and values over
        all trees as flat global node indices: one gather per level instead of nine."""
        n_trees, m = self.left.shape
        base = (np.arange(n_trees) * m)[:, None]
        children = np.stack([self.left + base, self.right + base], axis=-1).ravel()
        return (base[:, 0], children, self.feature.ravel(), self.threshold.ravel(),
                self.value.reshape(n_trees * m, -1))

    def predict(self, x: np.ndarray) -> np.ndarray:
        """Mean over trees of the leaf values for rows x (N, n_features) -> (N, n_out)."""
        # scikit-learn's forests compare float32 features with their thresholds: do the same
        # (its boosters compare float64)
        x = np.atleast_2d(x).astype(np.float64)
        if not self.boosted:
            x = x.astype(np.float32).astype(np.float64)
        roots, children, feature, threshold, value = self._flat
        n = x.shape[0]
        node = np.repeat(roots[:, None], n, axis=1)  # (n_trees, N) flat node indices
        xf = x.ravel()
        cols = np.arange(n) * x.shape[1]
        for level in range(self.depth):
            nxt = children[2 * node + (xf[cols + feature[node]] > threshold[node])]
            # leaves point to themselves: stop once every path has reached one (most paths are
            # far shorter than the deepest tree), checked every few levels to keep it cheap
            if level % 4 == 3 and np.array_equal(nxt, node):
                break
            node = nxt
        leaves = value[node]
        return leaves.sum(axis=0) + self.offset if self.boosted else leaves.mean(axis=0)


R2_CONVENTIONS = ("uniform_average", "variance_weighted", "flattened")
"""How a 3-D R^2 can be averaged: scikit-learn's r2_score default (the mean of the per-axis
R^2: the forest study §4.3 computes its metrics with scikit-learn), weighted by each axis's
variance, or over all components as one variable (a mean offset between the axes then counts
as explained variance)."""


def r2(y_true: np.ndarray, y_pred: np.ndarray, convention: str = "uniform_average") -> float:
    """R^2 of 3-D predictions under one of R2_CONVENTIONS."""
    if convention == "flattened":
        return float(r2_score(np.ravel(y_true), np.ravel(y_pred)))
    return float(r2_score(y_true, y_pred, multioutput=convention))


def scores(y_true: np.ndarray, y_pred: np.ndarray) -> dict:
    """The forest study's Table 2 metrics: R^2 (mean over the axes), RMSE and MAE over all
    components."""
    return {"r2": r2(y_true, y_pred),
            "rmse_mm": float(np.sqrt(mean_squared_error(y_true, y_pred))),
            "mae_mm": float(mean_absolute_error(y_true, y_pred))}


TREE_SETTINGS = ((None, 1), (None, 2), (None, 5), (12, 1), (12, 2), (12, 5), (8, 1), (8, 2),
                 (8, 5))
"""(max_depth, min_samples_leaf) pairs for the stopping rule the forest study §4.2.1 names but does
not give ("a maximum depth or a minimum number of samples per leaf"); (None, 1), fully grown
trees, is scikit-learn's default."""


class ZScored:
    """A regressor on z-scored inputs and targets, the scalers fitted on the training set
    (the forest study §4.3.1), predicting in the targets' units."""

    def __init__(self, model):
        self.model = model

    def fit(self, x: np.ndarray, y: np.ndarray) -> ZScored:
        self.xs_, self.ys_ = StandardScaler().fit(x), StandardScaler().fit(y)
        self.model.fit(self.xs_.transform(x), self.ys_.transform(y))
        return self

    def predict(self, x: np.ndarray) -> np.ndarray:
        return self.ys_.inverse_transform(self.model.predict(self.xs_.transform(x)))


def gce_forest(seed: int, n_jobs: int = 1, max_depth: int | None = None,
               min_samples_leaf: int = 1) -> ZScored:
    """The forest study's GCE-Forest: N_TREES trees on z-scored joints and errors."""
    return ZScored(RandomForestRegressor(n_estimators=N_TREES, random_state=seed, n_jobs=n_jobs,
                                         max_depth=max_depth,
                                         min_samples_leaf=min_samples_leaf))


def gcem_net(seed: int, max_iter: int = 2000) -> ZScored:
    """The forest study's baseline GCEM-Net: MLP 6-150-75-3, ReLU, Adam on the MSE, z-scored."""
    return ZScored(MLPRegressor(hidden_layer_sizes=MLP_LAYERS, activation="relu", solver="adam",
                                max_iter=max_iter, random_state=seed))


def cv_tree_settings(q: np.ndarray, error_mm: np.ndarray, folds, seed: int, n_jobs: int = 1,
                     settings=TREE_SETTINGS) -> tuple[tuple, dict]:
    """The GCE-Forest stopping rule with the highest mean validation R^2 (uniform average) over
    folds inside the training set: ((max_depth, min_samples_leaf), {setting: R^2})."""
    q, error_mm = np.asarray(q), np.asarray(error_mm)
    score = {st: float(np.mean([r2(error_mm[va], gce_forest(seed, n_jobs, *st).fit(
        q[fi], error_mm[fi]).predict(q[va])) for fi, va in folds])) for st in settings}
    return max(score, key=score.get), score


def forest_mlp_table(q_train, e_train, q_test, e_test, seed: int, n_jobs: int = 1,
                     mlp_max_iter: int = 2000) -> dict:
    """The forest study's Table 2: the MLP 6-150-75-3 and the GCE-Forest, R^2 / RMSE / MAE on the
    training and the test set, inputs and targets z-scored with the training statistics."""
    models = {"MLP": gcem_net(seed, mlp_max_iter), "GCE-Forest": gce_forest(seed, n_jobs)}
    table = {}
    for name, model in models.items():
        model.fit(q_train, e_train)
        table[name] = {"train": scores(e_train, model.predict(q_train)),
                       "test": scores(e_test, model.predict(q_test))}
    return table


def format_forest_mlp_table(table: dict) -> str:
    """The report in the forest study's Table-2 layout."""
    lines = ["Model       Dataset        R^2      RMSE (mm)  MAE (mm)"]
    for name, sets in table.items():
        for label, key in (("Training Set", "train"), ("Test Set", "test")):
            s = sets[key]
            lines.append(f"{name:<11} {label:<13} {s['r2']:8.4f} {s['rmse_mm']:10.4f} "
                         f"{s['mae_mm']:9.4f}")
    return "\n".join(lines)
