"""A chain with its parameters folded in (`compile_chain`): constant transforms between the
joints, so a pose costs one small product per link, fast enough for the control loop's
compensation (`sysid.kincal.compensation`). Lengths in mm, angles in rad."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sysid.kincal.chain import Chain, harmonic_basis

_ELEMENTARY = {
    "tx": lambda v: _hom(np.eye(3), [v, 0, 0]), "ty": lambda v: _hom(np.eye(3), [0, v, 0]),
    "tz": lambda v: _hom(np.eye(3), [0, 0, v]),
    "rx": lambda v: _hom(_rot(0, v), [0, 0, 0]), "ry": lambda v: _hom(_rot(1, v), [0, 0, 0]),
    "rz": lambda v: _hom(_rot(2, v), [0, 0, 0]),
}


def _hom(r, t) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3] = r
    out[:3, 3] = t
    return out


def _rot(axis: int, v: float) -> np.ndarray:
    c, s = np.cos(v), np.sin(v)
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    r = np.eye(3)
    r[i, i], r[i, j], r[j, i], r[j, j] = c, -s, s, c
    return r


@dataclass(frozen=True)
class FastChain:
    """A chain with its parameters folded in: constant 4x4 transforms between the joints, so a
    pose costs one small product per link (for control-loop compensation)."""

    consts: np.ndarray
    """(n_joints + 1, 4, 4): base .. before joint 1, ..., after the last joint .. tool."""
    prismatic: np.ndarray
    """Per joint: True for a translation along z, False for a rotation about z."""
    gravity: tuple[tuple[int, int, float], ...] = ()
    """(joint deflected, load joint or -1 for the tool, coefficient) per gravity term."""
    nominal: FastChain | None = None
    """The nominal chain (its gravity moments drive the deflections)."""
    harmonics: tuple[tuple[int, int, int, float], ...] = ()
    """(joint, order, 0 sin / 1 cos, coefficient rad) per joint-angle harmonic."""

    def frames(self, q: np.ndarray, deflection: np.ndarray | None = None):
        """Tool points (N,3) and the joint axes and origins (n_joints, N, 3)."""
        q = np.atleast_2d(q)
        v = q if deflection is None else q + deflection
        n, m = q.shape[0], len(self.prismatic)
        T = np.broadcast_to(self.consts[0][:3], (n, 3, 4))
        axes = np.empty((m, n, 3))
        origins = np.empty((m, n, 3))
        for j in range(m):
            T = T.copy()
            if self.prismatic[j]:  # right-multiply by Tz(v)
                T[:, :, 3] += T[:, :, 2] * v[:, j, None]
            else:  # right-multiply by Rz(v)
                c, s = np.cos(v[:, j])[:, None], np.sin(v[:, j])[:, None]
                x, y = T[:, :, 0].copy(), T[:, :, 1]
                T[:, :, 0] = c * x + s * y
                T[:, :, 1] = c * y - s * x
            axes[j], origins[j] = T[:, :, 2], T[:, :, 3]
            T = T @ self.consts[j + 1]
        return T[:, :, 3], axes, origins

    def deflections(self, q: np.ndarray) -> np.ndarray | None:
        """Gravity deflection (from the nominal geometry) plus the harmonic angle error of every
        joint (N, n_joints)."""
        if not self.gravity and not self.harmonics:
            return None
        q = np.atleast_2d(q)
        out = np.zeros(q.shape)
        for j, h, kind, coeff in self.harmonics:
            out[:, j] += coeff * harmonic_basis(q[:, j], h, kind)
        if not self.gravity:
            return out
        p, axes, origins = self.nominal.frames(q)
        g = np.array([0.0, 0.0, -1.0])
        for j, load, coeff in self.gravity:
            point = p if load < 0 else origins[load]
            out[:, j] += coeff * 1e-3 * np.einsum("ni,ni->n", axes[j],
                                                  np.cross(point - origins[j], g))
        return out

    def position_and_jacobian(self, q: np.ndarray):
        """Tool points (N,3) and d p / d q (N,3,n_joints) (the deflections' own joint
        dependence left out: second order for compensation)."""
        p, axes, origins = self.frames(q, self.deflections(q))
        cols = np.where(self.prismatic[:, None, None], axes, np.cross(axes, p - origins))
        return p, np.moveaxis(cols, 0, 2)


def compile_chain(chain: Chain, params: np.ndarray, _nominal: bool = False) -> FastChain:
    """Fold the parameters of a chain into constant transforms between its joints."""
    params = np.asarray(params, float)
    consts, prismatic, joint_elem = [], [], {}
    cur = np.asarray(chain.base0, float).copy()
    for k, e in enumerate(chain.elems):
        cur = cur @ _ELEMENTARY[e.kind](params[e.param])
        if e.joint >= 0:
            if e.joint != len(prismatic) or e.kind not in ("rz", "tz"):
                raise ValueError("compile_chain needs joints in order, about or along z")
            consts.append(cur)
            prismatic.append(e.kind == "tz")
            joint_elem[k] = e.joint
            cur = np.eye(4)
    consts.append(cur)
    gravity = tuple((joint_elem[k], -1 if load < 0 else joint_elem[load],
                     float(params[chain.gravity_params[t]]))
                    for t, (k, load) in enumerate(chain.gravity_terms))
    nominal = None
    if gravity and not _nominal:
        bare = Chain(chain.elems, chain.params, chain.nominal, chain.n_joints, np.eye(4))
        nominal = compile_chain(bare, chain.nominal, _nominal=True)
    harmonics = tuple((joint_elem[k], h, kind, float(params[chain.harmonic_params[t]]))
                      for t, (k, h, kind) in enumerate(chain.harmonic_terms))
    return FastChain(np.array(consts), np.array(prismatic), gravity, nominal, harmonics)
