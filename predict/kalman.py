"""Constant-velocity / constant-acceleration Kalman predictors (filterpy), one kinematic chain
per coordinate. Noise parameters are fitted on the training series by maximum likelihood of
the innovations (statsmodels state space, NaN-aware), not hand-tuned: q is the spectral
density of the white acceleration (cv) or jerk (ca), r the measurement variance.
"""

from __future__ import annotations

import numpy as np
from filterpy.common import Q_continuous_white_noise
from filterpy.kalman import KalmanFilter
from scipy.linalg import block_diag, solve_discrete_are
from statsmodels.tsa.statespace.mlemodel import MLEModel

from predict.predictors import AXES, FORMAT
from predict.stream import frames_skipped, pause_frames, sample_xy

DIMS = {"cv": 2, "ca": 3}


def kinematic_F(n: int, dt: float) -> np.ndarray:
    """Transition of an n-state kinematic chain (position, velocity[, acceleration])."""
    F = np.eye(n)
    for i in range(n):
        for j in range(i + 1, n):
            # F_ij = dt^(j-i) / (j-i)!  (Taylor series of the chain: [[1, dt], [0, 1]] for cv)
            F[i, j] = dt ** (j - i) / np.prod(np.arange(1, j - i + 1))
    return F


def steady_state_pole(F: np.ndarray, H: np.ndarray, Q: np.ndarray, R: np.ndarray) -> float:
    """Largest |eigenvalue| of the steady-state filter (I - K H) F (< 1: the filter is stable)."""
    # P = F P F' - F P H' (H P H' + R)^-1 H P F' + Q  (the prior covariance's fixed point)
    P = solve_discrete_are(F.T, H.T, Q, R)
    # K = P H' (H P H' + R)^-1
    K = P @ H.T @ np.linalg.inv(H @ P @ H.T + R)
    # x_{t|t} = (I - K H) F x_{t-1|t-1} + K z_t: stable iff eig((I - K H) F) lie in |z| < 1
    return float(np.abs(np.linalg.eigvals((np.eye(len(F)) - K @ H) @ F)).max())


class _KinematicSSM(MLEModel):
    """One coordinate as an n-state kinematic chain with white highest derivative noise."""

    def __init__(self, endog: np.ndarray, n: int, dt: float):
        super().__init__(endog, k_states=n, initialization="approximate_diffuse")
        self.Q1 = Q_continuous_white_noise(dim=n, dt=dt, spectral_density=1.0)
        self["design"] = np.eye(1, n)
        self["transition"] = kinematic_F(n, dt)
        self["selection"] = np.eye(n)

    @property
    def start_params(self):
        return np.array([0.0, np.log(0.01)])

    def update(self, params, **kwargs):
        params = np.clip(super().update(params, **kwargs), -30.0, 30.0)  # unit-scale data
        self["state_cov"] = np.exp(params[0]) * self.Q1
        self["obs_cov", 0, 0] = np.exp(params[1])


def fit_noise(z: np.ndarray, n: int, dt: float) -> tuple[float, float, np.ndarray]:
    """ML (q, r) for one coordinate and the last filtered state covariance (m units)."""
    z = np.asarray(z, float)
    scale = float(np.nanstd(np.diff(z))) or 1.0  # condition the optimiser: unit-scale data
    zs = (z - np.nanmean(z)) / scale
    mod = _KinematicSSM(zs, n, dt)
    best = None
    for start in ([0.0, np.log(0.01)], [4.0, np.log(0.1)], [-4.0, np.log(0.001)]):
        res = mod.fit(start_params=start, disp=False, method="lbfgs", maxiter=200)
        if best is None or res.llf > best.llf:
            best = res
    q, r = np.exp(best.params) * scale**2
    P = best.filtered_state_cov[:, :, -1] * scale**2
    return float(q), float(r), P


class KalmanPredictor:
    """Kalman filter on a cv or ca kinematic model per coordinate; predict(k) = H F^k x."""

    def __init__(self, model: str = "cv") -> None:
        if model not in DIMS:
            raise ValueError(f"unknown kinematic model {model!r} (cv or ca)")
        self.model = model
        self.name = f"kalman-{model}"
        self.rate_hz = 0.0
        self.q: dict[str, float] = {}
        self.r: dict[str, float] = {}
        self.P0: dict[str, np.ndarray] = {}
        self._kf: KalmanFilter | None = None
        self._Fk: dict[int, np.ndarray] = {}

    def fit(self, series_xy_m: np.ndarray, rate_hz: float) -> KalmanPredictor:
        xy = np.asarray(series_xy_m, float)
        self.rate_hz = float(rate_hz)
        n = DIMS[self.model]
        for i, ax in enumerate(AXES):
            z = xy[:, i].copy()
            z[np.isnan(xy).any(axis=1)] = np.nan
            self.q[ax], self.r[ax], self.P0[ax] = fit_noise(z, n, 1.0 / self.rate_hz)
        self._build()
        return self

    def _build(self) -> None:
        n = DIMS[self.model]
        dt = 1.0 / self.rate_hz
        kf = KalmanFilter(dim_x=2 * n, dim_z=2)
        F1 = kinematic_F(n, dt)
        kf.F = block_diag(F1, F1)
        kf.H = np.zeros((2, 2 * n))
        kf.H[0, 0] = kf.H[1, n] = 1.0
        kf.Q = block_diag(*[self.q[ax] * Q_continuous_white_noise(n, dt, 1.0) for ax in AXES])
        kf.R = np.diag([self.r[ax] for ax in AXES])
        self._kf = kf
        self._Fk = {}
        self.reset()

    @property
    def kf(self) -> KalmanFilter | None:
        """The filterpy KalmanFilter (F, H, Q, R; state x, x' (, x''), y, ... in m, m/s, m/s^2);
        None before fit."""
        return self._kf

    def reset(self) -> None:
        self._started = False
        self._t_last: float | None = None
        self._gap = 0

    def _start(self, s: tuple[float, float]) -> None:
        n = DIMS[self.model]
        kf = self._kf
        kf.x = np.zeros((2 * n, 1))
        kf.x[0, 0], kf.x[n, 0] = s
        kf.P = block_diag(*[self.P0[ax] for ax in AXES])
        self._started = True
        self._gap = 0

    def update(self, t_s: float, xy_m) -> None:
        if self._kf is None:
            raise RuntimeError(f"{self.name}: update() before fit()")
        s = sample_xy(xy_m)
        kf = self._kf
        if self._started:
            for _ in range(frames_skipped(self._t_last, t_s, self.rate_hz)):
                self._coast()
        self._t_last = t_s
        if s is None:
            if self._started:
                self._coast()
            return
        if not self._started or self._gap >= pause_frames(self.rate_hz):
            self._start(s)  # first frame, or a gap too long to trust the coasted state
            return
        # x_{t|t-1} = F x_{t-1},  P_{t|t-1} = F P F' + Q
        kf.predict()
        # K = P H' (H P H' + R)^-1,  x_t = x_{t|t-1} + K (z - H x_{t|t-1}),
        # P_t = (I - K H) P (I - K H)' + K R K'  (filterpy's Joseph form)
        kf.update(np.array([[s[0]], [s[1]]]))
        self._gap = 0

    def _coast(self) -> None:
        """One dropped frame on the model; beyond a pause the state is held (a kinematic model
        coasted for seconds diverges: the position goes as t^2 or t^3)."""
        if self._gap < pause_frames(self.rate_hz):
            self._kf.predict()
        self._gap += 1

    def predict(self, k: int) -> np.ndarray:
        if not self._started:
            raise RuntimeError(f"{self.name}: predict() before any measurement")
        if k not in self._Fk:
            self._Fk[k] = self._kf.H @ np.linalg.matrix_power(self._kf.F, k)
        # z_{t+k|t} = H F^k x_{t|t}
        return (self._Fk[k] @ self._kf.x)[:, 0]

    def describe(self) -> dict:
        """Kinematic models are not stationary processes (stationary: None); what must hold is
        that the filter itself is stable: largest steady-state pole < 1."""
        n = DIMS[self.model]
        dt = 1.0 / self.rate_hz
        poles = {ax: steady_state_pole(kinematic_F(n, dt), np.eye(1, n),
                                       self.q[ax] * Q_continuous_white_noise(n, dt, 1.0),
                                       np.array([[self.r[ax]]])) for ax in AXES}
        return {"order": {ax: n for ax in AXES}, "coefficients": None, "sigma2": None,
                "bic": None, "stationary": None, "filter_pole": poles,
                "filter_stable": {ax: poles[ax] < 1 for ax in AXES},
                "q": dict(self.q), "r": dict(self.r)}

    def to_dict(self) -> dict:
        return {"format": FORMAT, "name": self.name, "rate_hz": self.rate_hz,
                "q": self.q, "r": self.r,
                "P0": {ax: self.P0[ax].tolist() for ax in AXES}}

    @classmethod
    def from_dict(cls, d: dict) -> KalmanPredictor:
        p = cls(d["name"].split("-")[1])
        p.rate_hz = d["rate_hz"]
        p.q, p.r = dict(d["q"]), dict(d["r"])
        p.P0 = {ax: np.asarray(d["P0"][ax], float) for ax in AXES}
        p._build()
        return p
