"""One call from a step record to a checked model: SRIVC / TD-SRIVC, step info, horizon.

``identify(t, u, y, n_poles=3, n_zeros=0, delay="auto", max_delay_s=0.3, dynamics=None,
camera_rate_hz=None) -> Model``

- ``t`` (s, strictly increasing, may be irregular), ``u`` the commanded reference (held
  from each sample time), ``y`` the measured output.  A step test starts at rest, so by
  default deviations from that rest point are identified (``rest_offsets``: u[0] and the
  mean of y before the first command change are subtracted).  Pass
  ``subtract_rest=False`` for records that start from zero state with u[0] != 0 (PRBS).
- ``delay``: ``"auto"`` (grid + Gauss–Newton over [0, max_delay_s], with a 95 % interval),
  ``None`` (no delay) or a fixed delay in seconds.
- ``dynamics``: a ``Model`` or ``(poles, zeros)`` from an earlier fit: only the gain and
  the delay are estimated.
- ``camera_rate_hz`` sets the horizon k = ceil(tau_d * rate); default the data's own rate.

Raises ``IdentificationFailed`` when the result is unstable, runaway, unconverged, fits
badly or sits on the delay bound; ``ValueError`` for unusable arguments.
"""

from __future__ import annotations

import numpy as np

from sysid.delay import IdentificationFailed, check_model, estimate_delay, unit_gain_shape
from sysid.filters import Held
from sysid.model_file import Model
from sysid.srivc import SrivcResult, nrmse_fit, simulate, srivc
from sysid.stepinfo import horizon_steps, step_info

__all__ = ["identify", "rest_offsets", "IdentificationFailed"]


def _rest_samples(u) -> int:
    """How many leading samples precede the first command change (at least 1)."""
    u = np.asarray(u, float)
    changed = np.nonzero(u != u[0])[0]
    return max(int(changed[0]) if changed.size else u.size, 1)


def rest_offsets(u, y) -> tuple[float, float]:
    """(u0, y0): initial command and the mean output before the command first changes."""
    u = np.asarray(u, float)
    return float(u[0]), float(np.mean(np.asarray(y, float)[: _rest_samples(u)]))


def rest_until(t, u) -> float:
    """End (s) of the rest window ``rest_offsets`` averages: y0 is the mean of y at t < this."""
    k = _rest_samples(u)
    t = np.asarray(t, float)
    return float(t[k]) if k < t.size else float(np.inf)


DECIMATE_ABOVE = 1500
"""Records longer than this (samples) are fitted on a block-averaged copy of ~this length."""
MIN_BIN = 5
"""Fewest samples per bin worth decimating for (the per-bin quadratic needs >= 4)."""
MAX_POLE_STEP = 0.2
"""Largest |fastest pole| x block length accepted for a decimated fit (else refit finer)."""


MAX_HELD_SWITCHES = 200
"""Decimate only commands with at most this many changes (a step test, not a PRBS)."""


def block_average(t, u, y, factor: int) -> tuple[np.ndarray, Held, np.ndarray]:
    """A regular grid of bins of ``factor`` median periods: (bin centres, command, y at them).

    The command keeps its exact switch stamps (``Held``), so it stays exactly zero-order
    hold.  y at a bin centre is the intercept of a least-squares quadratic over the bin's
    samples: white noise drops by ~sqrt(samples / 2.25), and unlike the bin mean (whose
    curvature error h^2 x''/24 shifts the delay estimate by a sizeable fraction of its
    standard deviation) it is exact for quadratics and, the bin being symmetric, for the
    cubic term too; a bin with fewer than 4 samples is interpolated from its neighbours.
    A regular grid runs the filter bank through ``lfilter``, not the irregular prefix scan.
    """
    t = np.asarray(t, float)
    u = np.asarray(u, float)
    y = np.asarray(y, float)
    h_bin = factor * float(np.median(np.diff(t)))
    n_bins = max(int((t[-1] - t[0]) // h_bin), 2)
    k = np.minimum(((t - t[0]) // h_bin).astype(int), n_bins - 1)
    centres = t[0] + (np.arange(n_bins) + 0.5) * h_bin
    x = (t - centres[k]) / h_bin
    mom = np.array([np.bincount(k, weights=x**p, minlength=n_bins) for p in range(5)])
    rhs = np.array([np.bincount(k, weights=y * x**p, minlength=n_bins) for p in range(3)])
    M = np.stack([mom[i : i + 3] for i in range(3)]).transpose(2, 0, 1)  # (bins, 3, 3)
    full = mom[0] >= 4
    values = np.zeros(n_bins)
    values[full] = np.linalg.solve(M[full], rhs.T[full][:, :, None])[:, 0, 0]
    means = np.interp(centres, centres[full], values[full])
    change = np.concatenate([[0], np.nonzero(np.diff(u) != 0)[0] + 1])
    return centres, Held(t[change], u[change]), means


def _fit_decimated(t, u, y, n_poles, n_zeros, delay, max_delay_s, dynamics, n_grid, rest_s):
    """``_fit`` on the coarsest block average that keeps the fastest pole resolved, finer on
    failure; (``_fit``'s tuple, decimation factor)."""
    factor = t.size // DECIMATE_ABOVE
    if factor < MIN_BIN or np.count_nonzero(np.diff(u)) > MAX_HELD_SWITCHES:
        factor = 1
    t_full, u_full, y_full = t, u, y
    while True:
        if factor > 1:
            t, u, y = block_average(t_full, u_full, y_full, factor)
        try:
            out = _fit(t, u, y, n_poles, n_zeros, delay, max_delay_s, dynamics, n_grid, rest_s)
        except IdentificationFailed:
            if factor == 1:
                raise
            factor = factor // 4 if factor // 4 >= MIN_BIN else 1  # failed: retry finer
            continue
        h_block = float(np.median(np.diff(t)))
        fastest = float(np.max(np.abs(out[0].poles)))
        if factor == 1 or fastest * h_block <= MAX_POLE_STEP:
            return out, factor
        factor = int(factor * MAX_POLE_STEP / 2 / (fastest * h_block))
        factor = factor if factor >= MIN_BIN else 1


def identify(
    t,
    u,
    y,
    n_poles: int = 3,
    n_zeros: int = 0,
    delay: str | float | None = "auto",
    max_delay_s: float = 0.3,
    dynamics=None,
    camera_rate_hz: float | None = None,
    min_fit: float = 0.5,
    n_grid: int = 40,
    subtract_rest: bool = True,
) -> Model:
    """Identify e^(-tau s) B(s)/A(s) from a step record; see the module docstring."""
    t = np.asarray(t, float)
    u0, y0 = rest_offsets(u, y) if subtract_rest else (0.0, 0.0)
    rest_s = rest_until(t, u) if subtract_rest else None
    u = np.asarray(u, float) - u0
    y = np.asarray(y, float) - y0
    rate = 1.0 / float(np.median(np.diff(t)))
    cam = rate if camera_rate_hz is None else float(camera_rate_hz)
    if isinstance(delay, str) and delay != "auto":
        raise ValueError(f"delay must be 'auto', None or seconds, not {delay!r}")
    if dynamics is not None:
        poles, zeros = (
            (dynamics.poles, dynamics.zeros) if isinstance(dynamics, Model) else dynamics
        )
        n_poles, n_zeros = len(poles), len(zeros)
    t_full, u_full, y_full = t, u, y
    out, factor = _fit_decimated(t, u, y, n_poles, n_zeros, delay, max_delay_s, dynamics, n_grid,
                                 rest_s)
    res, tau, ci, cov, names, converged, dstd, ident = out
    if factor > 1:  # report the fit of the decimated model on the full record
        x, _ = simulate(res.num, res.den, t_full, u_full, tau)
        res = SrivcResult(num=res.num, den=res.den, covariance=res.covariance,
                          iterations=res.iterations, converged=res.converged,
                          fit=nrmse_fit(y_full, x), loss=float(np.mean((y_full - x) ** 2)),
                          delay_s=tau, y_hat=x)
    check_model(res, rate, tau, max_delay_s if delay == "auto" else None, min_fit)
    if not converged:
        raise IdentificationFailed("delay Gauss–Newton did not converge")
    try:
        info = step_info(res.num, res.den)
    except ValueError as exc:
        raise IdentificationFailed(str(exc)) from exc
    return Model(
        num=res.num,
        den=res.den,
        delay_s=tau,
        delay_ci_s=ci,
        fit_nrmse=res.fit,
        sample_rate_hz=rate,
        camera_rate_hz=cam,
        horizon_steps=horizon_steps(tau, cam),
        iterations=res.iterations,
        converged=converged,
        step_info=info,
        covariance=cov,
        parameter_names=names,
        n_samples=int(t_full.size),
        decimation=factor,
        delay_std_s=dstd,
        delay_warning=ident,
    )


def _fit(t, u, y, n_poles, n_zeros, delay, max_delay_s, dynamics, n_grid, rest_s=None):
    """(result, tau, ci, cov, names, converged, delay std, warning) on one (decimated) record."""
    ci = None
    dstd = None
    ident = None
    if dynamics is not None:
        poles, zeros = (
            (dynamics.poles, dynamics.zeros) if isinstance(dynamics, Model) else dynamics
        )
    if delay == "auto":
        if max_delay_s <= 0:
            raise ValueError("max delay must be > 0")
        est = estimate_delay(
            t, u, y, n_poles, n_zeros, max_delay_s,
            dynamics=None if dynamics is None else (poles, zeros), n_grid=n_grid,
            rest_until_s=rest_s,
        )
        res, tau, ci = est.model, est.delay_s, est.delay_ci_s
        dstd, ident = est.delay_std_s, est.warning
        cov, names = est.covariance, est.parameter_names
        converged = est.converged
    else:
        tau = 0.0 if delay is None else float(delay)
        if tau < 0:
            raise ValueError("delay must be >= 0")
        if dynamics is not None:
            num0, den0 = unit_gain_shape(poles, zeros)
            g, _ = simulate(num0, den0, t, u, tau)
            K = float(g @ y) / float(g @ g)
            x = K * g
            res = SrivcResult(
                num=K * num0, den=den0, covariance=np.zeros((1, 1)), iterations=1,
                converged=True, fit=nrmse_fit(y, x), loss=float(np.mean((y - x) ** 2)),
                delay_s=tau, y_hat=x,
            )
            sigma2 = float(np.sum((y - x) ** 2)) / max(y.size - 1, 1)
            cov, names = np.array([[sigma2 / float(g @ g)]]), ("gain",)
        else:
            res = srivc(t, u, y, n_poles, n_zeros, tau)
            cov = res.covariance
            names = tuple(f"a{i}" for i in range(1, n_poles + 1)) + tuple(
                f"b{j}" for j in range(n_zeros + 1)
            )
        converged = res.converged
    return res, tau, ci, cov, names, converged, dstd, ident
