"""Feedforward compensation: joint targets such that the calibrated model plus the learned
error lands on the commanded point (seed 001 §5's feedforward correction, done by Jacobian
iteration on the calibrated chain instead of subtracting the predicted error)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from sysid.kincal.chain import Chain, jacobians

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


def compensate(chain: Chain, params: np.ndarray, q_start: np.ndarray, target_mm: np.ndarray,
               residual: Callable[[np.ndarray], np.ndarray] | None = None,
               tol_mm: float = TOL_MM, max_iterations: int = MAX_ITERATIONS) -> Compensation:
    """Iterate q <- q + J^T (J J^T + lambda^2 I)^-1 (target - fk(q) - residual(q)) from q_start
    (the nominal joint targets): the minimum-norm joint change, so the orientation moves as
    little as the position correction needs. The residual model's own gradient is not used
    (a forest is piecewise constant): the iteration is a fixed point on it."""
    q = np.array(np.atleast_2d(q_start), float)
    target = np.atleast_2d(np.asarray(target_mm, float))
    def miss_of(q):
        p, _, jq = jacobians(chain, params, q)
        if residual is not None:
            p = p + residual(q)
        return target - p, jq

    e, jq = miss_of(q)
    it = 0
    while it < max_iterations and np.linalg.norm(e, axis=1).max() >= tol_mm:
        jjt = jq @ np.swapaxes(jq, 1, 2) + DAMPING_MM2 * np.eye(3)
        q = q + np.einsum("nji,nj->ni", jq, np.linalg.solve(jjt, e[..., None])[..., 0])
        e, jq = miss_of(q)
        it += 1
    return Compensation(q, np.linalg.norm(e, axis=1), it)
