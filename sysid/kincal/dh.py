"""Denavit-Hartenberg tables (standard or modified, with a prismatic or a fixed joint where
the robot has one) and the parameterised chain of one (`sysid.kincal.chain`): every geometric
parameter, Hayati's beta where consecutive axes are parallel, a base and a tool, and the
optional gravity-deflection and joint-angle-harmonic terms. Lengths in mm, angles in rad.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sysid.kincal.chain import Chain, Elem, Param, gravity_torques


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


@dataclass
class _Builder:
    """The elements, parameters and nominal values of a chain being built, in vector order."""

    elems: list[Elem] = field(default_factory=list)
    params: list[Param] = field(default_factory=list)
    nominal: list[float] = field(default_factory=list)
    joint_elems: list[int] = field(default_factory=list)
    """Element index of every revolute joint's angle."""

    def param(self, name: str, group: str, unit: str, value: float = 0.0) -> int:
        """A new parameter (index)."""
        self.params.append(Param(name, group, unit))
        self.nominal.append(float(value))
        return len(self.params) - 1

    def add(self, name: str, group: str, unit: str, value: float, kind: str,
            joint: int = -1) -> None:
        """A new parameter and its elementary transform (on a joint, or fixed: -1)."""
        self.elems.append(Elem(kind, self.param(name, group, unit, value), joint))

    def name(self, elem: int) -> str:
        """The parameter name of an element."""
        return self.params[self.elems[elem].param].name


def _add_base(b: _Builder, table: RobotTable) -> None:
    """The 6-parameter base: translation x, y, z, then rotations about z, y, x."""
    for ax in "xyz":
        b.add(f"base_{ax}", "base", "mm", 0.0, f"t{ax}")
    for ax in "zyx":
        b.add(f"base_r{ax}", "base", "rad", table.base_rz_rad if ax == "z" else 0.0, f"r{ax}")


def _add_link(b: _Builder, table: RobotTable, i: int, link: Link, joint: int) -> None:
    """Link i (1-based) of the table, its joint variable the joint-th (revolute: on theta,
    prismatic: on d)."""
    jr = joint if link.joint == "R" else -1
    jp = joint if link.joint == "P" else -1
    if link.joint not in "RPF":
        raise ValueError(f"link {i}: joint must be R, P or F, not {link.joint!r}")
    last = i == len(table.links)
    if table.convention == "std":
        # Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i) [Ry(beta_i)]
        beta = link.beta if link.beta is not None else (_parallel(link.alpha_rad) and not last
                                                        and link.joint != "F")
        b.add(f"theta{i}", "zero", "rad", link.theta_rad, "rz", jr)
        if jr >= 0:
            b.joint_elems.append(len(b.elems) - 1)
        b.add(f"d{i}", "offset", "mm", link.d_mm, "tz", jp)
        b.add(f"a{i}", "length", "mm", link.a_mm, "tx")
        b.add(f"alpha{i}", "twist", "rad", link.alpha_rad, "rx")
        if beta:
            b.add(f"beta{i}", "beta", "rad", 0.0, "ry")
        return
    # Rx(alpha_{i-1}) Tx(a_{i-1}) [Ry(beta_i)] Rz(theta_i) Tz(d_i)
    beta = link.beta if link.beta is not None else (_parallel(link.alpha_rad) and i > 1)
    b.add(f"alpha{i - 1}", "twist", "rad", link.alpha_rad, "rx")
    b.add(f"a{i - 1}", "length", "mm", link.a_mm, "tx")
    if beta:
        b.add(f"beta{i}", "beta", "rad", 0.0, "ry")
    b.add(f"theta{i}", "zero", "rad", link.theta_rad, "rz", jr)
    if jr >= 0:
        b.joint_elems.append(len(b.elems) - 1)
    b.add(f"d{i}", "offset", "mm", link.d_mm, "tz", jp)


def _add_gravity(b: _Builder, table: RobotTable) -> tuple[list, list]:
    """Compliance terms on the joints that carry the arm, one per load (the next joint's
    origin and the tool point): (terms, parameter indices)."""
    terms: list[tuple[int, int]] = []
    gravity_params: list[int] = []
    for k in _gravity_candidates(table, b):
        later = [j for j in b.joint_elems if j > k]
        for load in ([later[0]] if later else []) + [-1]:
            where = "tool" if load < 0 else b.name(load).replace("theta", "joint")
            gravity_params.append(b.param(f"g_{b.name(k)}_{where}", "gravity", "rad/m"))
            terms.append((k, load))
    return terms, gravity_params


def _add_harmonics(b: _Builder, harmonics: int) -> tuple[list, list]:
    """sin and cos of orders 1..harmonics on every revolute joint: (terms, parameter
    indices)."""
    terms: list[tuple[int, int, int]] = []
    harmonic_params: list[int] = []
    for k in b.joint_elems:
        for h in range(1, harmonics + 1):
            for kind, fn in enumerate(("sin", "cos")):
                harmonic_params.append(b.param(f"h_{b.name(k)}_{fn}{h}", "harmonic", "rad"))
                terms.append((k, h, kind))
    return terms, harmonic_params


def build_chain(table: RobotTable, *, base: bool = True, tool: bool = True,
                gravity: bool = False, harmonics: int = 0, tool_rotation: bool = False) -> Chain:
    """The parameterised chain of a DH table: every geometric parameter, beta terms where
    consecutive axes are parallel, a 6-parameter base and a 3-parameter tool point; optional
    gravity-deflection terms, sin/cos harmonics of orders 1..harmonics on every revolute
    joint and a tool rotation (x, y, z after the tool point: it turns the measured frame,
    not the point) for orientation data."""
    if table.convention not in ("std", "mdh"):
        raise ValueError(f"unknown DH convention {table.convention!r} (std or mdh)")
    b = _Builder()
    if base:
        _add_base(b, table)
    joint = 0
    for i, link in enumerate(table.links, start=1):
        _add_link(b, table, i, link, joint)
        if link.joint in "RP":
            joint += 1
    if tool:
        for ax, v in zip("xyz", table.tool_mm):
            b.add(f"tool_{ax}", "tool", "mm", v, f"t{ax}")
        if tool_rotation:
            for ax in "xyz":
                b.add(f"tool_r{ax}", "tool", "rad", 0.0, f"r{ax}")
    terms, gravity_params = _add_gravity(b, table) if gravity else ([], [])
    harmonic_terms, harmonic_params = _add_harmonics(b, harmonics)
    base0 = np.eye(4)
    if not base:
        c, s = np.cos(table.base_rz_rad), np.sin(table.base_rz_rad)
        base0[:2, :2] = [[c, -s], [s, c]]
    return Chain(tuple(b.elems), tuple(b.params), np.array(b.nominal), table.n_joints, base0,
                 tuple(terms), tuple(gravity_params), tuple(harmonic_terms),
                 tuple(harmonic_params))


GRAVITY_SHARE = 0.25
"""A joint gets a compliance term when its gravity moment varies by at least this share of the
largest one: the shoulder and elbow, which carry the arm, not the wrist joints, which carry
only the wrist and tool and whose terms would only absorb noise."""


def _gravity_candidates(table: RobotTable, b: _Builder) -> list[int]:
    """Revolute joint elements whose gravity moment varies strongly over the joint space
    (horizontal axes that carry the arm): the joints a compliance term acts on."""
    joint_elems = b.joint_elems
    probe = Chain(tuple(b.elems), tuple(b.params), np.array(b.nominal), table.n_joints,
                  np.eye(4), tuple((k, -1) for k in joint_elems), tuple(range(len(joint_elems))))
    rng = np.random.default_rng(0)
    q = rng.uniform(-np.pi, np.pi, (64, table.n_joints))
    spread = gravity_torques(probe, q).std(axis=0)
    return [k for k, s in zip(joint_elems, spread) if s > GRAVITY_SHARE * spread.max()]
