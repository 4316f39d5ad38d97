"""Time-delay SRIVC: estimate the input delay tau together with B(s)/A(s), or with a gain only.

The problem is separable (docs/reference.md §5): for a given tau, SRIVC (or, with the
dynamics held fixed, a one-parameter least squares for the gain) gives the best model, so
the loss is a profile V(tau).  V is multimodal in tau, hence

1. a grid of ``n_grid`` delays over [0, max_delay] (SRIVC at each, warm-started along the
   grid, restarted from least squares when the warm start fails), keep the lowest loss;
2. alternate Gauss–Newton steps on tau, using the sensitivity d x_hat / d tau = -d x_hat/dt,
   halving each step until the loss drops and clamping to the bounds, with SRIVC (or the
   gain) re-estimated at each accepted tau;
3. a 95 % interval from the profile likelihood N ln V(tau) - N ln V(tau_hat) <= 3.84 (chi^2_1),
   walked outward from tau_hat in steps of the Gauss–Newton (Fisher) standard deviation and
   interpolated, clamped to [0, max_delay]; it is wide when the record cannot separate the
   delay from the fast poles, which is the honest answer.

Fractional delays are exact with a zero-order-hold input (``sysid.filters``).
``check_model`` is the final stability and sanity gate; it raises ``IdentificationFailed``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sysid.srivc import SrivcResult, nrmse_fit, output_jacobian, simulate, srivc

CHI2_1_95 = 3.841458820694124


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


def _srivc_at(t, u, y, n, m, tau, init=None, max_iter=50, tol=1e-9, fallback=True):
    """SRIVC at delay tau; an unstable warm start falls back to the least-squares start."""
    res = None
    if init is not None:
        try:
            res = srivc(t, u, y, n, m, tau, init=init, max_iter=max_iter, tol=tol)
        except np.linalg.LinAlgError:
            res = None
        if res is not None and not np.isfinite(res.loss):
            res = None
        if res is not None and not res.stable and fallback:
            res = None
    if res is None:
        try:
            res = srivc(t, u, y, n, m, tau, max_iter=max_iter, tol=tol)
        except np.linalg.LinAlgError:
            return None
    return res if np.isfinite(res.loss) else None


def _profile_ci(profile, tau_hat, loss_hat, n_samples, std, lo, hi):
    """95 % profile-likelihood interval walked outward from tau_hat in steps of ``std``."""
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
            if dj > CHI2_1_95:
                frac = (CHI2_1_95 - prev_j) / (dj - prev_j) if np.isfinite(dj) else 0.0
                end = prev_tau + frac * (tau - prev_tau)
                break
            prev_tau, prev_j = tau, max(dj, 0.0)
            if tau == bound:
                break
        ends.append(float(end))
    return ends[0], ends[1]


def estimate_delay(
    t,
    u,
    y,
    n_poles: int = 3,
    n_zeros: int = 0,
    max_delay_s: float = 0.3,
    dynamics: tuple[np.ndarray, np.ndarray] | None = None,
    n_grid: int = 40,
    max_gn: int = 30,
) -> DelayEstimate:
    """Grid + Gauss–Newton delay estimate; ``dynamics=(poles, zeros)`` fixes A and B's shape."""
    t = np.asarray(t, float) - t[0]
    u = np.asarray(u, float)
    y = np.asarray(y, float)
    h = float(np.median(np.diff(t)))
    lo, hi = 0.0, float(max_delay_s)
    grid = np.linspace(lo, hi, n_grid)
    N = y.size
    tol_tau = 1e-7 * h

    if dynamics is not None:
        num0, den0 = unit_gain_shape(*dynamics)

        def fit_at(tau, init=None, tol=None, fallback=None):
            K, x, _ = _fixed_gain(num0, den0, t, u, y, tau)
            return _as_result(K * num0, den0, y, x, tau, 1, True, np.zeros((1, 1)))

        def jacobian(res, tau):
            K = res.num[0] / num0[0]
            g, dg = simulate(num0, den0, t, u, tau)
            return K * g, np.column_stack([g, -K * dg])

    else:

        def fit_at(tau, init=None, tol=1e-9, fallback=True):
            cap = 10 if tol > 1e-9 else 50
            return _srivc_at(t, u, y, n_poles, n_zeros, tau, init=init, max_iter=cap, tol=tol,
                             fallback=fallback)

        def jacobian(res, tau):
            return output_jacobian(res.num, res.den, t, u, tau)

    grid_loss = np.full(n_grid, np.inf)
    best = None
    init = None
    restart = True  # stop least-squares restarts inside a run of unstable grid points
    for i, tau in enumerate(grid):
        res = fit_at(tau, init, tol=1e-4, fallback=restart)  # the grid only ranks delays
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

    res, tau = fit_at(best.delay_s, (best.num, best.den)) or best, best.delay_s
    converged = False
    gn_iterations = 0
    for it in range(1, max_gn + 1):
        gn_iterations = it
        x, J = jacobian(res, tau)
        d = 1.0 / np.maximum(np.linalg.norm(J, axis=0), 1e-300)
        # tau step of the joint Gauss-Newton step = variable-projection step on the profile
        step = float(np.linalg.lstsq(J * d, y - x, rcond=None)[0][-1] * d[-1])
        # stop once the step is negligible against the statistical precision of tau
        Jd = J * d
        var_tau = np.linalg.pinv(Jd.T @ Jd)[-1, -1] * d[-1] ** 2 * np.sum((y - x) ** 2) / N
        if abs(step) < max(tol_tau, 1e-3 * np.sqrt(max(var_tau, 0.0))):
            converged = True
            break
        accepted = None
        alpha = 1.0
        cand = tau
        for _ in range(30):
            cand = min(max(tau + alpha * step, lo), hi)
            if cand == tau:
                break
            new = fit_at(cand, (res.num, res.den))
            if new is not None and new.stable and new.loss < res.loss:
                accepted = new
                break
            alpha *= 0.5
        if accepted is None:
            converged = True
            break
        moved = abs(cand - tau)
        res, tau = accepted, cand
        if moved < tol_tau:
            converged = True
            break

    if dynamics is not None:
        names: tuple[str, ...] = ("gain", "delay_s")

        def profile(tt):
            return _fixed_gain(num0, den0, t, u, y, tt)[2]

    else:
        names = tuple(f"a{i}" for i in range(1, n_poles + 1)) + tuple(
            f"b{j}" for j in range(n_zeros + 1)
        ) + ("delay_s",)
        warm = (res.num, res.den)

        def profile(tt):
            r2 = _srivc_at(t, u, y, n_poles, n_zeros, tt, init=warm, max_iter=30, tol=1e-7)
            return r2.loss if r2 is not None else np.inf

    _, J = jacobian(res, tau)
    dof = max(N - J.shape[1], 1)
    sigma2 = float(np.sum((y - res.y_hat) ** 2)) / dof
    cov = sigma2 * np.linalg.pinv(J.T @ J)
    std = float(np.sqrt(max(cov[-1, -1], 0.0)))
    step_std = std if np.isfinite(std) and std > 1e-6 * h else 0.1 * h
    ci = _profile_ci(profile, tau, res.loss, N, step_std, lo, hi)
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
    )


def check_model(
    res: SrivcResult,
    sample_rate_hz: float,
    delay_s: float = 0.0,
    max_delay_s: float | None = None,
    min_fit: float = 0.5,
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
