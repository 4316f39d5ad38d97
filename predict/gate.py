"""Online skill gating: a StreamingPredictor wrapper that, per axis, learns from the frames
as they arrive how much of the wrapped prediction to trust, and shrinks it toward hold (the
last measurement) when prediction stops paying.

Design (issue 10 item 5): a *mix*, not a switch. The output is

    x_hat = h + g (p - h),   0 <= g <= 1,

h the last measurement (hold), p the wrapped predictor's k-step prediction. g is the
least-squares blend of the two (Bates-Granger forecast combination): the regression slope of
the realised hold error z - h on the predicted increment p - h, over the scored frames with
exponential forgetting (time constant tau_s), shrunk toward prior_gain = 1 (the fitted model
as it is, the paper's behaviour) by prior_s seconds of pseudo-frames that fade with the same
forgetting, so the stream itself decides after a few seconds. Why a mix:
g = 1 is the model, g = 0 is hold, and every g in between is the MSE-optimal compromise for
the recent past; a switch chatters between the two when they are close (costly in a closed
loop) and cannot express "the model's increment is right in direction but too large" (noise
amplified), which is exactly the shrug case. g is clipped to [0, 1]: never extrapolate past
the model, never reverse it. The stream's slope enters at its lower confidence bound
r - z se(r) (z = GATE_CONFIDENCE_Z; se from the regression's residual, over w / k
independent k-step errors): clipping at 0 alone leaves a useless model a positive g on
average (about 0.4 se), and --preview, which differentiates the trajectory twice, turns
that leak into noise (a pure-noise predictor under --preview: 1.05-1.09x hold's error with
z = 0, 1.00-1.02x with z = 0.5; tests/test_stabilizer_gate.py).
One g per axis serves every horizon: the regression is pooled over all the horizons asked
for. A closed loop asks several (--preview differentiates the predicted trajectory over
k-1, k, k+1, --mpc reads 14 frames ahead), and a g that differed between neighbouring
horizons would put a kink into that trajectory, whose second difference the lag inversion
amplifies by 1 / T^2. With one horizon this is the per-horizon slope.
Pure numerics; O(number of horizons) per tick.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from predict.stream import frames_skipped, sample_xy

# Chosen on the six shared Vicon recordings (each gated model fitted on the other five) and on
# simulated Table-3 AR(11) streams: tau 4 s with a 2 s prior keeps the true Table-3 model
# within 0.3 % of its MAE and held-out shrugs below hold (benchmarks/predict_real_bench.py
# section 3: gated/hold <= 0.97 per axis). The prior is at g = 1, not 0.5: in the closed loop
# (benchmarks/stabilize_bench.py gate; 4-8 s runs, every one starting afresh) a prior at 0.5
# gave away 5-10 % of the arm raises' reduction in the first seconds of every run, while the
# shrugs stayed below none either way. z = 0.5 rather than 1: at z = 1 the 4-8 s arm raises
# kept only 89 % of the best configuration's reduction (their se is large), at 0.5 93 %.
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
                    dp, dz = p[i] - h[i], s[i] - h[i]
                    st["s_zp"][i] = lam * st["s_zp"][i] + dz * dp
                    st["s_zz"][i] = lam * st["s_zz"][i] + dz * dz
                    st["s_pp"][i] = lam * st["s_pp"][i] + dp * dp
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
        # overlapping k-step errors: about w / k of them are independent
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
        return np.array((h[0] + g[0] * (p[0] - h[0]), h[1] + g[1] * (p[1] - h[1])))


def pooled_gains(sums, w: float, n_eff: float, n_prior: float, prior_gain: float,
                 z: float) -> tuple[float, float]:
    """Per axis, g = (w r_lo + n_prior prior_gain) / (w + n_prior) clipped to [0, 1]: r_lo =
    r - z se(r) the lower confidence bound of the least-squares slope r = sum(s_zp) /
    sum(s_pp) pooled over the horizons' (s_zp, s_pp, s_zz) sums, se^2 = (residual / s_pp) /
    n_eff; prior_gain where nothing was scored yet. w: scored frames (forgetting-weighted)."""
    out = []
    for i in range(2):
        s_pp = sum(pp[i] for _, pp, _ in sums)
        if s_pp > 0 and n_eff > 1:
            s_zp = sum(zp[i] for zp, _, _ in sums)
            r = s_zp / s_pp
            resid = max(0.0, sum(zz[i] for _, _, zz in sums) - s_zp * r)
            r_lo = r - z * math.sqrt(resid / s_pp / (n_eff - 1))
            g = (w * r_lo + n_prior * prior_gain) / (w + n_prior)
        else:
            g = prior_gain
        out.append(min(1.0, max(0.0, g)))
    return out[0], out[1]
