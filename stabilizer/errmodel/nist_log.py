"""Reader of the NIST UR5 "Degradation Measurement of Robot Arm Position Accuracy" logs (the
data of the windowed Transformer error compensation, docs/reference.md §9) and that method's
features and pose-error labels.

Format: no header; each line a timestamp and 12 bracketed groups of 6 values, e.g.
`0.008, [0.1, ...], [...], ...` (commas or spaces between values). The 73 columns are named
as the data set's header sheet lists the UR controller's vectors, in this order: Timestamp,
then q_target, qd_target, qdd_target, I_target, M_target, q_actual, qd_actual, I_actual,
I_control (per joint 1..6), Tool_vector_actual, TCP_speed_actual, TCP_force (x, y, z, rx,
ry, rz). Joint angles are detected as degrees when any |q| exceeds 2 pi (a UR joint spans
+-2 pi rad) and converted to radians (velocities and accelerations with them).

The Transformer compensation's model input per step is 36 features (per joint: target
position, velocity, acceleration, torque, current and control current); its label is the
6-D pose error X_actual - X_target of the forward kinematics of the actual and target joints.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path

import numpy as np

from sysid.kincal.chain import fk_frames
from sysid.kincal.dh import build_chain
from sysid.kincal.robots import UR5

JOINT_GROUPS = ("q_target", "qd_target", "qdd_target", "I_target", "M_target", "q_actual",
                "qd_actual", "I_actual", "I_control")
CARTESIAN_GROUPS = ("Tool_vector_actual", "TCP_speed_actual", "TCP_force")
CARTESIAN_AXES = ("x", "y", "z", "rx", "ry", "rz")
COLUMNS = ("Timestamp",
           *(f"{g}_{j}" for g in JOINT_GROUPS for j in range(1, 7)),
           *(f"{g}_{a}" for g in CARTESIAN_GROUPS for a in CARTESIAN_AXES))
TRANSFORMER_FEATURE_GROUPS = ("q_target", "qd_target", "qdd_target", "M_target", "I_target",
                       "I_control")
TRANSFORMER_FEATURES = tuple(f"{g}_{j}" for g in TRANSFORMER_FEATURE_GROUPS for j in range(1, 7))
POSE_ERROR = tuple(f"d{a}" for a in CARTESIAN_AXES)
TRANSFORMER_WINDOW_STEPS = 100
"""The Transformer compensation's window: 100 time steps (0.8 s at the logs' 125 Hz)."""
ANGLE_GROUPS = ("q_target", "qd_target", "qdd_target", "q_actual", "qd_actual")


_GROUP = re.compile(r"\[([^\[\]]*)\]")
_SEP = re.compile(r"[,\s]+")


class NistFormatError(ValueError):
    """A NIST log line that is not a timestamp and 12 bracketed groups of 6 numbers."""


@dataclass
class NistLog:
    """One log: the 73 columns by name (angles in rad), the unit found, the source file."""

    columns: dict[str, np.ndarray]
    angle_unit: str
    source: str
    warnings: list[str] = field(default_factory=list)

    def group(self, name: str) -> np.ndarray:
        """(N, 6) array of one 6-vector group."""
        keys = [c for c in COLUMNS if c.startswith(name + "_") and
                c[len(name) + 1:] in (*"123456", *CARTESIAN_AXES)]
        return np.column_stack([self.columns[k] for k in keys])


def parse_line(line: str, lineno: int, path: str) -> list[float]:
    """73 floats of one line; NistFormatError naming file and line number otherwise."""
    head, sep, _ = line.partition("[")
    groups = _GROUP.findall(line)
    rest = _GROUP.sub("", line[len(head):]).replace(",", "").strip()
    where = f"{path}:{lineno}"
    if not sep or len(groups) != 12 or rest:
        raise NistFormatError(f"{where}: expected a timestamp and 12 bracketed groups of 6 "
                              f"values, found {len(groups)} group(s)")
    try:
        t = float(head.strip().rstrip(",").strip())
        vals = [t]
        for i, g in enumerate(groups, start=1):
            v = [float(x) for x in _SEP.split(g.strip()) if x]
            if len(v) != 6:
                raise NistFormatError(f"{where}: group {i} has {len(v)} values, expected 6")
            vals += v
    except ValueError as exc:
        if isinstance(exc, NistFormatError):
            raise
        raise NistFormatError(f"{where}: not a number ({exc})") from None
    return vals


def read_nist(path: Path) -> NistLog:
    """Read one NIST UR5 log; NistFormatError on the first bad line (with its number)."""
    path = Path(path)
    rows = []
    try:
        with open(path) as fh:
            for lineno, line in enumerate(fh, start=1):
                if line.strip():
                    rows.append(parse_line(line, lineno, str(path)))
    except UnicodeDecodeError:
        raise NistFormatError(f"{path}: not a text file") from None
    except OSError as exc:
        raise NistFormatError(f"cannot read {path}: {exc.strerror or exc}") from None
    if len(rows) < 2:
        raise NistFormatError(f"{path}: {len(rows)} data line(s); need at least 2")
    a = np.asarray(rows, float)
    if not np.all(np.diff(a[:, 0]) > 0):
        bad = int(np.argmax(np.diff(a[:, 0]) <= 0)) + 2
        raise NistFormatError(f"{path}: timestamps must increase (data line {bad})")
    cols = dict(zip(COLUMNS, a.T))
    q = np.column_stack([cols[f"{g}_{j}"] for g in ("q_target", "q_actual")
                         for j in range(1, 7)])
    unit = "deg" if np.nanmax(np.abs(q)) > 2 * np.pi else "rad"
    warnings = []
    if unit == "deg":
        for g in ANGLE_GROUPS:
            for j in range(1, 7):
                cols[f"{g}_{j}"] = np.deg2rad(cols[f"{g}_{j}"])
    elif np.nanmax(np.abs(q)) < np.deg2rad(10):
        warnings.append("all joint angles within 10 deg of zero: units assumed radians")
    return NistLog(cols, unit, str(path), warnings)


def format_line(values) -> str:
    """One log line in the NIST layout from 73 values (for fixtures and exports)."""
    v = list(values)
    if len(v) != len(COLUMNS):
        raise ValueError(f"need {len(COLUMNS)} values, got {len(v)}")
    groups = ", ".join("[" + ", ".join(repr(float(x)) for x in v[1 + 6 * i: 7 + 6 * i]) + "]"
                       for i in range(12))
    return f"{float(v[0])!r}, {groups}"


@cache
def _ur5_chain():
    """kincal's UR5 chain (ur_kin.cpp's standard DH) in ur_kin's own base frame (not ROS
    base_link's, which kincal's table turns by pi about z), no tool."""
    return build_chain(UR5, base=False, tool=False).with_base0(np.eye(4))


def ur5_fk(q_rad: np.ndarray) -> np.ndarray:
    """(N, 6) joint angles -> (N, 4, 4) base-to-tool transforms in metres (kincal's UR5
    table, ros-industrial/universal_robot `ur_kin.cpp`)."""
    chain = _ur5_chain()
    T = fk_frames(chain, chain.nominal, np.atleast_2d(np.asarray(q_rad, float)))
    T[:, :3, 3] *= 1e-3
    return T


def pose_error(q_actual_rad: np.ndarray, q_target_rad: np.ndarray) -> np.ndarray:
    """The Transformer compensation's label X_actual - X_target: (N, 6) position (m) and
    rotation-vector (rad) difference R_actual R_target^T of the forward kinematics."""
    from scipy.spatial.transform import Rotation

    Ta, Tt = ur5_fk(q_actual_rad), ur5_fk(q_target_rad)
    dp = Ta[:, :3, 3] - Tt[:, :3, 3]
    dr = Rotation.from_matrix(Ta[:, :3, :3] @ np.transpose(Tt[:, :3, :3], (0, 2, 1))).as_rotvec()
    return np.hstack([dp, dr])


def transformer_dataset(log: NistLog) -> tuple[np.ndarray, np.ndarray]:
    """(N, 36) features and (N, 6) pose-error labels of one log (the Transformer
    compensation's data set)."""
    feats = np.column_stack([log.columns[c] for c in TRANSFORMER_FEATURES])
    return feats, pose_error(log.group("q_actual"), log.group("q_target"))
