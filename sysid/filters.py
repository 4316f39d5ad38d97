"""Exact discretisation of the SRIVC filter bank s^i / A(s), i = 0..n, at the sample times.

Every SRIVC quantity (the noise-free output x_hat = B/A u, the prefiltered signals, the
sensitivities) is a linear combination of the outputs of one bank of filters p^i / A(p)
driven by either the commanded input (zero-order hold, optionally delayed by a fractional
number of samples) or a measured signal (first-order hold = linear interpolation between
samples).  The bank is the controllable-canonical realisation of 1/A(s); each sample
interval is discretised exactly with one augmented matrix exponential, so irregular
sampling (camera timestamps) is handled as exactly as regular sampling.  Regular grids run
through ``scipy.signal.lfilter`` (C speed); irregular grids through a blocked prefix scan
of the per-interval recursion (vectorised within blocks, work linear in the record).

Time may be in any unit (SRIVC passes scaled time); A is given in descending powers, monic.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.signal

_REGULAR_RTOL = 1e-9


@dataclass(frozen=True)
class Held:
    """A command given by its switch times: ``levels[j]`` held from ``t_s[j]`` (0 before).

    Lets a regular output grid (a decimated record) keep the command's exact, irregular
    switch times; ``bank_zoh`` then sums one exactly delayed step response per switch.
    """

    t_s: np.ndarray
    levels: np.ndarray

    def shifted(self, t0: float, scale: float = 1.0) -> Held:
        """The same command in time (t - t0) * scale."""
        return Held((np.asarray(self.t_s, float) - t0) * scale, np.asarray(self.levels, float))


def shift_input(u, t0: float, scale: float = 1.0):
    """u in time (t - t0) * scale: a Held is re-timed, sampled arrays need nothing."""
    return u.shifted(t0, scale) if isinstance(u, Held) else np.asarray(u, float)


def companion(den: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """State space (F, G, C, D) of the bank [1, p, ..., p^n] / A(p), A monic descending."""
    den = np.asarray(den, dtype=float)
    n = den.size - 1
    c = den[::-1][:n]  # A(p) = p^n + sum_i c_i p^i
    F = np.diag(np.ones(n - 1), 1) if n > 1 else np.zeros((1, 1))
    F[-1, :] = -c
    G = np.zeros(n)
    G[-1] = 1.0
    C = np.vstack([np.eye(n), -c[None, :]])
    D = np.zeros(n + 1)
    D[-1] = 1.0
    return F, G, C, D


def is_regular(t: np.ndarray) -> bool:
    """True when the sample intervals are all equal to within a relative 1e-9."""
    h = np.diff(t)
    return bool(np.all(np.abs(h - h.mean()) <= _REGULAR_RTOL * h.mean()))


_TAYLOR = 1.0 / np.cumprod(np.concatenate([[1.0], np.arange(1.0, 13.0)]))
"""Coefficients 1/k!, k = 0..12, of the Taylor polynomial behind ``expm_batch``."""


def expm_batch(M: np.ndarray) -> np.ndarray:
    """e^M for a stack of small matrices: Taylor (degree 12) with scaling and squaring.

    scipy.linalg.expm loops in Python over a stack; this is one vectorised pass.  The
    polynomial is evaluated Paterson-Stockmeyer style (powers A..A^4, Horner in A^4): six
    matrix products instead of twelve, the same polynomial.
    """
    M = np.asarray(M, float)
    norm = np.max(np.sum(np.abs(M), axis=-2))  # largest 1-norm over the stack
    s = max(0, int(np.ceil(np.log2(norm / 0.25)))) if norm > 0 else 0
    A = M / 2.0**s
    eye = np.broadcast_to(np.eye(M.shape[-1]), M.shape)
    A2 = A @ A
    A3 = A2 @ A
    A4 = A2 @ A2
    c = _TAYLOR

    def block(j):
        return c[j] * eye + c[j + 1] * A + c[j + 2] * A2 + c[j + 3] * A3

    E = block(8) + c[12] * A4
    E = block(4) + A4 @ E
    E = block(0) + A4 @ E
    for _ in range(s):
        E = E @ E
    return E


SCAN_BLOCK = 64
"""Samples per block of ``linear_scan``: log2(block) vectorised doubling steps within blocks."""


def _prefix_scan(P: np.ndarray, D: np.ndarray) -> None:
    """In place along axis 1: (P_k, D_k) <- composition of steps 0..k (Hillis-Steele)."""
    off = 1
    while off < P.shape[1]:
        D[:, off:] = P[:, off:] @ D[:, :-off] + D[:, off:]
        P[:, off:] = P[:, off:] @ P[:, :-off]
        off *= 2


def linear_scan(Phi: np.ndarray, d: np.ndarray) -> np.ndarray:
    """States x_0 = 0, x_{k+1} = Phi_k x_k + d_k (d: (N, n, S)); work linear in N.

    The record is cut into blocks of ``SCAN_BLOCK`` steps; a doubling prefix scan inside every
    block at once (log2(block) vectorised passes) gives each step's state from a zero block
    start and the product of the block's Phi so far; one pass over the blocks carries the
    block-start states, which are then added in.  O(N log block) work, not O(N log N).
    """
    N, n = Phi.shape[0], Phi.shape[1]
    S = d.shape[2]
    B = min(SCAN_BLOCK, max(N, 1))
    blocks = -(-N // B)
    pad = blocks * B - N
    P = np.concatenate([Phi, np.broadcast_to(np.eye(n), (pad, n, n))]).reshape(blocks, B, n, n)
    D = np.concatenate([d, np.zeros((pad, n, S))]).reshape(blocks, B, n, S)
    _prefix_scan(P, D)
    start = np.zeros((blocks, n, S))
    for b in range(1, blocks):
        start[b] = P[b - 1, -1] @ start[b - 1] + D[b - 1, -1]
    states = (P @ start[:, None] + D).reshape(blocks * B, n, S)[:N]
    return np.concatenate([np.zeros((1, n, S)), states])


def _zoh_gamma(F: np.ndarray, G: np.ndarray, h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Phi = e^{F h}, Gamma = int_0^h e^{F s} ds G for each interval h (batched expm)."""
    n = F.shape[0]
    h = np.atleast_1d(h)
    M = np.zeros((h.size, n + 1, n + 1))
    M[:, :n, :n] = F[None] * h[:, None, None]
    M[:, :n, n] = G[None] * h[:, None]
    E = expm_batch(M)
    return E[:, :n, :n], E[:, :n, n]


def _foh_gammas(F: np.ndarray, G: np.ndarray, h: np.ndarray):
    """Phi, G0, G1 with x_{k+1} = Phi x_k + G0 w_k + G1 w_{k+1} for linear w (FOH)."""
    n = F.shape[0]
    h = np.atleast_1d(h)
    M = np.zeros((h.size, n + 2, n + 2))
    M[:, :n, :n] = F[None] * h[:, None, None]
    M[:, :n, n] = G[None] * h[:, None]
    M[:, n, n + 1] = h
    E = expm_batch(M)
    g1 = E[:, :n, n]
    g2 = E[:, :n, n + 1] / h[:, None]
    return E[:, :n, :n], g1 - g2, g2


def _ss2tf_batch(Phi, B, C) -> np.ndarray:
    """Numerators (inputs, outputs, n+1) of C (zI - Phi)^-1 B_j over den(Phi) for a stack B_j.

    Batched ``_ss2tf`` with D = 0: the Markov parameters C Phi^(k-1) B_j are linear in B_j,
    and the numerator is their convolution with den truncated to n+1 terms (a Toeplitz
    product), so one matrix product serves every input.
    """
    n = Phi.shape[0]
    den = np.real(np.poly(Phi))
    powers = np.empty((n, C.shape[0], n))  # C Phi^(k-1), k = 1..n
    M = C
    for k in range(n):
        powers[k] = M
        M = M @ Phi
    markov = np.zeros((B.shape[0], C.shape[0], n + 1))
    markov[:, :, 1:] = np.einsum("kon,jn->jok", powers, B)
    toeplitz = np.zeros((n + 1, n + 1))  # num_i = sum_{k <= i} den_{i-k} markov_k
    for i in range(n + 1):
        toeplitz[i, : i + 1] = den[i::-1]
    return markov @ toeplitz.T


def _ss2tf(Phi, B, C, D) -> tuple[np.ndarray, np.ndarray]:
    """Discrete transfer functions of all outputs (rows of C) from Markov parameters."""
    den = np.real(np.poly(Phi))
    return _ss2tf_batch(Phi, B[None, :], C)[0] + np.outer(D, den), den


def _delayed_index(k: np.ndarray, w: np.ndarray) -> np.ndarray:
    """w[k] with zeros for k < 0 (the record starts at rest)."""
    out = np.zeros(k.shape)
    ok = k >= 0
    out[ok] = w[k[ok]]
    return out


def bank_zoh(den: np.ndarray, t: np.ndarray, u, delay: float = 0.0) -> np.ndarray:
    """Rows p^i/A(p) u(t - delay), i = 0..n, at t; u held from each sample (ZOH), 0 before t[0].

    ``u`` is sampled at t, or a ``Held`` command with its own switch times.
    """
    F, G, C, D = companion(den)
    t = np.asarray(t, float)
    if delay < 0:
        raise ValueError("delay must be >= 0")
    if isinstance(u, Held):
        jumps = np.diff(np.concatenate([[0.0], u.levels]))
        if not is_regular(t):
            return _bank_zoh_irregular(F, G, C, D, t, u.levels, delay, u.t_s)
        keep = jumps != 0.0
        return _bank_zoh_held(F, G, C, D, t, np.asarray(u.t_s, float)[keep] - t[0] + delay,
                              jumps[keep])
    u = np.asarray(u, float)
    if is_regular(t):
        return _bank_zoh_regular(F, G, C, D, t, u, delay)
    return _bank_zoh_irregular(F, G, C, D, t, u, delay)


def _bank_zoh_regular(F, G, C, D, t, u, delay):
    """Regular grid: modified-z two-tap recursion for the fractional part of the delay."""
    h = (t[-1] - t[0]) / (t.size - 1)
    q = delay / h
    d = int(np.floor(q + 1e-12))
    f = q - d
    if f < 1e-12:
        f = 0.0
    N = t.size
    v = _delayed_index(np.arange(N) - d, u)  # v_k = u_{k-d}
    if f == 0.0:
        Phi, Gam = _zoh_gamma(F, G, h)
        num, den_z = _ss2tf(Phi[0], Gam[0], C, D)
        return np.array([scipy.signal.lfilter(b, den_z, v) for b in num])
    Phi, Gb = _zoh_gamma(F, G, (1.0 - f) * h)
    _, Ga0 = _zoh_gamma(F, G, f * h)
    Phi_full = expm_batch(F * h)
    Ga = Phi[0] @ Ga0[0]
    # x_{k+1} = Phi x_k + Gb v_k + Ga v_{k-1};  out_k = C x_k + D v_{k-1}
    nb, den_z = _ss2tf(Phi_full, Gb[0], C, np.zeros(C.shape[0]))
    na, _ = _ss2tf(Phi_full, Ga, C, np.zeros(C.shape[0]))
    out = []
    for i in range(C.shape[0]):
        b = np.concatenate([nb[i], [0.0]]) + np.concatenate([[0.0], na[i]])
        b = b + D[i] * np.concatenate([[0.0], den_z])
        out.append(scipy.signal.lfilter(b, den_z, v))
    return np.array(out)


def _bank_zoh_held(F, G, C, D, t, at, jumps):
    """Regular grid, steps of ``jumps`` held from ``at`` (after t[0]): one lfilter per row.

    Step j starts d_j + f_j samples in (0 < f_j <= 1); as in ``_bank_zoh_regular`` its
    numerator is nb(f_j) + z^-1 na(f_j) + D z^-1 den_z, and a step through an FIR is the
    FIR's cumulative sum, so all steps are summed before the one recursive filter.
    """
    N = t.size
    rows = C.shape[0]
    if jumps.size == 0:
        return np.zeros((rows, N))
    h = (t[-1] - t[0]) / (N - 1)
    q = np.maximum(at / h, 1e-9)
    d = np.ceil(q - 1e-12).astype(int) - 1
    f = q - d  # in (0, 1]
    Phi_full = expm_batch(F * h)
    den_z = np.real(np.poly(Phi_full))
    Phi_b, Gb = _zoh_gamma(F, G, (1.0 - f) * h)
    _, Ga0 = _zoh_gamma(F, G, f * h)
    Ga = np.einsum("sij,sj->si", Phi_b, Ga0)
    n = F.shape[0]
    b = np.zeros((jumps.size, rows, n + 2))
    b[:, :, : n + 1] += _ss2tf_batch(Phi_full, Gb, C)
    b[:, :, 1:] += _ss2tf_batch(Phi_full, Ga, C) + D[None, :, None] * den_z[None, None, :]
    # sum_j jump_j z^-d_j b_j / (1 - z^-1): place the taps, then one cumulative sum
    at = d[:, None] + np.arange(n + 2)[None, :]
    keep = at < N
    taps = (jumps[:, None, None] * b).transpose(1, 0, 2)  # (rows, jumps, taps)
    Z = np.array([np.bincount(at[keep], weights=taps[r][keep], minlength=N) for r in range(rows)])
    return scipy.signal.lfilter([1.0], den_z, np.cumsum(Z, axis=1), axis=-1)


def _bank_zoh_irregular(F, G, C, D, t, u, delay, t_u=None):
    """Irregular grid: merge sample times with the delayed switch times, ZOH on each piece."""
    sw = (t if t_u is None else np.asarray(t_u, float)) + delay
    inner = sw[(sw > t[0]) & (sw < t[-1])]
    grid = np.union1d(t, inner)
    # input on [grid_a, grid_{a+1}) is u_j with j = last switch at or before grid_a
    j = np.searchsorted(sw, grid[:-1], side="right") - 1
    w = _delayed_index(j, u)
    Phi, Gam = _zoh_gamma(F, G, np.diff(grid))
    states = linear_scan(Phi, (Gam * w[:, None])[:, :, None])[:, :, 0]
    at = np.searchsorted(grid, t)
    js = np.searchsorted(sw, t, side="right") - 1
    ud = _delayed_index(js, u)
    return C @ states[at].T + D[:, None] * ud[None, :]


def bank_foh(den: np.ndarray, t: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Rows p^i/A(p) w, i = 0..n, at t, w linear between samples (FOH), zero state at t[0].

    ``w`` may be 2-D (signals in rows); the result is then (signals, n+1, N).
    """
    F, G, C, D = companion(den)
    t = np.asarray(t, float)
    W = np.atleast_2d(np.asarray(w, float))
    if is_regular(t):
        h = (t[-1] - t[0]) / (t.size - 1)
        Phi, G0, G1 = _foh_gammas(F, G, h)
        Phi, G0, G1 = Phi[0], G0[0], G1[0]
        # xi_k = x_k - G1 w_k  ->  xi_{k+1} = Phi xi_k + (Phi G1 + G0) w_k
        num, den_z = _ss2tf(Phi, Phi @ G1 + G0, C, D + C @ G1)
        out = np.stack([scipy.signal.lfilter(b, den_z, W, axis=-1) for b in num], axis=1)
    else:
        Phi, G0, G1 = _foh_gammas(F, G, np.diff(t))
        drive = G0[:, :, None] * W.T[:-1, None, :] + G1[:, :, None] * W.T[1:, None, :]
        states = linear_scan(Phi, drive)
        out = np.einsum("in,knS->Sik", C, states) + D[None, :, None] * W[:, None, :]
    return out if np.ndim(w) > 1 else out[0]
