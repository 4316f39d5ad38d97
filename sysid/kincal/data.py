"""Measured poses: the ipa UR10 laser-tracker files and the ``q1..qn,x,y,z`` CSV (rad, mm),
with unit checks, and splits that do not leak (random, grouped, chronological).

ipa format (docs/reference.md §9): ``;``-separated, decimal commas; joints in rad, commanded
("Goal") position in m in the robot frame, measured probe position in mm and orientation in
degrees (IPA_EULER) in the tracker frame.
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from clikit import BadInput, read_columns

IPA_EULER = "XYZ"
"""The probe orientation's Euler convention: intrinsic x-y-z in degrees (the data set's own
reader, dataset.py get_LT_TM_trafo; the extrinsic reading leaves the flange-to-probe rotation
varying by hundreds of mrad over the poses, the intrinsic one by about 1.5 mrad)."""
IPA_JOINTS = ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint",
              "wrist_2_joint", "wrist_3_joint")
GRID_ROUND_MM = 1.0
"""Commanded positions closer than this are one grid point (series A repeats grid points
with about 19 orientations each, docs/reference.md §9)."""


class DataError(BadInput):
    """Measurement input that cannot be used (format, columns, NaN, units, too few poses)."""


@dataclass(frozen=True)
class PoseSet:
    """Joint vectors (N,n) rad (mm for prismatic), measured points (N,3) mm and metadata."""

    q: np.ndarray
    xyz_mm: np.ndarray
    groups: np.ndarray
    """Pose-group id per row (repeated commanded points share one)."""
    source: str = ""
    goal_mm: np.ndarray | None = None
    """Commanded tool position in the robot frame (mm), where the file has it."""
    std_mm: np.ndarray | None = None
    rot: np.ndarray | None = None
    """Measured tool-frame rotation (N,3,3) in the measurement frame, where the file has it."""

    def __len__(self) -> int:
        return len(self.q)

    def take(self, idx) -> PoseSet:
        """The subset of rows idx (in that order)."""
        idx = np.asarray(idx)
        return replace(self, q=self.q[idx], xyz_mm=self.xyz_mm[idx], groups=self.groups[idx],
                       goal_mm=None if self.goal_mm is None else self.goal_mm[idx],
                       std_mm=None if self.std_mm is None else self.std_mm[idx],
                       rot=None if self.rot is None else self.rot[idx])


def concat(sets: list[PoseSet]) -> PoseSet:
    """Rows of several pose sets in order; group ids kept distinct per source."""
    offset, groups = 0, []
    for s in sets:
        groups.append(s.groups + offset)
        offset += int(s.groups.max()) + 1 if len(s) else 0
    goal = None if any(s.goal_mm is None for s in sets) else np.vstack([s.goal_mm for s in sets])
    std = None if any(s.std_mm is None for s in sets) else np.vstack([s.std_mm for s in sets])
    rot = None if any(s.rot is None for s in sets) else np.concatenate([s.rot for s in sets])
    return PoseSet(np.vstack([s.q for s in sets]), np.vstack([s.xyz_mm for s in sets]),
                   np.concatenate(groups), "+".join(s.source for s in sets), goal, std, rot)


def _rows(path: Path, delimiter: str) -> tuple[list[str], list[list[str]]]:
    """Header and rows of a delimited text file."""
    try:
        # the ipa hand-eye files end every line with a NUL byte: not part of any value
        text = path.read_text().replace("\x00", "")
        rows = [r for r in csv.reader(io.StringIO(text, newline=""), delimiter=delimiter)
                if any(c.strip() for c in r)]
    except (OSError, UnicodeDecodeError) as exc:
        raise DataError(f"{path}: cannot read ({exc})") from exc
    if not rows:
        raise DataError(f"{path}: empty file")
    return [c.strip() for c in rows[0]], rows[1:]


def _columns(path, header, rows, names, decimal_comma=False) -> np.ndarray:
    """The named columns as floats (N, len(names)); missing columns and NaN are errors."""
    missing = [n for n in names if n not in header]
    if missing:
        raise DataError(f"{path}: missing column(s) {', '.join(missing)}")
    idx = [header.index(n) for n in names]
    out = _fast_columns(rows, idx, decimal_comma)
    if out is not None:
        return out
    try:
        out = np.array([[float(r[i].replace(",", ".") if decimal_comma else r[i]) for i in idx]
                        for r in rows])
    except (ValueError, IndexError) as exc:
        raise DataError(f"{path}: non-numeric or short row ({exc})") from exc
    if out.size == 0:
        raise DataError(f"{path}: no data rows")
    if not np.all(np.isfinite(out)):
        raise DataError(f"{path}: NaN or infinite values in {', '.join(names)}")
    return out


def _fast_columns(rows, idx, decimal_comma) -> np.ndarray | None:
    """The columns idx as floats by numpy's parser when every row is well formed and finite
    (a large file's common case), else None: the checked per-value path names the problem."""
    try:
        text = "\n".join(";".join(r[i] for i in idx) for r in rows)
        if decimal_comma:
            text = text.replace(",", ".")
        out = np.loadtxt(io.StringIO(text), delimiter=";", ndmin=2, dtype=float)
    except (ValueError, IndexError):
        return None
    if out.shape != (len(rows), len(idx)) or not np.all(np.isfinite(out)):
        return None
    return out


def grid_groups(points_mm: np.ndarray, round_mm: float = GRID_ROUND_MM) -> np.ndarray:
    """Group id per row: rows whose points round to the same grid cell share an id."""
    keys = np.round(np.asarray(points_mm) / round_mm).astype(np.int64)
    _, inverse = np.unique(keys, axis=0, return_inverse=True)
    return inverse.ravel()


def load_ipa(path: str | Path) -> PoseSet:
    """One ipa series file (measurements_*.csv); rows grouped by commanded position."""
    path = Path(path)
    header, rows = _rows(path, ";")
    if "measurement_x" not in header:
        raise DataError(f"{path}: not an ipa measurement file (no measurement_x column)")
    q = _columns(path, header, rows, IPA_JOINTS, decimal_comma=True)
    xyz = _columns(path, header, rows, ("measurement_x", "measurement_y", "measurement_z"), True)
    goal = _columns(path, header, rows, ("Goal x", "Goal y", "Goal z"), True) * 1e3
    std = None
    if "measurement_std_x" in header:
        std = _columns(path, header, rows, ("measurement_std_x", "measurement_std_y",
                                            "measurement_std_z"), True)
    rot = None
    if "measurement_rx" in header:
        from scipy.spatial.transform import Rotation

        angles = _columns(path, header, rows, ("measurement_rx", "measurement_ry",
                                               "measurement_rz"), True)
        rot = Rotation.from_euler(IPA_EULER, angles, degrees=True).as_matrix()
    return PoseSet(q, xyz, grid_groups(goal), str(path), goal, std, rot)


@dataclass(frozen=True)
class HandEyeSet:
    """The ipa hand-eye registration measurements (calibration_handeye.csv): per pose the
    flange frame the controller reports in the robot base frame and the probe frame the
    tracker measures, both 4x4 with translations in mm."""

    flange_mm: np.ndarray
    probe_mm: np.ndarray
    source: str = ""


def load_ipa_handeye(path: str | Path) -> HandEyeSet:
    """One ipa calibration_handeye.csv: flange pose (m, quaternion x y z w) and the measured
    probe pose (mm, intrinsic 'XYZ' Euler angles in degrees), as the data set's own reader
    (dataset.py: get_R_F_trafo, get_LT_TM_trafo) builds them."""
    path = Path(path)
    header, rows = _rows(path, ";")
    if "flange_qw" not in header:
        raise DataError(f"{path}: not an ipa hand-eye file (no flange_qw column)")
    flange = _columns(path, header, rows, ("flange_x", "flange_y", "flange_z", "flange_qx",
                                           "flange_qy", "flange_qz", "flange_qw"), True)
    probe = _columns(path, header, rows, ("measurement_x", "measurement_y", "measurement_z",
                                          "measurement_rx", "measurement_ry", "measurement_rz"),
                     True)
    from scipy.spatial.transform import Rotation

    n = len(rows)
    f, p = np.tile(np.eye(4), (n, 1, 1)), np.tile(np.eye(4), (n, 1, 1))
    f[:, :3, :3] = Rotation.from_quat(flange[:, 3:]).as_matrix()
    f[:, :3, 3] = flange[:, :3] * 1e3
    p[:, :3, :3] = Rotation.from_euler(IPA_EULER, probe[:, 3:], degrees=True).as_matrix()
    p[:, :3, 3] = probe[:, :3]
    return HandEyeSet(f, p, str(path))


def load_csv(path: str | Path, n_joints: int) -> PoseSet:
    """A ``q1..qn,x,y,z`` CSV (rad or mm for prismatic joints; points in mm), read by the
    shared CSV reader (FILE:LINE messages, every value finite)."""
    names = [f"q{i}" for i in range(1, n_joints + 1)] + ["x", "y", "z"]
    table = read_columns(path, names)
    q = np.column_stack([table[n] for n in names[:n_joints]])
    xyz = np.column_stack([table[n] for n in names[n_joints:]])
    return PoseSet(q, xyz, grid_groups(np.hstack([q * 1e3, xyz])), str(path))


def check_units(poses: PoseSet, nominal_xyz_mm: np.ndarray, revolute: np.ndarray) -> None:
    """Refuse degrees for radians and metres for millimetres: the measured spread must be
    comparable to the spread the nominal model gives for the same joints."""
    rev = poses.q[:, revolute]
    if rev.size and np.abs(rev).max() > 2.05 * np.pi:
        raise DataError(f"{poses.source}: joint angles up to {np.abs(rev).max():.0f}: degrees? "
                        "expected rad")
    spread_meas = float(np.linalg.norm(poses.xyz_mm.std(axis=0)))
    spread_nom = float(np.linalg.norm(nominal_xyz_mm.std(axis=0)))
    if len(poses) < 2 or spread_nom < 1e-9:
        return
    ratio = spread_meas / spread_nom
    if ratio < 0.05:
        raise DataError(f"{poses.source}: measured points spread {spread_meas:.4g} where the "
                        f"nominal model spreads {spread_nom:.4g} mm: metres? expected mm")
    if ratio > 20:
        raise DataError(f"{poses.source}: measured points spread {spread_meas:.4g} where the "
                        f"nominal model spreads {spread_nom:.4g} mm: micrometres? expected mm")


def split(poses: PoseSet, spec: str, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Train and test row indices for 'random:F', 'grouped:F' or 'chrono:F' (F = train share)."""
    kind, _, frac_text = spec.partition(":")
    try:
        frac = float(frac_text)
    except ValueError:
        raise DataError(f"bad split {spec!r}: use random:F, grouped:F or chrono:F") from None
    if not 0.0 < frac < 1.0:
        raise DataError(f"bad split {spec!r}: the train fraction F must be in (0, 1)")
    n = len(poses)
    rng = np.random.default_rng(seed)
    if kind == "random":
        perm = rng.permutation(n)
        k = int(round(frac * n))
        return np.sort(perm[:k]), np.sort(perm[k:])
    if kind == "grouped":
        ids = np.unique(poses.groups)
        perm = rng.permutation(ids)
        train_ids = perm[: int(round(frac * len(ids)))]
        mask = np.isin(poses.groups, train_ids)
        return np.flatnonzero(mask), np.flatnonzero(~mask)
    if kind == "chrono":
        k = int(round(frac * n))
        return np.arange(k), np.arange(k, n)
    raise DataError(f"bad split {spec!r}: use random:F, grouped:F or chrono:F")


def leak_fraction(poses: PoseSet, train: np.ndarray, test: np.ndarray) -> float:
    """Share of test rows whose pose group also appears in the training rows."""
    if len(test) == 0:
        return 0.0
    return float(np.isin(poses.groups[test], poses.groups[train]).mean())
