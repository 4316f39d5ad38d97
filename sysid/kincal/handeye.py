"""Robot-world / hand-eye registration from paired frames: the measurement (tracker) frame's
pose X in the robot base frame's place and the probe's pose Y on the flange, such that
``probe_i = X . flange_i . Y`` for every pose (the AX = YB problem, Zhuang, Roth and Sudhakar
1994, IEEE Trans. Robotics and Automation 10(4)). It is the registration the
configuration-to-error forest study (§4.1) does in its measurement software before any sample
is taken ("the precise registration of the measurement coordinate system and the robot base
coordinate system"), and the one the ipa data set ships a separate measurement for
(calibration_handeye.csv, docs/reference.md §9).

Closed-form start (rotation axes of relative motions, then linear translations), then
Levenberg-Marquardt on positions (mm) and rotations (mrad, 1 mrad ~ 1 mm as in calibrate.py).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from sysid.kincal.data import DataError

MRAD_PER_RAD = 1e3


@dataclass(frozen=True)
class HandEye:
    """X: measurement frame <- robot base (4x4, mm); Y: flange <- probe (4x4, mm); the fit's
    RMS position (mm) and rotation (mrad) residuals over the poses."""

    measurement_from_base: np.ndarray
    flange_from_probe: np.ndarray
    rms_mm: float
    rms_mrad: float

    def to_base(self, points_mm: np.ndarray) -> np.ndarray:
        """Measured points (N,3) mm re-expressed in the robot base frame."""
        inv = np.linalg.inv(self.measurement_from_base)
        return np.asarray(points_mm) @ inv[:3, :3].T + inv[:3, 3]


def _hom(rot: np.ndarray, t: np.ndarray) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3], out[:3, 3] = rot, t
    return out


def _residuals(x: np.ndarray, y: np.ndarray, flange: np.ndarray, probe: np.ndarray):
    """Position (N,3) mm and rotation-vector (N,3) rad misfits of X flange Y against probe."""
    pred = x @ flange @ y
    rot = Rotation.from_matrix(np.einsum("nji,njk->nik", pred[:, :3, :3], probe[:, :3, :3]))
    return pred[:, :3, 3] - probe[:, :3, 3], rot.as_rotvec()


def _initial(flange: np.ndarray, probe: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Closed-form X and Y: R_X maps the rotation axes of the flange's relative motions onto
    the probe's (A_ij = R_X B_ij R_X^T), R_Y is the mean of R_F^T R_X^T R_P, and the
    translations solve p_P = R_X R_F t_Y + t_X + R_X p_F linearly."""
    n = len(flange)
    a_axes, b_axes = [], []
    for i in range(n):
        for j in range(i + 1, n):
            a = Rotation.from_matrix(probe[i, :3, :3] @ probe[j, :3, :3].T).as_rotvec()
            b = Rotation.from_matrix(flange[i, :3, :3] @ flange[j, :3, :3].T).as_rotvec()
            a_axes.append(a)
            b_axes.append(b)
    # the axes are free vectors: the rotation about the origin (Kabsch without centring)
    a_arr, b_arr = np.array(a_axes), np.array(b_axes)
    u, _, vt = np.linalg.svd(b_arr.T @ a_arr)
    s = np.diag([1.0, 1.0, np.sign(np.linalg.det(vt.T @ u.T))])
    rx = vt.T @ s @ u.T
    ry = Rotation.from_matrix(np.einsum("nji,jk,nkl->nil", flange[:, :3, :3], rx.T,
                                        probe[:, :3, :3])).mean().as_matrix()
    lhs = np.concatenate([np.einsum("ij,njk->nik", rx, flange[:, :3, :3]),
                          np.broadcast_to(np.eye(3), (n, 3, 3))], axis=2).reshape(-1, 6)
    rhs = (probe[:, :3, 3] - flange[:, :3, 3] @ rx.T).ravel()
    t = np.linalg.lstsq(lhs, rhs, rcond=None)[0]
    return _hom(rx, t[3:]), _hom(ry, t[:3])


def solve(flange_mm: np.ndarray, probe_mm: np.ndarray) -> HandEye:
    """X and Y from paired frames (N,4,4): probe_i = X flange_i Y, in the least-squares sense
    over positions (mm) and rotations (mrad). DataError below 3 poses (X and Y are 12 unknowns,
    each pose gives 6 equations, and two poses leave the rotation about their common axis)."""
    flange, probe = np.asarray(flange_mm, float), np.asarray(probe_mm, float)
    if len(flange) < 3 or flange.shape != probe.shape:
        raise DataError(f"hand-eye registration needs at least 3 paired poses "
                        f"(got {len(flange)})")
    x0, y0 = _initial(flange, probe)

    def unpack(z):
        return (_hom(Rotation.from_rotvec(z[:3]).as_matrix() @ x0[:3, :3], x0[:3, 3] + z[3:6]),
                _hom(y0[:3, :3] @ Rotation.from_rotvec(z[6:9]).as_matrix(), y0[:3, 3] + z[9:]))

    def fun(z):
        dp, dr = _residuals(*unpack(z), flange, probe)
        return np.concatenate([dp.ravel(), MRAD_PER_RAD * dr.ravel()])

    res = least_squares(fun, np.zeros(12), method="lm", xtol=1e-12, ftol=1e-12)
    x, y = unpack(res.x)
    dp, dr = _residuals(x, y, flange, probe)
    return HandEye(x, y, float(np.sqrt(np.mean(np.sum(dp ** 2, axis=1)))),
                   float(MRAD_PER_RAD * np.sqrt(np.mean(np.sum(dr ** 2, axis=1)))))
