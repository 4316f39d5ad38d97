"""Time-delay SRIVC: estimate the input delay tau together with B(s)/A(s), or with a gain only.

The problem is separable (docs/reference.md §5): for a given tau, SRIVC (or, with the
dynamics held fixed, a one-parameter least squares for the gain) gives the best model, so
the loss is a profile V(tau).  V is multimodal in tau, hence

1. a grid of ``n_grid`` delays over [0, max_delay] (``DelaySearch``; SRIVC at each,
   warm-started along the grid, restarted from least squares when the warm start fails),
   keep the lowest loss;
2. alternate Gauss–Newton steps on tau, using the sensitivity d x_hat / d tau = -d x_hat/dt,
   halving each step until the loss drops and clamping to the bounds, with SRIVC (or the
   gain) re-estimated at each accepted tau;
3. a 95 % interval from the profile likelihood N ln V(tau) - N ln V(tau_hat) <= c 3.84
   (chi^2_1), walked outward from tau_hat in steps of the standard deviation and
   interpolated, clamped to [0, max_delay].  The profile re-fits A and B at every tau, so
   the delay/fast-pole trade-off widens it; c >= 1 corrects the white-noise likelihood for
   coloured residuals (slow sensor noise, and the structured residual an inexact model
   leaves): c = var_sandwich(tau) / var_white(tau) from the Jacobian J over (A, B, tau)
   and an AR(p) model of the residuals (p by BIC, <= 10), the sandwich
   (J'J)^-1 J' Sigma_e J (J'J)^-1 with Sigma_e = s_w^2 H H' (H the AR impulse response,
   so J'H is one anti-causal filter pass).  When y had its rest level (the mean before the
   first command change) subtracted, the estimate inherits that mean's noise, which slow
   noise correlates over the whole record: the sandwich then uses J - w 1'J (w the
   rest-mean weights; ``coloured_covariance``).  The delay is flagged not identifiable
   (``DelayEstimate.warning``) when the interval reaches the max-delay bound or is wider
   than half the model's slowest time constant 1 / min |pole| (the record cannot tell the
   delay from the dynamics).

Fractional delays are exact with a zero-order-hold input (``sysid.filters``).
``check_model`` is the final stability and sanity gate; it raises ``IdentificationFailed``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.signal

from sysid.filters import shift_input
from sysid.options import DelaySearch, IdentifyOptions, ModelStructure
from sysid.srivc import SrivcResult, StopRule, nrmse_fit, output_jacobian, simulate, srivc

CHI2_1_95 = 3.841458820694124
"""95 % quantile of chi^2 with one degree of freedom (the delay's profile-likelihood interval)."""

GRID_STOP = StopRule(max_iter=10, tol=1e-4)
"""SRIVC at a grid delay: loose, the grid only ranks delays."""
PROFILE_STOP = StopRule(max_iter=30, tol=1e-7)
"""SRIVC at a delay of the interval walk: the profile loss to a few digits."""


class IdentificationFailed(RuntimeError):
    """The computation ran but its result failed a stability or sanity check."""


@dataclass(frozen=True)
class DelayEstimate:
    """Delay, its 95 % interval, and the model at that delay."""

    model: SrivcResult
    delay_s: float
    delay_ci_s: tuple[float, float] | None
    delay_std_s: float
    covariance: np.ndarray
    parameter_names: tuple[str, ...]
    gn_iterations: int
    converged: bool
    grid_s: np.ndarray
    grid_loss: np.ndarray
    inflation: float = 1.0
    warning: str | None = None


def unit_gain_shape(poles, zeros) -> tuple[np.ndarray, np.ndarray]:
    """(num, den) of prod(s - z) / prod(s - p), scaled to unit DC gain when that is finite."""
    den = np.real(np.poly(np.asarray(poles, complex)))
    num = np.real(np.poly(np.asarray(zeros, complex))) if len(zeros) else np.array([1.0])
    if abs(den[-1]) > 0 and abs(num[-1]) > 0:
        num = num * den[-1] / num[-1]
    return num, den


def _mse(y, x) -> float:
    return float(np.mean((y - x) ** 2))


def _fixed_gain(num0, den0, t, u, y, tau):
    """Least-squares gain K of K * num0/den0 at delay tau; returns (K, x_hat, loss)."""
    g, _ = simulate(num0, den0, t, u, tau)
    gg = float(g @ g)
    K = float(g @ y) / gg if gg > 0 else 0.0
    x = K * g
    return K, x, _mse(y, x)


def _as_result(num, den, y, x, tau, iterations, converged, cov) -> SrivcResult:
    return SrivcResult(
        num=np.asarray(num, float),
        den=np.asarray(den, float),
        covariance=cov,
        iterations=iterations,
        converged=converged,
        fit=nrmse_fit(y, x),
        loss=_mse(y, x),
        delay_s=float(tau),
        y_hat=x,
    )


def _srivc_at(t, u, y, structure: ModelStructure, tau, init=None, stop=StopRule(),
              fallback=True):
    """SRIVC at delay tau; an unstable warm start falls back to the least-squares start."""
    n, m = structure.n_poles, structure.n_zeros
    res = None
    if init is not None:
        try:
            res = srivc(t, u, y, n, m, tau, init=init, stop=stop)
        except np.linalg.LinAlgError:
            res = None
        if res is not None and not np.isfinite(res.loss):
            res = None
        if res is not None and not res.stable and fallback:
            res = None
    if res is None:
        try:
            res = srivc(t, u, y, n, m, tau, stop=stop)
        except np.linalg.LinAlgError:
            return None
    return res if np.isfinite(res.loss) else None


MAX_AR_ORDER = 10
"""Largest AR order of the residual model behind the coloured-noise correction."""


def residual_ar(e: np.ndarray, max_order: int = MAX_AR_ORDER) -> tuple[np.ndarray, float]:
    """AR polynomial [1, a_1..a_p] (BIC order, least squares) and innovation variance of e."""
    e = np.asarray(e, float) - np.mean(e)
    N = e.size
    best = (N * np.log(max(np.mean(e**2), 1e-300)), np.array([1.0]), float(np.mean(e**2)))
    for p in range(1, min(max_order, N // 10) + 1):
        X = np.column_stack([e[p - i - 1 : N - i - 1] for i in range(p)])
        coef, *_ = np.linalg.lstsq(X, e[p:], rcond=None)
        s2 = float(np.mean((e[p:] - X @ coef) ** 2))
        bic = (N - p) * np.log(max(s2, 1e-300)) + p * np.log(N - p)
        if bic < best[0]:
            best = (bic, np.concatenate([[1.0], -coef]), s2)
    return best[1], best[2]


def coloured_covariance(J: np.ndarray, e: np.ndarray, rest: np.ndarray | None = None
                        ) -> np.ndarray:
    """Sandwich covariance of least-squares parameters under AR(p) residual noise (see doc).

    ``rest`` (boolean mask) marks the samples whose mean was subtracted from y before the
    fit (``identify``'s rest level): the estimate then sees e - mean(e[rest]), i.e. it is
    (J'J)^-1 J_eff' e with J_eff = J - w 1'J (w the rest-mean weights), and that offset's
    noise, strongly correlated under slow noise, enters the covariance.
    """
    a, s2w = residual_ar(e)
    if np.any(np.abs(np.roots(a)) >= 1.0):  # a non-stationary fit: no finite long-run variance
        return np.full((J.shape[1], J.shape[1]), np.inf)
    bread = np.linalg.pinv(J.T @ J)
    if rest is not None and np.any(rest):
        # J_eff = J - w 1'J, w the rest-mean weights
        J = J - np.outer(rest / np.count_nonzero(rest), J.sum(axis=0))
    # H' J with H = 1/a(q) causal: one anti-causal filter pass
    HJ = scipy.signal.lfilter([1.0], a, J[::-1], axis=0)[::-1]
    # cov = (J'J)^-1 J' Sigma_e J (J'J)^-1,  Sigma_e = s_w^2 H H'
    return bread @ (s2w * HJ.T @ HJ) @ bread


def _profile_ci(profile, tau_hat, loss_hat, n_samples, std, lo, hi, threshold=CHI2_1_95):
    """Profile-likelihood interval (N ln V rise <= threshold) walked out in steps of ``std``."""
    # {tau : N ln V(tau) - N ln V(tau_hat) <= threshold}, ends interpolated linearly
    j_hat = n_samples * np.log(loss_hat)
    ladder = np.array([0.5, 1, 1.5, 2, 2.5, 3, 4, 5, 7, 10, 15, 22, 33, 50, 75, 110])
    ends = []
    for sign, bound in ((-1.0, lo), (1.0, hi)):
        prev_tau, prev_j = tau_hat, 0.0
        end = bound
        for c in ladder:
            tau = tau_hat + sign * c * std
            tau = min(max(tau, lo), hi)
            loss = profile(tau)
            dj = n_samples * np.log(loss) - j_hat if np.isfinite(loss) else np.inf
            if dj > threshold:
                frac = (threshold - prev_j) / (dj - prev_j) if np.isfinite(dj) else 0.0
                end = prev_tau + frac * (tau - prev_tau)
                break
            prev_tau, prev_j = tau, max(dj, 0.0)
            if tau == bound:
                break
        ends.append(float(end))
    return ends[0], ends[1]


def _grid_search(fit_at, grid):
    """Fit at every grid delay (warm-started); the lowest-loss stable fit and the grid losses."""
    grid_loss = np.full(grid.size, np.inf)
    best = None
    init = None
    restart = True  # stop least-squares restarts inside a run of unstable grid points
    for i, tau in enumerate(grid):
        res = fit_at(tau, init, stop=GRID_STOP, fallback=restart)
        if res is None:
            continue
        grid_loss[i] = res.loss
        restart = res.stable
        if res.stable:
            init = (res.num, res.den)
        if res.stable and (best is None or res.loss < best.loss):
            best = res
    if best is None:
        raise IdentificationFailed("no delay in [0, max-delay] gave a stable model")
    return best, grid_loss


def _line_search(fit_at, res, tau, step, lo, hi):
    """Halve the tau step until the re-fitted loss drops; (accepted fit or None, its tau)."""
    alpha = 1.0
    cand = tau
    for _ in range(30):
        # tau_new = clamp(tau + alpha step, lo, hi), alpha = 1, 1/2, 1/4, ...
        cand = min(max(tau + alpha * step, lo), hi)
        if cand == tau:
            break
        new = fit_at(cand, (res.num, res.den))
        if new is not None and new.stable and new.loss < res.loss:
            return new, cand
        alpha *= 0.5
    return None, cand


def _gauss_newton(fit_at, jacobian, start, y, bounds_s, tol_tau, max_gn):
    """Gauss–Newton steps on tau from ``start`` = (fit, tau) within ``bounds_s`` = (lo, hi);
    (fit, tau, iterations, converged)."""
    res, tau = start
    lo, hi = bounds_s
    N = y.size
    converged = False
    gn_iterations = 0
    for it in range(1, max_gn + 1):
        gn_iterations = it
        # J = d x_hat / d[theta, tau], its last column -d x_hat/dt (``output_jacobian``)
        x, J = jacobian(res, tau)
        d = 1.0 / np.maximum(np.linalg.norm(J, axis=0), 1e-300)
        # delta = argmin ||J delta - (y - x_hat)||; its tau entry is the variable-projection
        # step on the profile V(tau)
        step = float(np.linalg.lstsq(J * d, y - x, rcond=None)[0][-1] * d[-1])
        Jd = J * d
        # var(tau) = [(J'J)^-1]_tau,tau * sum (y - x_hat)^2 / N
        var_tau = np.linalg.pinv(Jd.T @ Jd)[-1, -1] * d[-1] ** 2 * np.sum((y - x) ** 2) / N
        # stop once |step| < max(tol_tau, 1e-3 std(tau)): negligible against tau's precision
        if abs(step) < max(tol_tau, 1e-3 * np.sqrt(max(var_tau, 0.0))):
            converged = True
            break
        accepted, cand = _line_search(fit_at, res, tau, step, lo, hi)
        if accepted is None:
            converged = True
            break
        moved = abs(cand - tau)
        res, tau = accepted, cand
        if moved < tol_tau:
            converged = True
            break
    return res, tau, gn_iterations, converged


def _delay_covariance(J, e, rest=None):
    """Parameter covariance (coloured-noise sandwich, never below white) and tau's inflation.

    The inflation is relative to the white-noise variance without the rest offset, which is
    what the curvature of the profile likelihood alone implies.
    """
    dof = max(e.size - J.shape[1], 1)
    sigma2 = float(np.sum(e**2)) / dof
    # white = sigma^2 (J'J)^-1
    white = sigma2 * np.linalg.pinv(J.T @ J)
    cov = coloured_covariance(J, e, rest)
    # c = var_sandwich(tau) / var_white(tau)
    inflation = float(cov[-1, -1] / white[-1, -1]) if white[-1, -1] > 0 else np.inf
    if not np.isfinite(inflation) or inflation < 1.0:
        cov, inflation = (white, 1.0) if np.isfinite(inflation) else (cov, inflation)
    return cov, inflation


def _identifiability_warning(ci, hi, res) -> str | None:
    """Why the delay is not identifiable (interval hits the bound or outgrows the dynamics)."""
    unit_s = 0.5 / float(np.min(np.abs(res.poles)))
    if ci[1] >= hi * (1 - 1e-9):
        return (f"delay not identifiable: its 95 % interval reaches the --max-delay bound "
                f"{hi:g} s")
    if ci[1] - ci[0] > unit_s:
        return (f"delay not identifiable: its 95 % interval {1e3 * ci[0]:.1f}.."
                f"{1e3 * ci[1]:.1f} ms is wider than half the model's slowest time constant, "
                f"{1e3 * unit_s:.1f} ms (the delay trades against the dynamics)")
    return None


def _profile(t, u, y, structure: ModelStructure, shape, warm):
    """Profile loss V(tau) and parameter names: the gain for a fixed ``shape``, else SRIVC."""
    if shape is not None:
        num0, den0 = shape
        names: tuple[str, ...] = ("gain", "delay_s")

        def profile(tt):
            return _fixed_gain(num0, den0, t, u, y, tt)[2]

    else:
        names = structure.parameter_names + ("delay_s",)

        def profile(tt):
            r2 = _srivc_at(t, u, y, structure, tt, init=warm, stop=PROFILE_STOP)
            return r2.loss if r2 is not None else np.inf

    return profile, names


def _fit_and_jacobian(t, u, y, structure: ModelStructure, shape):
    """``fit_at(tau, init, stop, fallback)`` -> the best model at tau (or None), and
    ``jacobian(fit, tau)`` -> (x_hat, d x_hat / d[parameters, tau]): SRIVC, or the gain of a
    fixed unit-gain ``shape`` = (num0, den0)."""
    if shape is not None:
        num0, den0 = shape

        def fit_at(tau, init=None, stop=None, fallback=None):
            K, x, _ = _fixed_gain(num0, den0, t, u, y, tau)
            return _as_result(K * num0, den0, y, x, tau, 1, True, np.zeros((1, 1)))

        def jacobian(res, tau):
            K = res.num[0] / num0[0]
            g, dg = simulate(num0, den0, t, u, tau)
            # x_hat = K g(t - tau): d/dK = g, d/dtau = -K dg/dt
            return K * g, np.column_stack([g, -K * dg])

    else:

        def fit_at(tau, init=None, stop=StopRule(), fallback=True):
            return _srivc_at(t, u, y, structure, tau, init=init, stop=stop, fallback=fallback)

        def jacobian(res, tau):
            return output_jacobian(res.num, res.den, t, u, tau)

    return fit_at, jacobian


def _interval(profile, jacobian, res, tau, y, rest, h, hi):
    """Covariance, tau's std, its noise inflation and the 95 % profile interval at (res, tau)."""
    cov, inflation = _delay_covariance(jacobian(res, tau)[1], y - res.y_hat, rest)
    std = float(np.sqrt(max(cov[-1, -1], 0.0)))
    step_std = std if np.isfinite(std) and std > 1e-6 * h else 0.1 * h
    if not np.isfinite(step_std):
        step_std = 0.05 * hi
    ci = _profile_ci(profile, tau, res.loss, y.size, step_std, 0.0, hi, CHI2_1_95 * inflation)
    return cov, std, inflation, ci


def estimate_delay(
    t,
    u,
    y,
    structure: ModelStructure = ModelStructure(),
    search: DelaySearch = DelaySearch(),
    dynamics: tuple[np.ndarray, np.ndarray] | None = None,
    rest_until_s: float | None = None,
) -> DelayEstimate:
    """Grid + Gauss–Newton delay estimate; ``dynamics=(poles, zeros)`` fixes A and B's shape.

    ``rest_until_s``: y had the mean of its samples before this time (s, the record's clock)
    subtracted, as ``identify`` does; the interval then includes that offset's noise.
    """
    rest = None if rest_until_s is None else np.asarray(t, float) < rest_until_s
    u = shift_input(u, t[0])
    t = np.asarray(t, float) - t[0]
    y = np.asarray(y, float)
    h = float(np.median(np.diff(t)))
    hi = float(search.max_delay_s)
    grid = np.linspace(0.0, hi, search.n_grid)
    shape = unit_gain_shape(*dynamics) if dynamics is not None else None
    fit_at, jacobian = _fit_and_jacobian(t, u, y, structure, shape)

    best, grid_loss = _grid_search(fit_at, grid)
    start = (fit_at(best.delay_s, (best.num, best.den)) or best, best.delay_s)
    res, tau, gn_iterations, converged = _gauss_newton(
        fit_at, jacobian, start, y, (0.0, hi), 1e-7 * h, search.max_gauss_newton)

    profile, names = _profile(t, u, y, structure, shape, (res.num, res.den))
    cov, std, inflation, ci = _interval(profile, jacobian, res, tau, y, rest, h, hi)
    return DelayEstimate(
        model=res,
        delay_s=float(tau),
        delay_ci_s=ci,
        delay_std_s=std,
        covariance=cov,
        parameter_names=names,
        gn_iterations=gn_iterations,
        converged=converged and res.converged,
        grid_s=grid,
        grid_loss=grid_loss,
        inflation=inflation,
        warning=_identifiability_warning(ci, hi, res),
    )


def check_model(
    res: SrivcResult,
    sample_rate_hz: float,
    delay_s: float = 0.0,
    max_delay_s: float | None = None,
    min_fit: float = IdentifyOptions().min_fit,
) -> None:
    """Raise IdentificationFailed unless the model is stable, slower than Nyquist and fits."""
    poles = res.poles
    if not np.all(np.isfinite(res.num)) or not np.all(np.isfinite(res.den)):
        raise IdentificationFailed("estimate is not finite (runaway coefficients)")
    if np.any(poles.real >= 0):
        worst = poles[np.argmax(poles.real)]
        raise IdentificationFailed(f"estimated model is unstable (pole at {worst:.4g})")
    nyquist_rad_s = np.pi * sample_rate_hz
    if np.max(np.abs(poles)) > nyquist_rad_s:
        raise IdentificationFailed(
            f"runaway estimate: pole |{np.max(np.abs(poles)):.4g}| rad/s beyond the Nyquist "
            f"frequency {nyquist_rad_s:.4g} rad/s of the data"
        )
    if not res.converged:
        raise IdentificationFailed(f"SRIVC did not converge in {res.iterations} iterations")
    if not np.isfinite(res.fit) or res.fit < min_fit:
        raise IdentificationFailed(f"fit NRMSE {res.fit:.3f} below the sanity limit {min_fit}")
    if max_delay_s is not None and max_delay_s > 0 and delay_s >= max_delay_s * (1 - 1e-9):
        raise IdentificationFailed(
            f"delay estimate hit the --max-delay bound {max_delay_s:g} s; raise the bound"
        )
