"""AR(p) estimation for one coordinate: Yule-Walker (Levinson-Durbin, all orders in one pass),
Burg and OLS, BIC order selection (paper eq. 9), stationarity by roots, and the fallback rule
that never uses an unstable or negative-variance Yule-Walker fit silently.

Pure functions over numpy arrays; NaN = missing sample. By default the mean is estimated and
removed (the fitted model is then x_t - mu = sum_i A_i (x_{t-i} - mu) + e_t, what statsmodels
calls trend="c"); demean=False is the paper's literal convention (constant 0, the series taken as
deviations from its first sample). Short contiguous runs (real tracking data with dropouts) cap
the usable order: an order needs PER_ORDER lag rows per coefficient.
Convention: x_t = sum_i A_i x_{t-i} + e_t, coefficients ordered A_1..A_p.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

METHODS = ("yw", "burg", "ols")
PER_ORDER = 5  # lag rows (t with x_t..x_{t-p} all present) per AR coefficient at least


class ARFitError(ValueError):
    """No stationary, positive-variance AR model could be fitted."""


class TooLittleData(ARFitError):
    """Not enough contiguous samples for even an AR(1): the input, not the estimator, is short."""


@dataclass
class ARFit:
    """One coordinate's fitted AR model and the evidence behind it (Table 3 layout + BIC)."""

    method: str  # estimator actually used: yw | burg | ols
    order: int
    coefs: np.ndarray  # A_1..A_p
    sigma2: float  # innovation variance (m^2)
    bic: np.ndarray  # BIC of orders 1..p_max of the method used (NaN where undefined)
    max_root: float  # largest modulus of the characteristic roots (<1 = stationary)
    n: int  # samples used
    requested: str = "yw"
    fallback_reason: str | None = None
    notes: list[str] = field(default_factory=list)

    @property
    def stationary(self) -> bool:
        return bool(self.max_root < 1.0)


def autocovariance(x: np.ndarray, max_lag: int, adjusted: bool = False) -> np.ndarray:
    """r_k = sum x_t x_{t+k} / n (biased, no mean removed) over pairs present; adjusted: / n_k."""
    x = np.asarray(x, float)
    ok = ~np.isnan(x)
    x0 = np.where(ok, x, 0.0)
    n = int(ok.sum())
    r = np.empty(max_lag + 1)
    for k in range(max_lag + 1):
        prod = x0[: len(x0) - k] * x0[k:]
        n_k = int((ok[: len(ok) - k] & ok[k:]).sum())
        # r_k = (1 / n) sum_t x_t x_{t+k}   (adjusted: 1 / n_k, the pairs present)
        r[k] = prod.sum() / (max(n_k, 1) if adjusted else n)
    return r


def levinson_durbin(r: np.ndarray, p_max: int) -> tuple[list[np.ndarray], np.ndarray, np.ndarray]:
    """Yule-Walker AR coefficients of every order 1..p_max from autocovariances r (one pass).

    The Levinson-Durbin recursion solves the Toeplitz system R_p a = r_{1..p} for every p in
    O(p_max^2) instead of one O(p^3) solve per order, which is what BIC needs.
    Returns (coefs by order, sigma2[0..p_max], reflection coefficients = PACF[1..p_max]);
    a negative sigma2 flags an r that is not positive definite.

    Example: an AR(1) with phi = 0.5 has r = (1, 0.5, 0.25); order 2 adds nothing.

    >>> coefs, sigma2, kappa = levinson_durbin(np.array([1.0, 0.5, 0.25]), 2)
    >>> [c.round(3).tolist() for c in coefs], sigma2.round(3).tolist()
    ([[0.5], [0.5, 0.0]], [1.0, 0.75, 0.75])
    """
    sigma2 = np.empty(p_max + 1)
    sigma2[0] = r[0]
    kappa = np.full(p_max, np.nan)
    coefs: list[np.ndarray] = []
    a = np.zeros(0)
    for p in range(1, p_max + 1):
        if sigma2[p - 1] == 0:
            coefs.append(np.concatenate([a, [0.0]]))
            sigma2[p] = 0.0
            continue
        # kappa_p = (r_p - sum_{i<p} a_{p-1,i} r_{p-i}) / sigma2_{p-1}
        k = (r[p] - a @ r[p - 1 : 0 : -1]) / sigma2[p - 1] if p > 1 else r[1] / r[0]
        # a_{p,i} = a_{p-1,i} - kappa_p a_{p-1,p-i} (i < p),  a_{p,p} = kappa_p
        a = np.concatenate([a - k * a[::-1], [k]])
        kappa[p - 1] = k
        # sigma2_p = sigma2_{p-1} (1 - kappa_p^2)
        sigma2[p] = sigma2[p - 1] * (1.0 - k * k)
        coefs.append(a.copy())
    return coefs, sigma2, kappa


def segments(x: np.ndarray) -> list[np.ndarray]:
    """Contiguous runs of non-NaN samples."""
    ok = ~np.isnan(x)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], ok.astype(int), [0]])))
    return [x[s:e] for s, e in zip(edges[::2], edges[1::2], strict=True)]


def pieces(valid: np.ndarray, min_gap: int) -> list[slice]:
    """Slices of a series split at runs of at least min_gap missing rows (pauses, recording
    boundaries): within a piece the level is one; across pieces it may differ."""
    valid = np.asarray(valid, bool)
    idx = np.flatnonzero(valid)
    if len(idx) == 0:
        return []
    cuts = np.flatnonzero(np.diff(idx) > min_gap)
    starts = np.concatenate([[idx[0]], idx[cuts + 1]])
    stops = np.concatenate([idx[cuts] + 1, [idx[-1] + 1]])
    return [slice(int(a), int(b)) for a, b in zip(starts, stops, strict=True)]


def burg(x: np.ndarray, p_max: int) -> tuple[list[np.ndarray], np.ndarray]:
    """Burg's method (multi-segment: NaN splits the series), all orders 1..p_max in one pass.

    Each reflection coefficient minimises the summed forward and backward prediction error
    power over the data themselves (no autocovariance estimate, no zero padding), so the
    fit stays stationary where Yule-Walker's biased r flattens near-unit-root models.
    Returns (coefs by order, sigma2[0..p_max]) with sigma2_p = sigma2_{p-1} (1 - kappa_p^2).
    """
    segs = [s for s in segments(np.asarray(x, float)) if len(s) > 1]
    f = [s.copy() for s in segs]
    b = [s.copy() for s in segs]
    n = sum(len(s) for s in segs)
    sigma2 = np.empty(p_max + 1)
    sigma2[0] = sum(float(s @ s) for s in segs) / n
    a = np.zeros(0)
    coefs = []
    for p in range(1, p_max + 1):
        num = 0.0
        den = 0.0
        for i in range(len(f)):
            fp, bp = f[i][1:], b[i][:-1]
            num += float(fp @ bp)
            den += float(fp @ fp + bp @ bp)
        # kappa_p = 2 sum_t f_t b_{t-1} / sum_t (f_t^2 + b_{t-1}^2)
        k = 2.0 * num / den if den > 0 else 0.0
        for i in range(len(f)):
            fp, bp = f[i][1:], b[i][:-1]
            # f_t <- f_t - kappa_p b_{t-1},  b_t <- b_{t-1} - kappa_p f_t
            f[i], b[i] = fp - k * bp, bp - k * fp
        # a_{p,i} = a_{p-1,i} - kappa_p a_{p-1,p-i},  a_{p,p} = kappa_p  (as Levinson-Durbin)
        a = np.concatenate([a - k * a[::-1], [k]])
        # sigma2_p = sigma2_{p-1} (1 - kappa_p^2)
        sigma2[p] = sigma2[p - 1] * (1.0 - k * k)
        coefs.append(a.copy())
    return coefs, sigma2


def lag_rows(x: np.ndarray, p: int) -> int:
    """Number of t with x_t, x_{t-1}, ..., x_{t-p} all present (rows of an AR(p) regression)."""
    return int(sum(max(0, len(s) - p) for s in segments(np.asarray(x, float))))


def usable_order(x: np.ndarray, p_max: int) -> int:
    """Largest p <= p_max with at least PER_ORDER lag rows per coefficient (0: none)."""
    for p in range(p_max, 0, -1):
        if lag_rows(x, p) >= PER_ORDER * p:
            return p
    return 0


def lag_matrix(x: np.ndarray, p: int, start: int) -> tuple[np.ndarray, np.ndarray]:
    """Rows (x_t, [x_{t-1}..x_{t-p}]) for t >= start with no NaN in the row."""
    n = len(x)
    X = np.column_stack([x[start - i : n - i] for i in range(1, p + 1)])
    y = x[start:]
    ok = ~np.isnan(y) & ~np.isnan(X).any(axis=1)
    return y[ok], X[ok]


def ols(x: np.ndarray, p_max: int) -> tuple[list[np.ndarray], np.ndarray, int]:
    """Conditional least-squares AR of every order on the common sample t >= p_max.

    Returns (coefs by order, sigma2[0..p_max] = RSS/N_eff, N_eff).
    """
    y, X = lag_matrix(np.asarray(x, float), p_max, p_max)
    coefs, sigma2 = nested_lstsq(y, X)
    return coefs, sigma2, len(y)


def ls_order_bic(x: np.ndarray, p_max: int) -> tuple[np.ndarray, int]:
    """BIC (eq. 9) of orders 1..p_max from least squares with an intercept on the common
    sample t >= p_max (regressand and lags centred on those rows: Frisch-Waugh), the order
    selection of statsmodels' ar_select_order(trend="c", ic="bic"). Returns (table, N)."""
    y, X = lag_matrix(np.asarray(x, float), p_max, p_max)
    if len(y) < 2:
        raise TooLittleData("no regression rows (no run of consecutive samples long enough)")
    _, s2 = nested_lstsq(y - y.mean(), X - X.mean(axis=0))
    return bic(s2, len(y)), len(y)


def nested_lstsq(y: np.ndarray, X: np.ndarray) -> tuple[list[np.ndarray], np.ndarray]:
    """Least squares y ~ X[:, :q] b for every q = 1..ncols on one sample.

    Returns (b by q, sigma2[0..ncols] = RSS_q / N), sigma2[0] the RSS of the empty model.
    """
    n_eff = len(y)
    if n_eff == 0:
        raise TooLittleData("no regression rows (no run of consecutive samples long enough)")
    sigma2 = np.empty(X.shape[1] + 1)
    sigma2[0] = float(y @ y) / n_eff
    coefs = []
    for q in range(1, X.shape[1] + 1):
        # b_q = argmin |y - X_q b|^2,  sigma2_q = |y - X_q b_q|^2 / N
        b, *_ = np.linalg.lstsq(X[:, :q], y, rcond=None)
        res = y - X[:, :q] @ b
        sigma2[q] = float(res @ res) / n_eff
        coefs.append(b)
    return coefs, sigma2


def bic(sigma2: np.ndarray, n: int) -> np.ndarray:
    """Paper eq. 9 for orders 1..p_max from the innovation variances sigma2[1..p_max] of N
    samples (NaN where a variance is not positive): fit against the number of parameters.

    Example: halving the variance pays for A_1; 2 % less for A_2 does not (order 1 wins).

    >>> bic(np.array([1.0, 0.5, 0.49]), 100).round(1).tolist()  # sigma2_0, sigma2_1, sigma2_2
    [223.7, 226.3]
    """
    s2 = np.asarray(sigma2[1:], float)
    p = np.arange(1, len(s2) + 1)
    with np.errstate(invalid="ignore", divide="ignore"):
        # BIC_p = -2 log L_p + (p + 1) log N,  -2 log L_p = N log(2 pi sigma2_p) + N  (Gaussian)
        out = n * np.log(2 * np.pi * s2) + n + (p + 1) * np.log(n)
    out[~(s2 > 0)] = np.nan
    return out


def max_root_modulus(coefs: np.ndarray) -> float:
    """Largest |z| with z^p - A_1 z^(p-1) - ... - A_p = 0 (< 1 means stationary).

    >>> round(max_root_modulus([0.5, 0.3]), 4)  # z^2 - 0.5 z - 0.3 = 0
    0.8521
    """
    coefs = np.asarray(coefs, float)
    if len(coefs) == 0:
        return 0.0
    return float(np.abs(np.roots(np.concatenate([[1.0], -coefs]))).max())


def kstep_weights(coefs: np.ndarray, k: int) -> np.ndarray:
    """w with x_{t+k|t} = w . [x_t, x_{t-1}, ..., x_{t-p+1}]: the first row of F^k, F the
    companion matrix, so a k-step prediction is one dot product per tick.

    Example: for an AR(2) the 2-step weights are (A1^2 + A2, A1 A2).

    >>> kstep_weights([0.5, 0.3], 2).round(3).tolist()
    [0.55, 0.15]
    """
    coefs = np.asarray(coefs, float)
    p = len(coefs)
    if p == 0:
        return np.zeros(0)
    # s_t = [x_t, ..., x_{t-p+1}],  s_{t+1} = F s_t:  F = [A_1 .. A_p; I_{p-1} 0]
    F = np.zeros((p, p))
    F[0] = coefs
    F[1:, :-1] = np.eye(p - 1)
    # x_{t+k|t} = e_1' F^k s_t
    return np.linalg.matrix_power(F, k)[0]


def diff_to_levels(a: np.ndarray) -> np.ndarray:
    """Levels AR(p+1) equivalent of AR(p) on first differences: (1 - L) a(L) expanded.

    >>> diff_to_levels([0.5]).tolist()  # dx_t = 0.5 dx_{t-1}: x_t = 1.5 x_{t-1} - 0.5 x_{t-2}
    [1.5, -0.5]
    """
    a = np.asarray(a, float)
    c = np.zeros(len(a) + 1)
    c[0] = 1.0
    c[: len(a)] += a
    c[1:] -= a
    return c


def _estimate(x: np.ndarray, p_max: int, method: str, adjusted: bool):
    """(coefs by order, sigma2 by order, N used for BIC) for one estimator."""
    n_valid = int((~np.isnan(x)).sum())
    if method == "yw":
        coefs, s2, _ = levinson_durbin(autocovariance(x, p_max, adjusted), p_max)
        return coefs, s2, n_valid
    if method == "burg":
        coefs, s2 = burg(x, p_max)
        return coefs, s2, n_valid
    coefs, s2, n_eff = ols(x, p_max)
    return coefs, s2, n_eff


def fit_ar(
    x: np.ndarray,
    p_max: int = 20,
    method: str = "yw",
    order: int | None = None,
    adjusted: bool = False,
    demean: bool = True,
    ls_select: bool | None = None,
) -> ARFit:
    """Fit AR(p) to x (NaN = missing), p by BIC over 1..p_max unless `order` is given.

    demean: remove the sample mean first (default); False: the paper's constant-0 model on x
    as given. ls_select (default: as demean): choose p by ls_order_bic, the least-squares BIC
    with a constant on a common sample (= statsmodels' ar_select_order(trend="c")), then fit
    the requested estimator at p; otherwise each estimator's own BIC table (the paper's
    Yule-Walker + BIC; its sigma^2 is biased up for near-unit-root models, which moves p).
    Orders beyond usable_order() (too few lag rows) are not considered (BIC NaN).
    An unstable or negative-variance fit of the requested method is replaced by the next of
    yw -> burg -> ols, with the reason in `fallback_reason`; TooLittleData if the data do
    not support an AR(1) (or the fixed `order`), ARFitError if no estimator is usable.
    """
    if method not in METHODS:
        raise ValueError(f"unknown AR method {method!r}; choose from {', '.join(METHODS)}")
    x = np.asarray(x, float)
    if demean and (~np.isnan(x)).any():
        x = x - np.nanmean(x)
    p_cap = _order_cap(x, p_max, order)
    sel_table = None
    if (demean if ls_select is None else ls_select) and order is None:
        sel_table, order = _ls_selection(x, p_cap, p_max)
    chain = list(METHODS[METHODS.index(method) :]) + [m for m in METHODS if m != method]
    chain = list(dict.fromkeys(chain))
    reasons: list[str] = []
    for m in chain:
        fit, problems = _candidate(x, m, p_cap, p_max, order, sel_table, adjusted and m == "yw")
        if not problems:
            fit.requested = method
            fit.fallback_reason = "; ".join(reasons) if reasons else None
            return fit
        reasons.append(f"{m} AR({fit.order}) {' and '.join(problems)}")
    raise ARFitError("no usable AR model: " + "; ".join(reasons))


def _order_cap(x: np.ndarray, p_max: int, order: int | None) -> int:
    """usable_order(x, p_max); TooLittleData when the data support no AR(1) or not `order`."""
    p_cap = usable_order(x, p_max)
    if p_cap == 0:
        longest = max((len(s) for s in segments(x)), default=0)
        raise TooLittleData(f"too little contiguous data for an AR model ({lag_rows(x, 1)} "
                            f"usable samples, longest run {longest})")
    if order is not None and order > p_cap:
        raise TooLittleData(f"AR({order}) needs {PER_ORDER * order} lag rows; the data have "
                            f"{lag_rows(x, order)} (largest usable order {p_cap})")
    return p_cap


def _ls_selection(x: np.ndarray, p_cap: int, p_max: int
                  ) -> tuple[np.ndarray | None, int | None]:
    """(BIC table over 1..p_max, chosen order) of ls_order_bic, (None, None) if undefined."""
    t, _ = ls_order_bic(x, p_cap)
    if np.all(np.isnan(t)):
        return None, None
    table = np.concatenate([t, np.full(p_max - p_cap, np.nan)])
    return table, int(np.nanargmin(table)) + 1


def _candidate(x: np.ndarray, method: str, p_cap: int, p_max: int, order: int | None,
               sel_table: np.ndarray | None, adjusted: bool) -> tuple[ARFit, list[str]]:
    """One estimator's fit at the given order (else its own BIC's) and what is wrong with it
    (empty: usable)."""
    coefs, s2, n = _estimate(x, p_cap, method, adjusted)
    table = (sel_table if sel_table is not None else
             np.concatenate([bic(s2, n), np.full(p_max - p_cap, np.nan)]))
    if order is not None:
        p = order
    elif np.all(np.isnan(table)):
        p = 1
    else:
        p = int(np.nanargmin(table)) + 1
    a = coefs[p - 1]
    root = max_root_modulus(a)
    problems = []
    if not s2[p] > 0:
        problems.append(f"variance {s2[p]:.3g} <= 0")
    if not root < 1.0:
        problems.append(f"unstable (largest root modulus {root:.4f})")
    if not np.all(np.isfinite(a)):
        problems.append("non-finite coefficients")
    fit = ARFit(method=method, order=p, coefs=np.asarray(a, float), sigma2=float(s2[p]),
                bic=table, max_root=root, n=n)
    return fit, problems
