"""SRIVC: simplified refined instrumental variables for continuous-time output-error models.

Model (docs/reference.md §5): ``x(t) = B(s)/A(s) u(t - tau)``, ``y = x + e``, A monic of
degree n, B of degree m < n, e white.  For a known delay tau this module estimates
theta = [a_1..a_n, b_0..b_m] (``den = [1, a_1..a_n]``, ``num = [b_0..b_m]``, descending
powers of s):

1. start: least squares on the state-variable filter 1/(s + lambda)^n (lambda picked from a
   short log grid by output-error loss of the LS model);
2. iterate: reflect unstable roots of A, simulate the auxiliary output x_hat = B/A u,
   prefilter u, y and x_hat with s^i/A(s) (exact ZOH for u, FOH for y and x_hat, see
   ``sysid.filters``), solve the instrumental-variable normal equations (x_hat-based
   instruments, column-equilibrated), stop on relative parameter change or the cap
   (``StopRule``); an iteration cannot run away: the output-error loss of every iterate is
   tracked (free, it is the auxiliary model's), and a non-finite step, a step that grows the
   time scale by more than 1000x, or four iterations each 0.1 % worse than the best return
   the best iterate (unconverged, which ``check_model`` reports);
3. covariance sigma^2 (sum zeta zeta^T)^-1 from the noise-free instruments, NRMSE fit.

Time is scaled by the root radius ``max |a_i|^(1/i)`` so the filter bank is well
conditioned whatever the units; results are returned in the caller's units (seconds).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sysid.filters import Held, bank_foh, bank_zoh, shift_input

_MAX_WORSE = 4
"""Consecutive iterations without a lower output-error loss after which SRIVC stops (cycling)."""
_WORSE_RTOL = 1e-3
"""Relative loss increase over the best iterate that counts as an iteration made worse."""
_MAX_GROWTH = 1e3
"""Largest factor one iteration may grow the root radius by before it counts as a runaway."""


@dataclass(frozen=True)
class StopRule:
    """When SRIVC stops iterating: converged once the relative parameter change
    ||theta_new - theta|| / ||theta_new|| is below ``tol``, unconverged after ``max_iter``."""

    max_iter: int = 50
    tol: float = 1e-9


@dataclass(frozen=True)
class _Scaled:
    """A record in scaled time t * w: stamps, input (sampled or ``Held``), output, and the
    input delay in the same unit."""

    t: np.ndarray
    u: np.ndarray | Held
    y: np.ndarray
    delay: float


@dataclass(frozen=True)
class SrivcResult:
    """One SRIVC estimate; polynomials in descending powers of s, covariance over theta."""

    num: np.ndarray
    den: np.ndarray
    covariance: np.ndarray
    iterations: int
    converged: bool
    fit: float
    loss: float
    delay_s: float
    y_hat: np.ndarray

    @property
    def poles(self) -> np.ndarray:
        """Roots of A(s)."""
        return np.roots(self.den)

    @property
    def zeros(self) -> np.ndarray:
        """Roots of B(s)."""
        return np.roots(self.num) if self.num.size > 1 else np.array([], dtype=complex)

    @property
    def stable(self) -> bool:
        """All poles strictly in the left half plane."""
        return bool(np.all(self.poles.real < 0))


def nrmse_fit(y: np.ndarray, y_hat: np.ndarray) -> float:
    """NRMSE fit = 1 - ||y - y_hat|| / ||y - mean(y)|| (MATLAB / CONTSID convention)."""
    return float(1.0 - np.linalg.norm(y - y_hat) / np.linalg.norm(y - np.mean(y)))


def root_radius(den: np.ndarray) -> float:
    """Time scale max_i |a_i|^(1/i) of a monic A(s) (rad per unit time)."""
    a = np.abs(np.asarray(den, float)[1:])
    return float(np.max(a ** (1.0 / np.arange(1, a.size + 1))))


def stabilise(den: np.ndarray) -> np.ndarray:
    """Reflect right-half-plane roots of A(s) into the left half plane (real part -> -|re|)."""
    r = np.roots(den)
    if np.all(r.real < 0):
        return np.asarray(den, float)
    r = -np.abs(r.real) + 1j * r.imag
    r[r.real == 0] -= 1e-9
    return np.real(np.poly(r))


def scale_factors(n: int, m: int, w: float) -> np.ndarray:
    """Diagonal S with theta = S theta_scaled for time scaled by w (a_i ~ w^i, b_j ~ w^(n-m+j))."""
    return np.concatenate([w ** np.arange(1, n + 1), w ** (n - m + np.arange(m + 1))])


def split_theta(theta: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """theta -> (num, den) with den monic."""
    return np.asarray(theta[n:], float), np.concatenate([[1.0], theta[:n]])


def _time_scaled(num, den, t):
    """B/A and t rescaled by the root radius w of A (time unit 1/w s, for conditioning).

    Returns (num_scaled, den_scaled, t_scaled, S, w) with theta = S theta_scaled; the input
    goes with ``shift_input(u, t[0], w)``.
    """
    num = np.asarray(num, float)
    den = np.asarray(den, float)
    n, m = den.size - 1, num.size - 1
    w = root_radius(den)
    t_scaled = (np.asarray(t, float) - t[0]) * w
    S = scale_factors(n, m, w)
    num_scaled, den_scaled = split_theta(np.concatenate([den[1:], num]) / S, n)
    return num_scaled, den_scaled, t_scaled, S, w


def simulate(num, den, t, u, delay: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Noise-free output x_hat = B/A u(t - delay) and its time derivative at t (ZOH input)."""
    num_scaled, den_scaled, t_scaled, _, w = _time_scaled(num, den, t)
    m = num_scaled.size - 1
    ub = bank_zoh(den_scaled, t_scaled, shift_input(u, t[0], w), delay * w)
    # x_hat = sum_j b_j s^(m-j)/A(s) u(t - tau)
    x = num_scaled @ ub[m::-1]
    # d x_hat/dt = sum_j b_j s^(m-j+1)/A(s) u(t - tau)   (back to seconds: times w)
    dx = (num_scaled @ ub[m + 1 :: -1][: m + 1]) * w
    return x, dx


def output_jacobian(num, den, t, u, delay: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """x_hat and d x_hat / d[a_1..a_n, b_0..b_m, tau] (columns), exact sensitivities."""
    num_scaled, den_scaled, t_scaled, S, w = _time_scaled(num, den, t)
    n, m = den_scaled.size - 1, num_scaled.size - 1
    ub = bank_zoh(den_scaled, t_scaled, shift_input(u, t[0], w), delay * w)
    x = num_scaled @ ub[m::-1]
    xb = bank_foh(den_scaled, t_scaled, x)
    # d x_hat/d a_i = -s^(n-i)/A(s) x_hat,  d x_hat/d b_j = s^(m-j)/A(s) u(t - tau)
    J = np.column_stack([-xb[n - 1 :: -1].T, ub[m::-1].T]) / S[None, :]
    # d x_hat/d tau = -d x_hat/dt (the input enters as u(t - tau))
    dtau = -(num_scaled @ ub[m + 1 :: -1][: m + 1]) * w
    return x, np.column_stack([J, dtau])


def _regressors(den_f, num_scaled, rec: _Scaled, n, m):
    """Prefiltered regressor phi, instrument zeta, target y_f^(n), and x_hat (scaled time).

    The prefilter 1/A(s) of the current model makes the output-error problem linear in
    theta; instruments built from the noise-free x_hat keep the estimate consistent.
    """
    # u_f^(i) = s^i / A(s) u(t - tau), i = 0..n
    ub = bank_zoh(den_f, rec.t, rec.u, rec.delay)
    # x_hat = B(s)/A(s) u(t - tau)
    x = num_scaled @ ub[m::-1]
    # y_f^(i) = s^i / A(s) y,  x_f^(i) = s^i / A(s) x_hat
    yb, xb = bank_foh(den_f, rec.t, np.vstack([rec.y, x]))
    uf = ub[m::-1].T
    # phi = [-y_f^(n-1) .. -y_f^(0), u_f^(m) .. u_f^(0)];  zeta: x_f in place of y_f
    phi = np.column_stack([-yb[n - 1 :: -1].T, uf])
    zeta = np.column_stack([-xb[n - 1 :: -1].T, uf])
    return phi, zeta, yb[n], x


def _solve_equilibrated(zeta: np.ndarray, phi: np.ndarray, target: np.ndarray) -> np.ndarray:
    """theta from the IV normal equations zeta^T phi theta = zeta^T target, columns scaled."""
    # D = diag(1 / ||phi_j||): equilibrate the columns (a_i and b_j differ by powers of w)
    d = 1.0 / np.maximum(np.linalg.norm(phi, axis=0), 1e-300)
    # (D zeta' phi D) (D^-1 theta) = D zeta' y_f^(n)
    M = (zeta * d).T @ (phi * d)
    r = (zeta * d).T @ target
    return np.linalg.solve(M, r) * d


def _lssvf(t_scaled, u, y, n, m, delay_scaled):
    """Least-squares state-variable-filter estimate with filter 1/(s+1)^n in scaled time."""
    # state-variable filter (s + 1)^n in place of the unknown A(s)
    den_f = np.real(np.poly(-np.ones(n)))
    ub = bank_zoh(den_f, t_scaled, u, delay_scaled)
    yb = bank_foh(den_f, t_scaled, y)
    phi = np.column_stack([-yb[n - 1 :: -1].T, ub[m::-1].T])
    d = 1.0 / np.maximum(np.linalg.norm(phi, axis=0), 1e-300)
    # min_theta || phi theta - y_f^(n) ||^2
    theta, *_ = np.linalg.lstsq(phi * d, yb[n], rcond=None)
    return theta * d


def _output_loss(theta_scaled, rec: _Scaled, n, m) -> tuple[float, np.ndarray]:
    """Mean squared output error of a scaled-time model (stabilised for simulation)."""
    num_scaled, den_scaled = split_theta(theta_scaled, n)
    den_scaled = stabilise(den_scaled)
    ub = bank_zoh(den_scaled, rec.t, rec.u, rec.delay)
    x = num_scaled @ ub[m::-1]
    # V = mean (y - x_hat)^2
    return float(np.mean((rec.y - x) ** 2)), x


def initial_estimate(t, u, y, n: int, m: int, delay: float = 0.0, n_lambda: int = 5):
    """LSSVF start: (num, den) with the lowest output-error loss over a log grid of lambda."""
    u = shift_input(u, t[0])
    t = np.asarray(t, float) - t[0]
    span = t[-1]
    h = np.median(np.diff(t))
    best = None
    for lam in np.geomspace(6.0 / span, 0.5 / h, n_lambda):
        t_scaled = t * lam
        u_scaled = shift_input(u, 0.0, lam)
        try:
            theta_scaled = _lssvf(t_scaled, u_scaled, y, n, m, delay * lam)
        except np.linalg.LinAlgError:
            continue
        if not np.all(np.isfinite(theta_scaled)):
            continue
        loss, _ = _output_loss(theta_scaled, _Scaled(t_scaled, u_scaled, y, delay * lam), n, m)
        if best is None or loss < best[0]:
            best = (loss, theta_scaled * scale_factors(n, m, lam))
    if best is None:
        raise np.linalg.LinAlgError("least-squares start failed for every filter bandwidth")
    return split_theta(best[1], n)


def _iterate(theta, rec: _Scaled, n, m, stop: StopRule):
    """Guarded SRIVC iterations from scaled theta; (theta, iterations, converged)."""
    converged = False
    iterations = 0
    best = (np.inf, theta)
    worse = 0
    for it in range(1, stop.max_iter + 1):
        iterations = it
        num_scaled, den_scaled = split_theta(theta, n)
        # prefilter 1/A_k(s) with the right-half-plane roots of A_k reflected (a stable filter)
        den_f = stabilise(den_scaled)
        phi, zeta, target, x = _regressors(den_f, num_scaled, rec, n, m)
        # x is the (stabilised) current model's output: its loss guards against a runaway
        loss_now = float(np.mean((rec.y - x) ** 2))
        if loss_now <= best[0]:
            best, worse = (loss_now, theta), 0
        elif loss_now > best[0] * (1.0 + _WORSE_RTOL):  # near convergence the loss only jitters
            worse += 1
            if worse >= _MAX_WORSE:
                theta = best[1]
                break
        try:
            # theta_{k+1}: zeta' phi theta = zeta' y_f^(n), prefilter 1/A_k(s) of the iterate
            new = _solve_equilibrated(zeta, phi, target)
        except np.linalg.LinAlgError:
            theta = best[1]
            break
        if not np.all(np.isfinite(new)) or root_radius(stabilise(split_theta(new, n)[1])) > (
            _MAX_GROWTH * max(root_radius(den_f), 1.0)
        ):
            theta = best[1]  # a step that blows the time scale up is a runaway, not progress
            break
        # stop once ||theta_new - theta|| / ||theta_new|| < tol
        change = np.linalg.norm(new - theta) / max(np.linalg.norm(new), 1e-300)
        theta = new
        if change < stop.tol:
            converged = True
            break
    return theta, iterations, converged


def _final_fit(theta, rec: _Scaled, n, m):
    """Output-error loss, model output and scaled-theta covariance of the final iterate."""
    finite = np.all(np.isfinite(theta))
    loss, x = _output_loss(theta, rec, n, m) if finite else (
        np.inf,
        np.full_like(rec.y, np.nan),
    )
    num_scaled, den_scaled = split_theta(theta, n)
    if finite:
        _, zeta, _, _ = _regressors(stabilise(den_scaled), num_scaled, rec, n, m)
        # P = sigma^2 (sum_k zeta_k zeta_k')^-1, sigma^2 the output-error loss
        P = loss * np.linalg.pinv(zeta.T @ zeta)
    else:
        P = np.full((n + m + 1, n + m + 1), np.nan)
    return loss, x, P


def srivc(
    t,
    u,
    y,
    n_poles: int = 3,
    n_zeros: int = 0,
    delay: float = 0.0,
    init: tuple[np.ndarray, np.ndarray] | None = None,
    stop: StopRule = StopRule(),
) -> SrivcResult:
    """SRIVC estimate of B/A (n_poles, n_zeros) for input delay ``delay`` (s); see module doc.

    ``init`` = (num, den) starts the iterations from an earlier model (a warm start along a
    delay grid) instead of the least-squares state-variable-filter estimate.
    """
    n, m = int(n_poles), int(n_zeros)
    if n < 1 or m < 0 or m >= n:
        raise ValueError("need n_poles >= 1 and 0 <= n_zeros < n_poles")
    u = shift_input(u, t[0])
    t = np.asarray(t, float) - t[0]
    y = np.asarray(y, float)
    num0, den0 = init if init is not None else initial_estimate(t, u, y, n, m, delay)
    w = root_radius(stabilise(np.asarray(den0, float)))
    if not np.isfinite(w) or w <= 0:
        w = 1.0 / np.median(np.diff(t))
    S = scale_factors(n, m, w)
    rec = _Scaled(t * w, shift_input(u, 0.0, w), y, delay * w)
    # theta_scaled = S^-1 theta: time in units of 1/w s
    theta = np.concatenate([np.asarray(den0, float)[1:], np.asarray(num0, float)]) / S
    theta, iterations, converged = _iterate(theta, rec, n, m, stop)
    loss, x, P = _final_fit(theta, rec, n, m)
    theta_u = theta * S
    num, den = split_theta(theta_u, n)
    fit = nrmse_fit(y, x) if np.isfinite(loss) else -np.inf
    return SrivcResult(
        num=num,
        den=den,
        # cov(theta) = S cov(theta_scaled) S
        covariance=P * np.outer(S, S),
        iterations=iterations,
        converged=converged,
        fit=fit,
        loss=loss,
        delay_s=float(delay),
        y_hat=x,
    )
