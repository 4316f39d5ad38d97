"""Feedforward compensation: joint targets such that the calibrated model plus the learned
error lands on the commanded point (seed 001 §5's feedforward correction, done by Jacobian
iteration on the calibrated chain instead of subtracting the predicted error)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from sysid.kincal.chain import FastChain

DAMPING_MM2 = 1e-6
"""Damped least squares: lambda^2 added to J J^T (mm^2), negligible against J J^T of an arm
away from singularities, bounded steps near them."""
TOL_MM = 1e-4
MAX_ITERATIONS = 20


@dataclass(frozen=True)
class Compensation:
    """Corrected joints (N,n), the model's remaining miss (N,) mm and the iterations used."""

    q: np.ndarray
    miss_mm: np.ndarray
    iterations: int


def compensate(chain: FastChain, q_start: np.ndarray, target_mm: np.ndarray,
               residual: Callable[[np.ndarray], np.ndarray] | None = None,
               tol_mm: float = TOL_MM, max_iterations: int = MAX_ITERATIONS) -> Compensation:
    """Joints q with chain(q) + residual(q) = target, from q_start (the nominal joint targets).

    Inner loop: q <- q + J^T (J J^T + lambda^2 I)^-1 (target - chain(q) - r), the minimum-norm
    joint change (the orientation moves as little as the position correction needs), with the
    learned error r held; outer loop: r <- residual(q) until it no longer changes. A forest is
    piecewise constant, so its own gradient is not used: the outer loop is a fixed point on it
    and costs one forest evaluation per pass (two, typically).
    """
    q = np.array(np.atleast_2d(q_start), float)
    target = np.atleast_2d(np.asarray(target_mm, float))
    r = np.zeros_like(target) if residual is None else residual(q)
    it = 0
    while True:
        p, jq = chain.position_and_jacobian(q)
        e = target - p - r
        while it < max_iterations and np.abs(e).max() >= tol_mm:
            jjt = jq @ np.swapaxes(jq, 1, 2) + DAMPING_MM2 * np.eye(3)
            q = q + np.einsum("nji,nj->ni", jq, np.linalg.solve(jjt, e[..., None])[..., 0])
            p, jq = chain.position_and_jacobian(q)
            e = target - p - r
            it += 1
        if residual is None or it >= max_iterations:
            break
        r_new = residual(q)
        moved = np.abs(r_new - r).max()
        r = r_new
        if moved < tol_mm:
            break
    e = target - p - r
    return Compensation(q, np.linalg.norm(e, axis=1), it)
