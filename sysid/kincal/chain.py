"""Serial kinematic chains as sequences of elementary transforms: vectorised forward kinematics
and the analytic Jacobian of the tool point with respect to every parameter and every joint
(the one DH forward kinematics of the project: `sysid.kincal.dh` builds a chain from a DH
table, `sysid.kincal.compiled_chain` folds one for the control loop).

A chain is ``base0 . E_1(v_1) . E_2(v_2) ... E_m(v_m)`` where each ``E_k`` is a translation
along or a rotation about one local axis (tx, ty, tz, rx, ry, rz) and its value is
``v_k = params[param_k] + q[joint_k] + sum_t params[g_t] * tau_t(q)`` (gravity terms t acting
on joint element k). Standard DH (``Rz(theta) Tz(d) Tx(a) Rx(alpha)``), modified DH
(``Rx(alpha) Tx(a) Rz(theta) Tz(d)``, the MDH calibration study's §3), Hayati's beta about y
for parallel axes (that study's equation for Delta x: beta_2, beta_3), base and tool are all
such sequences, so one Jacobian formula covers them:
``dp/dv_k = axis_k x (p - o_k)`` for a rotation, ``axis_k`` for a translation, with ``axis_k`` and
``o_k`` the world axis and origin of the frame of element k. Lengths in mm, angles in rad.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

KINDS = ("tx", "ty", "tz", "rx", "ry", "rz")
GROUPS = ("length", "offset", "twist", "zero", "beta", "base", "tool", "gravity", "harmonic")
"""Parameter groups of the MDH calibration study's Table 1 (link length a, joint offset d,
twist alpha, zero position theta) plus the parallel-joint beta, the base and tool transforms, the
gravity-deflection coefficients and the joint-angle harmonics (encoder eccentricity and gear
transmission error)."""


@dataclass(frozen=True)
class Elem:
    """One elementary transform: kind, parameter index, joint index (-1: none)."""

    kind: str
    param: int
    joint: int = -1


@dataclass(frozen=True)
class Param:
    """Name, group and unit ('mm', 'rad' or 'rad/m') of one chain parameter."""

    name: str
    group: str
    unit: str


@dataclass(frozen=True)
class Chain:
    """A kinematic chain: elementary transforms, parameter table and nominal values."""

    elems: tuple[Elem, ...]
    params: tuple[Param, ...]
    nominal: np.ndarray
    n_joints: int
    base0: np.ndarray
    gravity_terms: tuple[tuple[int, int], ...] = ()
    """Per gravity coefficient: (joint element it deflects, element whose frame origin carries
    the unit load, -1 for the tool point)."""
    gravity_params: tuple[int, ...] = ()
    """Parameter index of each gravity coefficient."""
    harmonic_terms: tuple[tuple[int, int, int], ...] = ()
    """Per joint-angle harmonic: (revolute joint element k, order h, 0 for sin / 1 for cos): the
    element's angle gains ``c sin(h q)`` or ``c cos(h q)`` of its own joint reading q, the
    first-order model of an eccentric encoder or a gear's transmission error (Whitney, Lozinski
    and Rourke 1986, J. Dyn. Sys. Meas. Control 108(1); docs/reference.md §9)."""
    harmonic_params: tuple[int, ...] = ()
    """Parameter index of each harmonic coefficient (rad)."""

    @property
    def names(self) -> list[str]:
        """Parameter names in vector order."""
        return [p.name for p in self.params]

    def with_base0(self, base0: np.ndarray) -> Chain:
        """The same chain with another fixed base pre-transform (e.g. a tracker registration)."""
        return Chain(self.elems, self.params, self.nominal, self.n_joints,
                     np.asarray(base0, float), self.gravity_terms, self.gravity_params,
                     self.harmonic_terms, self.harmonic_params)

    def unit_scale(self) -> np.ndarray:
        """Scale of each parameter so that 1 mrad counts as 1 mm (docs/reference.md §9)."""
        return np.array([1.0 if p.unit == "mm" else 1e-3 for p in self.params])


_AXIS = {"x": 0, "y": 1, "z": 2}


def _apply(F: np.ndarray, kind: str, v: np.ndarray) -> None:
    """Right-multiply the frames F (4 columns, 3 rows, N poses) in place by kind(v)."""
    ax = _AXIS[kind[1]]
    if kind[0] == "t":
        F[3] += F[ax] * v
        return
    i, j = [(1, 2), (2, 0), (0, 1)][ax]
    c, s = np.cos(v), np.sin(v)
    ci = F[i].copy()
    F[i] = c * ci + s * F[j]
    F[j] = c * F[j] - s * ci


def _values(chain: Chain, params: np.ndarray, q: np.ndarray, tau: np.ndarray | None):
    """Value of every element for every pose, shape (m, N)."""
    n = q.shape[0]
    vals = np.empty((len(chain.elems), n))
    by_param = params.T if params.ndim == 2 else params  # rows of parameters, contiguous
    if params.ndim == 2:
        by_param = np.ascontiguousarray(by_param)
    qt = np.ascontiguousarray(q.T)
    for k, e in enumerate(chain.elems):
        vals[k] = by_param[e.param]
        if e.joint >= 0:
            vals[k] += qt[e.joint]
    if tau is not None:
        for t, (k, _) in enumerate(chain.gravity_terms):
            vals[k] += by_param[chain.gravity_params[t]] * tau[:, t]
    for t, (k, h, kind) in enumerate(chain.harmonic_terms):
        vals[k] += by_param[chain.harmonic_params[t]] * harmonic_basis(qt[chain.elems[k].joint],
                                                                      h, kind)
    return vals


def harmonic_basis(q_rad: np.ndarray, order: int, kind: int) -> np.ndarray:
    """sin(order q) (kind 0) or cos(order q) (kind 1)."""
    return np.sin(order * q_rad) if kind == 0 else np.cos(order * q_rad)


def harmonic_slope(q_rad: np.ndarray, order: int, kind: int) -> np.ndarray:
    """d/dq of harmonic_basis."""
    return order * (np.cos(order * q_rad) if kind == 0 else -np.sin(order * q_rad))


def _frames(chain: Chain, vals: np.ndarray, keep: bool):
    """Cumulative frames as (4 columns, 3 rows, N); with keep, also the world axis and origin
    (3, N) of every element."""
    n = vals.shape[1]
    F = np.repeat(np.asarray(chain.base0, float)[:3].T[:, :, None], n, axis=2)
    axes = np.empty((len(chain.elems), 3, n)) if keep else None
    origins = np.empty((len(chain.elems), 3, n)) if keep else None
    for k, e in enumerate(chain.elems):
        _apply(F, e.kind, vals[k])
        if keep:
            axes[k] = F[_AXIS[e.kind[1]]]
            origins[k] = F[3]
    return F, axes, origins


def _homogeneous(F: np.ndarray) -> np.ndarray:
    """(N,4,4) homogeneous matrices of frames in the (4, 3, N) layout."""
    out = np.zeros((F.shape[2], 4, 4))
    out[:, :3, :] = np.moveaxis(F, 2, 0).transpose(0, 2, 1)
    out[:, 3, 3] = 1.0
    return out


def gravity_torques(chain: Chain, q: np.ndarray) -> np.ndarray | None:
    """Gravity moment (m) of each term's unit load about its joint, nominal geometry (N, T).

    tau_j = axis_j . ((p_tool - o_j) x g) with g = -z of the robot base; a joint deflects by
    c_j * tau_j (c_j in rad/m), the usual linear joint-compliance model.
    """
    if not chain.gravity_terms:
        return None
    q = np.atleast_2d(np.asarray(q, float))
    nominal = chain.nominal.copy()
    vals = _values(chain, nominal, q, None)
    F, axes, origins = _frames(chain.with_base0(np.eye(4)), vals, keep=True)
    g = np.array([0.0, 0.0, -1.0])
    tau = [np.einsum("in,ni->n", axes[k],
                     np.cross(((F[3] if load < 0 else origins[load]) - origins[k]).T, g)) * 1e-3
           for k, load in chain.gravity_terms]
    return np.stack(tau, axis=1)


def fk(chain: Chain, params: np.ndarray, q: np.ndarray, tau: np.ndarray | None = None
       ) -> np.ndarray:
    """Tool-point positions (N,3) in the base0 frame for joint vectors q (N, n_joints); params
    is one vector (P,) or one per pose (N, P); tau: precomputed gravity_torques(chain, q)."""
    q = np.atleast_2d(np.asarray(q, float))
    if tau is None:
        tau = gravity_torques(chain, q)
    vals = _values(chain, np.asarray(params, float), q, tau)
    return _frames(chain, vals, keep=False)[0][3].T.copy()


def base_frame(chain: Chain, params: np.ndarray) -> np.ndarray:
    """The robot's reference frame in the base0 (measurement) frame: base0 and the base
    parameters only (4x4)."""
    base = [k for k, e in enumerate(chain.elems) if chain.params[e.param].group == "base"]
    sub = Chain(tuple(chain.elems[k] for k in base), chain.params, chain.nominal, 0,
                chain.base0)
    vals = _values(sub, np.asarray(params, float), np.zeros((1, 0)), None)
    return _homogeneous(_frames(sub, vals, keep=False)[0])[0]


def fk_frames(chain: Chain, params: np.ndarray, q: np.ndarray, tau: np.ndarray | None = None
              ) -> np.ndarray:
    """Full tool frames (N,4,4) in the base0 frame; tau: precomputed gravity_torques(chain, q)."""
    q = np.atleast_2d(np.asarray(q, float))
    if tau is None:
        tau = gravity_torques(chain, q)
    vals = _values(chain, np.asarray(params, float), q, tau)
    return _homogeneous(_frames(chain, vals, keep=False)[0])


def jacobians(chain: Chain, params: np.ndarray, q: np.ndarray, joints: bool = True,
              tau: np.ndarray | None = None):
    """Positions (N,3), d p / d params (N,3,P) (analytic) and d p / d q (N,3,n_joints)
    (analytic; with gravity terms, the deflection's own joint dependence by differences);
    tau: precomputed gravity_torques(chain, q)."""
    q = np.atleast_2d(np.asarray(q, float))
    params = np.asarray(params, float)
    if tau is None:
        tau = gravity_torques(chain, q)
    vals = _values(chain, params, q, tau)
    F, axes, origins = _frames(chain, vals, keep=True)
    p = F[3].T.copy()
    n = q.shape[0]
    jp = np.zeros((n, 3, len(chain.params)))
    jq = np.zeros((n, 3, chain.n_joints))
    dtau = None
    for k, e in enumerate(chain.elems):
        col = axes[k].T if e.kind[0] == "t" else np.cross(axes[k].T, p - origins[k].T)
        jp[:, :, e.param] += col
        if e.joint >= 0:
            jq[:, :, e.joint] += col
    for t, (k, _) in enumerate(chain.gravity_terms):
        col = np.cross(axes[k].T, p - origins[k].T)
        g = chain.gravity_params[t]
        jp[:, :, g] += col * tau[:, t][:, None]
        # the deflection c tau(q) also moves with the joints: chain rule through tau
        if joints:
            if dtau is None:
                dtau = _dtau_dq(chain, q)
            jq += col[:, :, None] * params[g] * dtau[:, None, t, :]
    for t, (k, h, kind) in enumerate(chain.harmonic_terms):
        col = np.cross(axes[k].T, p - origins[k].T)
        j = chain.elems[k].joint
        c = chain.harmonic_params[t]
        jp[:, :, c] += col * harmonic_basis(q[:, j], h, kind)[:, None]
        if joints:
            jq[:, :, j] += col * (params[c] * harmonic_slope(q[:, j], h, kind))[:, None]
    return p, jp, jq


def rotation_jacobian(chain: Chain, params: np.ndarray, q: np.ndarray,
                      tau: np.ndarray | None = None):
    """Tool-frame rotations (N,3,3) in the base0 frame and d omega / d params (N,3,P): the
    world-frame rotation vector of a small parameter change (the axis of a rotation element,
    zero for a translation)."""
    q = np.atleast_2d(np.asarray(q, float))
    if tau is None:
        tau = gravity_torques(chain, q)
    vals = _values(chain, np.asarray(params, float), q, tau)
    F, axes, _ = _frames(chain, vals, keep=True)
    jw = np.zeros((q.shape[0], 3, len(chain.params)))
    for k, e in enumerate(chain.elems):
        if e.kind[0] == "r":
            jw[:, :, e.param] += axes[k].T
    for t, (k, _) in enumerate(chain.gravity_terms):
        jw[:, :, chain.gravity_params[t]] += axes[k].T * tau[:, t][:, None]
    for t, (k, h, kind) in enumerate(chain.harmonic_terms):
        basis = harmonic_basis(q[:, chain.elems[k].joint], h, kind)
        jw[:, :, chain.harmonic_params[t]] += axes[k].T * basis[:, None]
    return np.moveaxis(F[:3], 2, 0).transpose(0, 2, 1), jw


def _dtau_dq(chain: Chain, q: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """d tau / d q (N, n_gravity, n_joints) by central differences (tau is the nominal
    geometry's gravity moment, a smooth function of the joints only)."""
    out = np.empty((len(q), len(chain.gravity_terms), chain.n_joints))
    for j in range(chain.n_joints):
        d = np.zeros_like(q)
        d[:, j] = h
        out[:, :, j] = (gravity_torques(chain, q + d) - gravity_torques(chain, q - d)) / (2 * h)
    return out
