"""Synthetic "as-built" robots with known truth: seeded parameter errors, a measurement frame,
a smooth unmodelled error field and tracker noise (for recovery and compensation checks)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from sysid.kincal.chain import Chain, fk, fk_frames
from sysid.kincal.data import PoseSet, grid_groups
from sysid.kincal.dh import RobotTable, build_chain


@dataclass(frozen=True)
class AsBuilt:
    """A true chain (measurement-frame base0, true parameters) and an unmodelled field."""

    chain: Chain
    params: np.ndarray
    field_amplitude_mm: float = 0.0
    field_phase: np.ndarray | None = None

    def field(self, q: np.ndarray) -> np.ndarray:
        """A smooth error field (N,3) mm: one period per joint revolution, like a gear's
        transmission error, seeded phases, zero when the amplitude is zero."""
        q = np.atleast_2d(q)
        if self.field_amplitude_mm == 0.0:
            return np.zeros((len(q), 3))
        ph = self.field_phase
        n = q.shape[1]
        out = np.stack([np.sin(q[:, i % n] + ph[i]) + 0.5 * np.cos(q[:, (i + 3) % n] + ph[i + 3])
                        for i in range(3)], axis=1)
        return self.field_amplitude_mm * out / 1.5

    def position(self, q: np.ndarray) -> np.ndarray:
        """The true tool position (N,3) mm in the measurement frame."""
        return fk(self.chain, self.params, q) + self.field(q)

    def rotation(self, q: np.ndarray) -> np.ndarray:
        """The true tool-frame rotation (N,3,3) in the measurement frame."""
        return fk_frames(self.chain, self.params, q)[:, :3, :3]


def as_built(table: RobotTable, seed: int, length_mm: float = 0.5, angle_rad: float = 5e-4,
             field_amplitude_mm: float = 0.0, gravity: bool = False, harmonics: int = 0,
             probe_rz_rad: float | None = None) -> AsBuilt:
    """Uniform errors of +/-length_mm and +/-angle_rad on every parameter (the joint-angle
    harmonics too, when asked for), the robot placed in a measurement frame some metres away,
    and an optional smooth field; probe_rz_rad: a tool rotation in the chain (a probe mounted
    turned by this angle about the flange z, plus the angle errors) for orientation data."""
    rng = np.random.default_rng(seed)
    chain = build_chain(table, gravity=gravity, harmonics=harmonics,
                        tool_rotation=probe_rz_rad is not None)
    scale = np.array([length_mm if p.unit == "mm" else angle_rad for p in chain.params])
    params = chain.nominal + rng.uniform(-1.0, 1.0, len(scale)) * scale
    if probe_rz_rad is not None:
        params[chain.names.index("tool_rz")] += probe_rz_rad
    frame = np.eye(4)
    frame[:3, :3] = Rotation.from_euler("zyx", rng.uniform(-0.3, 0.3, 3) * [10, 1, 1]).as_matrix()
    frame[:3, 3] = rng.uniform(-3000.0, 3000.0, 3)
    phases = rng.uniform(0, 2 * np.pi, 6)
    return AsBuilt(chain.with_base0(frame), params, field_amplitude_mm, phases)


def random_joints(n: int, n_joints: int, seed: int, span_rad: float = np.pi) -> np.ndarray:
    """Joint vectors uniform in [-span, span] (rad)."""
    return np.random.default_rng(seed).uniform(-span_rad, span_rad, (n, n_joints))


def measure(robot: AsBuilt, q: np.ndarray, noise_mm: float, seed: int,
            rot_noise_rad: float | None = None) -> PoseSet:
    """Tracker measurements of the true tool positions with isotropic Gaussian noise; with
    rot_noise_rad, of the tool orientations too (a Gaussian rotation vector per pose)."""
    rng = np.random.default_rng(seed)
    xyz = robot.position(q) + rng.normal(0.0, noise_mm, (len(q), 3))
    rot = None
    if rot_noise_rad is not None:
        noise = Rotation.from_rotvec(rng.normal(0.0, rot_noise_rad, (len(q), 3))).as_matrix()
        rot = noise @ robot.rotation(q)
    return PoseSet(np.asarray(q, float), xyz, grid_groups(q * 1e3), "synthetic", rot=rot)
