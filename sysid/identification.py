"""One call from a step record to a checked model: SRIVC / TD-SRIVC, step info, horizon.

``identify(t, u, y, structure=ModelStructure(), delay="auto", dynamics=None,
camera_rate_hz=None, options=IdentifyOptions()) -> Model`` (the choices: `sysid.options`)

- ``t`` (s, strictly increasing, may be irregular), ``u`` the commanded reference (held
  from each sample time), ``y`` the measured output.  A step test starts at rest, so by
  default deviations from that rest point are identified (``rest_offsets``: u[0] and the
  mean of y before the first command change are subtracted).  Pass
  ``IdentifyOptions(subtract_rest=False)`` for records that start from zero state with
  u[0] != 0 (PRBS).
- Long step records are fitted on block averages (``block_average``) whose bin length a
  cheap delay-free pilot fit chooses (``pilot_factor``); a record too short to decimate
  whose stamps only jitter is fitted on the regular grid of its median period
  (``resample_regular``: the held command exact, the output interpolated) where its poles
  allow (``MAX_RESAMPLE_POLE_STEP``): the filter bank then runs through ``lfilter``, many
  times cheaper than the exact per-interval discretisation, which
  ``IdentifyOptions(resample=False)`` keeps.
- ``delay``: ``"auto"`` (``DelaySearch()``: grid + Gauss–Newton over [0, max_delay_s],
  with a 95 % interval), a ``DelaySearch`` with another bound or grid, ``None`` (no delay)
  or a fixed delay in seconds.
- ``dynamics``: a ``Model`` or ``(poles, zeros)`` from an earlier fit: only the gain and
  the delay are estimated (its poles and zeros set the structure).
- ``camera_rate_hz`` sets the horizon k = ceil(tau_d * rate); default the data's own rate.

Raises ``IdentificationFailed`` when the result is unstable, runaway, unconverged, fits
badly or sits on the delay bound; ``ValueError`` for unusable arguments.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sysid.delay import IdentificationFailed, check_model, estimate_delay, unit_gain_shape
from sysid.filters import Held, is_regular
from sysid.model_file import Model
from sysid.options import DelaySearch, IdentifyOptions, ModelStructure
from sysid.srivc import SrivcResult, StopRule, nrmse_fit, simulate, srivc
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


MAX_RESAMPLE_GAP = 2.0
"""Largest sample interval (median periods) that counts as jitter, not a dropout, for
``resample_regular``: no grid point is then more than this far from a measured sample."""


MAX_RESAMPLE_POLE_STEP = 0.05
"""Largest |fastest pole| x period accepted for a fit on ``resample_regular``'s grid (else the
exact samples): the interpolation error (|p| h)^2 / 8 of a mode stays under 3e-4 of its size,
against (|p| h)^4-small for ``block_average``'s quadratic, hence the finer bound than
``MAX_POLE_STEP``."""


def resample_regular(t, u, y) -> tuple[np.ndarray, Held, np.ndarray]:
    """Irregular stamps onto the regular grid of the median period: (grid, command, y at it).

    The command keeps its exact switch stamps (``Held``); only the measured output is
    interpolated, linearly (the FOH the filter bank assumes for it anyway), so the error is
    h^2 y''/8, second order in the period.  A regular grid runs the filter bank through
    ``lfilter`` instead of one batched matrix exponential per sample interval.
    """
    t = np.asarray(t, float)
    u = np.asarray(u, float)
    h = float(np.median(np.diff(t)))
    grid = t[0] + h * np.arange(int(np.floor((t[-1] - t[0]) / h * (1 + 1e-12))) + 1)
    change = np.concatenate([[0], np.nonzero(np.diff(u) != 0)[0] + 1])
    return grid, Held(t[change], u[change]), np.interp(grid, t, np.asarray(y, float))


def _resamplable(t) -> bool:
    """Irregular stamps with jitter only (no interval over ``MAX_RESAMPLE_GAP`` periods)."""
    h = np.diff(t)
    return t.size > 2 and not is_regular(t) and float(np.max(h)) <= MAX_RESAMPLE_GAP * float(
        np.median(h))


PILOT_STOP = StopRule(max_iter=20, tol=1e-6)
"""SRIVC of the pilot fit: only its fastest pole matters."""


def pilot_factor(t, u, y, structure: ModelStructure, factor: int) -> int:
    """Bin length (samples) that resolves the fastest pole of a cheap delay-free fit.

    The fit runs on ``factor``-sample bins; if its fastest pole p has |p| h > MAX_POLE_STEP
    the bins shrink so that |p| h = MAX_POLE_STEP / 2 (the same rule as the refit in
    ``_fit_decimated``), so a long record is fitted at the right resolution first time.
    A failed pilot keeps ``factor`` (the refit rule still applies after the real fit).
    """
    tb, ub, yb = block_average(t, u, y, factor)
    try:
        res = srivc(tb, ub, yb, structure.n_poles, structure.n_zeros, 0.0, stop=PILOT_STOP)
    except (np.linalg.LinAlgError, ValueError):
        return factor
    poles = res.poles
    if not np.all(np.isfinite(poles)) or not res.stable:
        return factor
    step = float(np.max(np.abs(poles))) * float(np.median(np.diff(tb)))
    if step <= MAX_POLE_STEP:
        return factor
    return max(int(factor * MAX_POLE_STEP / 2 / step), 1)


@dataclass(frozen=True)
class _Problem:
    """What one fit estimates: the structure, the delay (a ``DelaySearch``, seconds, or None
    for none), the held dynamics (poles, zeros) or None, and the end of the rest window (s)
    whose mean was subtracted from y, or None."""

    structure: ModelStructure
    delay: DelaySearch | float | None
    dynamics: tuple[np.ndarray, np.ndarray] | None
    rest_until_s: float | None


@dataclass(frozen=True)
class _Fit:
    """One fit's outcome: the model at its delay, the delay's interval and std (None when
    the delay was not estimated), the covariance over ``parameter_names``, and whether the
    delay iterations converged, with the not-identifiable warning if any."""

    result: SrivcResult
    delay_s: float
    delay_ci_s: tuple[float, float] | None
    covariance: np.ndarray
    parameter_names: tuple[str, ...]
    converged: bool
    delay_std_s: float | None
    delay_warning: str | None


def _fit_decimated(t, u, y, problem: _Problem, resample=True) -> tuple[_Fit, int, bool]:
    """``_fit`` on the coarsest block average that keeps the fastest pole resolved, finer on
    failure; a record too short to decimate is resampled onto a regular grid when its stamps
    only jitter.  (``_fit``'s result, decimation factor, True when fitted off the samples)."""
    factor = t.size // DECIMATE_ABOVE
    if factor < MIN_BIN or np.count_nonzero(np.diff(u)) > MAX_HELD_SWITCHES:
        factor = 1
    elif problem.dynamics is None:
        factor = pilot_factor(t, u, y, problem.structure, factor)
        factor = factor if factor >= MIN_BIN else 1
    t_full, u_full, y_full = t, u, y
    while True:
        resampled = factor == 1 and resample and _resamplable(t_full)
        if factor > 1:
            t, u, y = block_average(t_full, u_full, y_full, factor)
        elif resampled:
            t, u, y = resample_regular(t_full, u_full, y_full)
        else:
            t, u, y = t_full, u_full, y_full
        try:
            out = _fit(t, u, y, problem)
        except IdentificationFailed:
            if resampled:  # the exact samples have the last word
                resample = False
                continue
            if factor == 1:
                raise
            factor = factor // 4 if factor // 4 >= MIN_BIN else 1  # failed: retry finer
            continue
        h_block = float(np.median(np.diff(t)))
        fastest = float(np.max(np.abs(out.result.poles)))
        # |p_max| h: how well the grid resolves the fastest mode
        if resampled:
            if fastest * h_block <= MAX_RESAMPLE_POLE_STEP:
                return out, 1, True
            resample = False  # too coarse for linear interpolation: the exact samples
            continue
        if factor == 1 or fastest * h_block <= MAX_POLE_STEP:
            return out, factor, factor > 1
        # bins shrunk so that |p_max| h = MAX_POLE_STEP / 2
        factor = int(factor * MAX_POLE_STEP / 2 / (fastest * h_block))
        factor = factor if factor >= MIN_BIN else 1


def _problem(structure, delay, dynamics, rest_until_s) -> _Problem:
    """Check the delay argument and hold the dynamics as (poles, zeros), which set the
    structure."""
    if isinstance(delay, str) and delay != "auto":
        raise ValueError(f"delay must be 'auto', None or seconds, not {delay!r}")
    if dynamics is not None:
        poles, zeros = (
            (dynamics.poles, dynamics.zeros) if isinstance(dynamics, Model) else dynamics
        )
        dynamics = (poles, zeros)
        structure = ModelStructure(len(poles), len(zeros))
    delay = DelaySearch() if isinstance(delay, str) else delay
    return _Problem(structure, delay, dynamics, rest_until_s)


def _on_full_record(res: SrivcResult, t, u, y, tau) -> SrivcResult:
    """A model fitted on a decimated or resampled copy, with its fit on the full record."""
    x, _ = simulate(res.num, res.den, t, u, tau)
    return SrivcResult(num=res.num, den=res.den, covariance=res.covariance,
                       iterations=res.iterations, converged=res.converged,
                       fit=nrmse_fit(y, x), loss=float(np.mean((y - x) ** 2)),
                       delay_s=tau, y_hat=x)


def identify(
    t,
    u,
    y,
    structure: ModelStructure = ModelStructure(),
    delay: str | DelaySearch | float | None = "auto",
    dynamics=None,
    camera_rate_hz: float | None = None,
    options: IdentifyOptions = IdentifyOptions(),
) -> Model:
    """Identify e^(-tau s) B(s)/A(s) from a step record; see the module docstring.

    The paper's DoF-3 loop behind its camera delay tau_d = 76.48 ms, a noise-free 200 Hz
    record of a step up and back down, at the paper's 26 Hz camera:

    >>> from sysid.paper import DOF3_DEN, TAU_D_S
    >>> from sysid.synth import Sensor, step_record
    >>> t, u, y = step_record(DOF3_DEN, Sensor(rate_hz=200.0), delay_s=TAU_D_S)
    >>> m = identify(t, u, y, camera_rate_hz=26.0)
    >>> round(1e3 * m.delay_s, 2), m.horizon_steps, round(m.fit_nrmse, 4)
    (76.48, 2, 1.0)
    """
    t = np.asarray(t, float)
    u0, y0 = rest_offsets(u, y) if options.subtract_rest else (0.0, 0.0)
    rest_s = rest_until(t, u) if options.subtract_rest else None
    u = np.asarray(u, float) - u0
    y = np.asarray(y, float) - y0
    rate = 1.0 / float(np.median(np.diff(t)))
    cam = rate if camera_rate_hz is None else float(camera_rate_hz)
    problem = _problem(structure, delay, dynamics, rest_s)
    fit, factor, off_samples = _fit_decimated(t, u, y, problem, options.resample)
    res, tau = fit.result, fit.delay_s
    if off_samples:  # report the fit of the decimated/resampled model on the full record
        res = _on_full_record(res, t, u, y, tau)
    search = problem.delay if isinstance(problem.delay, DelaySearch) else None
    check_model(res, rate, tau, None if search is None else search.max_delay_s,
                options.min_fit)
    if not fit.converged:
        raise IdentificationFailed("delay Gauss–Newton did not converge")
    try:
        info = step_info(res.num, res.den)
    except ValueError as exc:
        raise IdentificationFailed(str(exc)) from exc
    return Model(
        num=res.num, den=res.den, delay_s=tau, delay_ci_s=fit.delay_ci_s, fit_nrmse=res.fit,
        sample_rate_hz=rate, camera_rate_hz=cam, horizon_steps=horizon_steps(tau, cam),
        iterations=res.iterations, converged=fit.converged, step_info=info,
        covariance=fit.covariance, parameter_names=fit.parameter_names,
        n_samples=int(t.size), decimation=factor, delay_std_s=fit.delay_std_s,
        delay_warning=fit.delay_warning,
    )


def _fit(t, u, y, problem: _Problem) -> _Fit:
    """The model, its delay and covariance on one (decimated) record."""
    if isinstance(problem.delay, DelaySearch):
        if problem.delay.max_delay_s <= 0:
            raise ValueError("max delay must be > 0")
        est = estimate_delay(t, u, y, problem.structure, problem.delay,
                             dynamics=problem.dynamics, rest_until_s=problem.rest_until_s)
        return _Fit(est.model, est.delay_s, est.delay_ci_s, est.covariance,
                    est.parameter_names, est.converged, est.delay_std_s, est.warning)
    tau = 0.0 if problem.delay is None else float(problem.delay)
    if tau < 0:
        raise ValueError("delay must be >= 0")
    if problem.dynamics is None:
        res = srivc(t, u, y, problem.structure.n_poles, problem.structure.n_zeros, tau)
        return _Fit(res, tau, None, res.covariance, problem.structure.parameter_names,
                    res.converged, None, None)
    num0, den0 = unit_gain_shape(*problem.dynamics)
    g, _ = simulate(num0, den0, t, u, tau)
    # K = g'y / g'g: least-squares gain of the held shape
    K = float(g @ y) / float(g @ g)
    x = K * g
    res = SrivcResult(
        num=K * num0, den=den0, covariance=np.zeros((1, 1)), iterations=1,
        converged=True, fit=nrmse_fit(y, x), loss=float(np.mean((y - x) ** 2)),
        delay_s=tau, y_hat=x,
    )
    sigma2 = float(np.sum((y - x) ** 2)) / max(y.size - 1, 1)
    # var(K) = sigma^2 / g'g
    return _Fit(res, tau, None, np.array([[sigma2 / float(g @ g)]]), ("gain",), True, None,
                None)
