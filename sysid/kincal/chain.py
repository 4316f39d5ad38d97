"""Serial kinematic chains as sequences of elementary transforms: vectorised forward kinematics
and the analytic Jacobian of the tool point with respect to every parameter and every joint.

A chain is ``base0 . E_1(v_1) . E_2(v_2) ... E_m(v_m)`` where each ``E_k`` is a translation
along or a rotation about one local axis (tx, ty, tz, rx, ry, rz) and its value is
``v_k = params[param_k] + q[joint_k] + sum_t params[g_t] * tau_t(q)`` (gravity terms t acting
on joint element k). Standard DH
(``Rz(theta) Tz(d) Tx(a) Rx(alpha)``), modified DH (``Rx(alpha) Tx(a) Rz(theta) Tz(d)``, seed
002 §3), Hayati's beta about y for parallel axes (seed 002 eq. for Delta x: beta_2, beta_3),
base and tool are all such sequences, so one Jacobian formula covers them:
``dp/dv_k = axis_k x (p - o_k)`` for a rotation, ``axis_k`` for a translation, with ``axis_k`` and
``o_k`` the world axis and origin of the frame of element k. Lengths in mm, angles in rad.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

KINDS = ("tx", "ty", "tz", "rx", "ry", "rz")
GROUPS = ("length", "offset", "twist", "zero", "beta", "base", "tool", "gravity", "harmonic")
"""Parameter groups of seed 002 Table 1 (link length a, joint offset d, twist alpha, zero
position theta) plus the parallel-joint beta, the base and tool transforms, the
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


@dataclass(frozen=True)
class Link:
    """One row of a DH table: a, d in mm; alpha, theta (offset) in rad; joint 'R', 'P' or 'F'."""

    a_mm: float
    alpha_rad: float
    d_mm: float
    theta_rad: float
    joint: str = "R"
    beta: bool | None = None
    """Add Hayati's beta (rotation about y); None: automatic for parallel consecutive axes."""


@dataclass(frozen=True)
class RobotTable:
    """A nominal robot: DH convention ('std' or 'mdh'), links, nominal tool point (mm), source."""

    name: str
    convention: str
    links: tuple[Link, ...]
    tool_mm: tuple[float, float, float] = (0.0, 0.0, 0.0)
    source: str = ""
    base_rz_rad: float = 0.0
    """Nominal rotation of the robot's reference frame about the first axis (e.g. pi for the
    ROS base_link of a UR, whose x and y are those of ur_kin.cpp negated)."""

    @property
    def n_joints(self) -> int:
        """Number of moving joints (revolute or prismatic)."""
        return sum(link.joint in "RP" for link in self.links)


def _parallel(alpha_rad: float) -> bool:
    """Whether a twist makes two consecutive joint axes parallel (alpha = 0 or pi)."""
    return abs(np.sin(alpha_rad)) < 1e-9


def build_chain(table: RobotTable, *, base: bool = True, tool: bool = True,
                gravity: bool = False, harmonics: int = 0, tool_rotation: bool = False) -> Chain:
    """The parameterised chain of a DH table: every geometric parameter, beta terms where
    consecutive axes are parallel, a 6-parameter base and a 3-parameter tool point; optional
    gravity-deflection terms, sin/cos harmonics of orders 1..harmonics on every revolute
    joint and a tool rotation (x, y, z after the tool point: it turns the measured frame,
    not the point) for orientation data."""
    if table.convention not in ("std", "mdh"):
        raise ValueError(f"unknown DH convention {table.convention!r} (std or mdh)")
    elems: list[Elem] = []
    params: list[Param] = []
    nominal: list[float] = []

    def add(name, group, unit, value, kind, joint=-1):
        params.append(Param(name, group, unit))
        nominal.append(float(value))
        elems.append(Elem(kind, len(params) - 1, joint))

    if base:
        for ax in "xyz":
            add(f"base_{ax}", "base", "mm", 0.0, f"t{ax}")
        for ax in "zyx":
            add(f"base_r{ax}", "base", "rad", table.base_rz_rad if ax == "z" else 0.0, f"r{ax}")
    joint = 0
    joint_elems: list[int] = []
    n = len(table.links)
    for i, link in enumerate(table.links, start=1):
        jr = joint if link.joint == "R" else -1
        jp = joint if link.joint == "P" else -1
        if link.joint not in "RPF":
            raise ValueError(f"link {i}: joint must be R, P or F, not {link.joint!r}")
        if table.convention == "std":
            beta = link.beta if link.beta is not None else (_parallel(link.alpha_rad) and i < n
                                                            and link.joint != "F")
            add(f"theta{i}", "zero", "rad", link.theta_rad, "rz", jr)
            if jr >= 0:
                joint_elems.append(len(elems) - 1)
            add(f"d{i}", "offset", "mm", link.d_mm, "tz", jp)
            add(f"a{i}", "length", "mm", link.a_mm, "tx")
            add(f"alpha{i}", "twist", "rad", link.alpha_rad, "rx")
            if beta:
                add(f"beta{i}", "beta", "rad", 0.0, "ry")
        else:
            beta = link.beta if link.beta is not None else (_parallel(link.alpha_rad) and i > 1)
            add(f"alpha{i - 1}", "twist", "rad", link.alpha_rad, "rx")
            add(f"a{i - 1}", "length", "mm", link.a_mm, "tx")
            if beta:
                add(f"beta{i}", "beta", "rad", 0.0, "ry")
            add(f"theta{i}", "zero", "rad", link.theta_rad, "rz", jr)
            if jr >= 0:
                joint_elems.append(len(elems) - 1)
            add(f"d{i}", "offset", "mm", link.d_mm, "tz", jp)
        if link.joint in "RP":
            joint += 1
    if tool:
        for ax, v in zip("xyz", table.tool_mm):
            add(f"tool_{ax}", "tool", "mm", v, f"t{ax}")
        if tool_rotation:
            for ax in "xyz":
                add(f"tool_r{ax}", "tool", "rad", 0.0, f"r{ax}")
    terms: list[tuple[int, int]] = []
    gravity_params: list[int] = []
    if gravity:
        for k in _gravity_candidates(table, elems, params, nominal, joint_elems):
            joint_name = params[elems[k].param].name
            later = [j for j in joint_elems if j > k]
            for load in ([later[0]] if later else []) + [-1]:
                where = "tool" if load < 0 else params[elems[load].param].name.replace(
                    "theta", "joint")
                params.append(Param(f"g_{joint_name}_{where}", "gravity", "rad/m"))
                nominal.append(0.0)
                terms.append((k, load))
                gravity_params.append(len(params) - 1)
    harmonic_terms: list[tuple[int, int, int]] = []
    harmonic_params: list[int] = []
    for k in joint_elems:
        joint_name = params[elems[k].param].name
        for h in range(1, harmonics + 1):
            for kind, fn in enumerate(("sin", "cos")):
                params.append(Param(f"h_{joint_name}_{fn}{h}", "harmonic", "rad"))
                nominal.append(0.0)
                harmonic_terms.append((k, h, kind))
                harmonic_params.append(len(params) - 1)
    base0 = np.eye(4)
    if not base:
        c, s = np.cos(table.base_rz_rad), np.sin(table.base_rz_rad)
        base0[:2, :2] = [[c, -s], [s, c]]
    return Chain(tuple(elems), tuple(params), np.array(nominal), table.n_joints, base0,
                 tuple(terms), tuple(gravity_params), tuple(harmonic_terms),
                 tuple(harmonic_params))


GRAVITY_SHARE = 0.25
"""A joint gets a compliance term when its gravity moment varies by at least this share of the
largest one: the shoulder and elbow, which carry the arm, not the wrist joints, which carry
only the wrist and tool and whose terms would only absorb noise."""


def _gravity_candidates(table, elems, params, nominal, joint_elems) -> list[int]:
    """Revolute joint elements whose gravity moment varies strongly over the joint space
    (horizontal axes that carry the arm): the joints a compliance term acts on."""
    probe = Chain(tuple(elems), tuple(params), np.array(nominal), table.n_joints, np.eye(4),
                  tuple((k, -1) for k in joint_elems), tuple(range(len(joint_elems))))
    rng = np.random.default_rng(0)
    q = rng.uniform(-np.pi, np.pi, (64, table.n_joints))
    spread = gravity_torques(probe, q).std(axis=0)
    return [k for k, s in zip(joint_elems, spread) if s > GRAVITY_SHARE * spread.max()]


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
