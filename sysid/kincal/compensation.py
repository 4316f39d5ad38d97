"""Feedforward compensation: joint targets such that the calibrated model plus the learned
error lands on the commanded point (the configuration-to-error forest study's §5 feedforward
correction, done by Jacobian iteration on the calibrated chain instead of subtracting the
predicted error)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from sysid.kincal.compiled_chain import FastChain

DAMPING_MM2 = 1e-6
"""Damped least squares: lambda^2 added to J J^T (mm^2), negligible against J J^T of an arm
away from singularities, bounded steps near them."""
TOL_MM = 1e-4
MAX_ITERATIONS = 20
RESIDUAL_TOL_MM = 1e-3
"""The fixed point on the learned error stops once it moves by less than this between passes:
a forest is piecewise constant, and a target on a leaf boundary can flip one tree of a
hundred back and forth (a change of a few micrometres) for ever; 1e-3 mm is twenty times
below a laser tracker's noise."""
MAX_PASSES = 6


@dataclass(frozen=True)
class Compensation:
    """Corrected joints (N,n), the model's remaining miss (N,) mm and the iterations used."""

    q: np.ndarray
    miss_mm: np.ndarray
    iterations: int
    passes: int = 0
    """Evaluations of the learned error after the first (0 without one)."""


def _newton(chain: FastChain, q: np.ndarray, target: np.ndarray, r: np.ndarray,
            tol_mm: float, budget: int) -> tuple[int, np.ndarray]:
    """Damped Newton steps on the rows of q (in place) that still miss target - r by tol_mm
    or more, at most budget of them; returns the steps taken and every row's miss vector
    (N,3) mm (converged rows drop out, so a batch costs what its slowest rows need)."""
    rows = np.arange(len(q))
    steps = 0
    miss = np.empty_like(target)
    while True:
        p, jq = chain.position_and_jacobian(q[rows])
        e = target[rows] - p - r[rows]
        miss[rows] = e
        bad = np.abs(e).max(axis=1) >= tol_mm
        if not bad.any() or steps >= budget:
            return steps, miss
        rows, e, jq = rows[bad], e[bad], jq[bad]
        jjt = jq @ np.swapaxes(jq, 1, 2) + DAMPING_MM2 * np.eye(3)
        q[rows] += np.einsum("nji,nj->ni", jq, np.linalg.solve(jjt, e[..., None])[..., 0])
        steps += 1


def compensate(chain: FastChain, q_start: np.ndarray, target_mm: np.ndarray,
               residual: Callable[[np.ndarray], np.ndarray] | None = None,
               tol_mm: float = TOL_MM, max_iterations: int = MAX_ITERATIONS,
               residual_tol_mm: float = RESIDUAL_TOL_MM, max_passes: int = MAX_PASSES
               ) -> Compensation:
    """Joints q with chain(q) + residual(q) = target, from q_start (the nominal joint targets).

    Inner loop: q <- q + J^T (J J^T + lambda^2 I)^-1 (target - chain(q) - r), the minimum-norm
    joint change (the orientation moves as little as the position correction needs), with the
    learned error r held, until the miss is below tol_mm; outer loop: r <- residual(q), a fixed
    point on the learned error, until r moves by less than residual_tol_mm (a forest's own
    gradient is zero almost everywhere, so it is not used). The reported miss is against the
    learned error at the returned joints.
    """
    q = np.array(np.atleast_2d(q_start), float)
    target = np.atleast_2d(np.asarray(target_mm, float))
    r = np.zeros_like(target) if residual is None else residual(q)
    it, miss = _newton(chain, q, target, r, tol_mm, max_iterations)
    passes = 0
    while residual is not None and passes < max_passes:
        r_new = residual(q)
        moved = np.abs(r_new - r).max()
        passes += 1
        # the miss against the learned error at the returned joints: q has not moved since
        # the miss was computed, only r has
        miss = miss - (r_new - r)
        r = r_new
        if moved < residual_tol_mm:
            break
        steps, miss = _newton(chain, q, target, r, tol_mm, max_iterations)
        it += steps
    return Compensation(q, np.linalg.norm(miss, axis=1), it, passes)
