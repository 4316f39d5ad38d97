"""Online skill gating: a StreamingPredictor wrapper that, per axis, learns from the frames
as they arrive how much of the wrapped prediction to trust, and shrinks it toward hold (the
last measurement) when prediction stops paying.

A *mix*, not a switch. With h the last measurement (hold) and p the wrapped predictor's
k-step prediction, the output is

    x_hat = h + g (p - h),   0 <= g <= 1.

g is the least-squares blend of the two (Bates-Granger forecast combination): the slope of
the realised hold error z - h on the predicted increment p - h over the scored frames, with
exponential forgetting (time constant tau_s), shrunk toward prior_gain = 1 (the fitted model
as it is, the paper's behaviour) by prior_s seconds of pseudo-frames that fade with the same
forgetting, so the stream itself decides after a few seconds.

Why a mix: g = 1 is the model, g = 0 is hold, and every g in between is the MSE-optimal
compromise for the recent past; a switch chatters between the two when they are close
(costly in a closed loop) and cannot express "the model's increment is right in direction
but too large" (noise amplified). g is clipped to [0, 1]: never extrapolate past the model,
never reverse it. The slope enters at its lower confidence bound r - z se(r) (se from the
regression's residual over about w / k independent k-step errors): clipping at 0 alone
leaves a useless model a positive g on average (about 0.4 se), and `--preview`, which
differentiates the trajectory twice, turns that leak into noise (tests/test_stabilizer_gate.py).

One g per axis serves every horizon: the regression is pooled over all the horizons asked
for. A closed loop asks several (`--preview` differentiates the predicted trajectory over
k-1, k, k+1, `--mpc` reads its whole horizon ahead), and a g that differed between neighbouring
horizons would put a kink into that trajectory, whose second difference the lag inversion
amplifies by 1 / T^2. With one horizon this is the per-horizon slope.
Pure numerics; O(number of horizons) per tick.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from predict.stream import frames_skipped, sample_xy

# Chosen on the shared Vicon recordings (each gated model fitted on the others) and on
# simulated Table-3 AR(11) streams (benchmarks/predict_real_bench.py, section 3, and
# benchmarks/stabilize_bench.py gate; README figures). tau is a trade: long enough to
# average the k-step errors, short enough to follow a change of activity. The prior sits at
# g = 1, not 0.5, because every closed-loop run starts afresh and a prior at 0.5 gives away
# the model's reduction in its first seconds; z = 0.5 rather than 1 because on short runs
# se is large and z = 1 gives away more of the reduction where the model is right.
GATE_TAU_S = 4.0  # memory of the skill estimate: recent enough to follow a change of activity
GATE_PRIOR_S = 2.0  # strength of the prior (pseudo-frames = rate * this), fading as tau
GATE_PRIOR_GAIN = 1.0  # the prior: the fitted model as it is, until the stream says otherwise
GATE_CONFIDENCE_Z = 0.5  # the stream's slope counts at its lower confidence bound, r - z se(r)


class GatedPredictor:
    """Wraps a fitted StreamingPredictor; predict(k) = hold + g (inner.predict(k) - hold) with
    g per axis learnt online from the k-step errors of the stream at every horizon asked
    (see module doc)."""

    def __init__(self, inner, rate_hz: float | None = None, tau_s: float = GATE_TAU_S,
                 prior_s: float = GATE_PRIOR_S, prior_gain: float = GATE_PRIOR_GAIN,
                 confidence_z: float = GATE_CONFIDENCE_Z) -> None:
        self.inner = inner
        self.name = getattr(inner, "name", "predictor")
        self.rate_hz = float(rate_hz if rate_hz is not None else getattr(inner, "rate_hz", 0.0))
        self.tau_s = float(tau_s)
        self.prior_s = float(prior_s)
        self.prior_gain = float(prior_gain)
        self.confidence_z = float(confidence_z)
        self._ks: set[int] = set()
        self.reset()

    # --- Predictor (fit / persistence delegate to the wrapped predictor) -------------------
    def fit(self, series_xy_m: np.ndarray, rate_hz: float) -> GatedPredictor:
        self.inner.fit(series_xy_m, rate_hz)
        self.rate_hz = float(rate_hz)
        self.reset()
        return self

    def describe(self) -> dict:
        d = dict(self.inner.describe()) if hasattr(self.inner, "describe") else {}
        d["gate"] = self.gate_config()
        return d

    def gate_config(self) -> dict:
        return {"mode": "mix toward hold", "tau_s": self.tau_s, "prior_s": self.prior_s,
                "prior_gain": self.prior_gain, "confidence_z": self.confidence_z}

    def to_dict(self) -> dict:
        d = dict(self.inner.to_dict())
        d["gate"] = {"tau_s": self.tau_s, "prior_s": self.prior_s,
                     "prior_gain": self.prior_gain, "confidence_z": self.confidence_z}
        return d

    # --- streaming -------------------------------------------------------------------------
    @property
    def _lam(self) -> float:
        # lambda = exp(-T / tau), T = 1 / rate: a frame's weight falls to 1/e after tau_s
        return math.exp(-1.0 / (self.tau_s * self.rate_hz)) if self.rate_hz else 0.0

    def reset(self) -> None:
        self.inner.reset()
        self._frame = -1
        self._t_last: float | None = None
        self._hold: tuple[float, float] | None = None
        self._state = {k: self._new_state() for k in self._ks}

    @staticmethod
    def _new_state() -> dict:
        # pending: (frame made, hold, prediction); s_zp, s_pp per axis; w = effective count
        return {"pending": deque(), "p": None, "s_zp": [0.0, 0.0], "s_pp": [0.0, 0.0],
                "s_zz": [0.0, 0.0], "w": 0.0, "decay": 1.0}

    def _track(self, k: int) -> dict:
        if k not in self._state:
            self._ks.add(k)
            st = self._state[k] = self._new_state()
            if self._hold is not None:
                st["p"] = tuple(map(float, self.inner.predict(k)))
                st["pending"].append((self._frame, self._hold, st["p"]))
        return self._state[k]

    def update(self, t_s: float, xy_m) -> None:
        self.inner.update(t_s, xy_m)
        self._frame += 1 + frames_skipped(self._t_last, t_s, self.rate_hz)
        self._t_last = t_s
        s = sample_xy(xy_m)
        lam = self._lam
        for k, st in self._state.items():
            pend = st["pending"]
            while pend and pend[0][0] < self._frame - k:
                pend.popleft()  # its target frame was dropped
            if s is not None and pend and pend[0][0] == self._frame - k:
                _, h, p = pend.popleft()
                for i in range(2):
                    # the prediction made k frames ago is scored now: dp = p - h, dz = z - h
                    dp, dz = p[i] - h[i], s[i] - h[i]
                    # S_zp <- lambda S_zp + dz dp,  S_zz <- lambda S_zz + dz^2,
                    # S_pp <- lambda S_pp + dp^2
                    st["s_zp"][i] = lam * st["s_zp"][i] + dz * dp
                    st["s_zz"][i] = lam * st["s_zz"][i] + dz * dz
                    st["s_pp"][i] = lam * st["s_pp"][i] + dp * dp
                # w <- lambda w + 1 (scored frames, forgetting-weighted)
                st["w"] = lam * st["w"] + 1.0
                st["decay"] *= lam
        if s is not None:
            self._hold = s
        if self._hold is None:
            return
        for k, st in self._state.items():
            st["p"] = tuple(map(float, self.inner.predict(k)))
            st["pending"].append((self._frame, self._hold, st["p"]))

    def gains(self, k: int) -> tuple[float, float]:
        """The current blend g per axis (1 = the model, 0 = hold), one for the whole predicted
        trajectory: the regression pooled over every horizon asked so far (k included)."""
        self._track(k)
        states = self._state.values()
        w = max(st["w"] for st in states)
        # overlapping k-step errors: about w / k of them are independent, n_eff = w / mean(k)
        n_eff = w / max(1.0, float(np.mean(list(self._state))))
        return pooled_gains([(st["s_zp"], st["s_pp"], st["s_zz"]) for st in states], w, n_eff,
                            self.prior_s * self.rate_hz * min(st["decay"] for st in states),
                            self.prior_gain, self.confidence_z)

    def predict(self, k: int) -> np.ndarray:
        if self._hold is None:
            raise RuntimeError(f"{self.name}: predict() before any measurement")
        st = self._track(k)
        g = self.gains(k)
        h, p = self._hold, st["p"]
        # x_hat = h + g (p - h)
        return np.array((h[0] + g[0] * (p[0] - h[0]), h[1] + g[1] * (p[1] - h[1])))


def pooled_gains(sums, w: float, n_eff: float, n_prior: float, prior_gain: float,
                 z: float) -> tuple[float, float]:
    """The blend g per axis, clipped to [0, 1]: the lower confidence bound r - z se(r) of the
    least-squares slope over the horizons' (s_zp, s_pp, s_zz) sums, pooled, shrunk toward
    prior_gain by n_prior pseudo-frames; prior_gain where nothing was scored yet.
    w: scored frames (forgetting-weighted); n_eff: the independent ones among them.

    Example: increments twice the realised ones (z - h = (p - h) / 2 exactly) in x, and
    nothing scored in y yet, without a prior:

    >>> pooled_gains([((2.0, 0.0), (4.0, 0.0), (1.0, 0.0))], 100.0, 50.0, 0.0, 1.0, 0.5)
    (0.5, 1.0)
    """
    out = []
    for i in range(2):
        s_pp = sum(pp[i] for _, pp, _ in sums)
        if s_pp > 0 and n_eff > 1:
            s_zp = sum(zp[i] for zp, _, _ in sums)
            # r = S_zp / S_pp  (least-squares slope of dz on dp, through the origin)
            r = s_zp / s_pp
            # RSS = S_zz - r S_zp
            resid = max(0.0, sum(zz[i] for _, _, zz in sums) - s_zp * r)
            # r_lo = r - z se(r),  se(r)^2 = RSS / S_pp / (n_eff - 1)
            r_lo = r - z * math.sqrt(resid / s_pp / (n_eff - 1))
            # g = (w r_lo + n_prior g_prior) / (w + n_prior)
            g = (w * r_lo + n_prior * prior_gain) / (w + n_prior)
        else:
            g = prior_gain
        out.append(min(1.0, max(0.0, g)))
    return out[0], out[1]
