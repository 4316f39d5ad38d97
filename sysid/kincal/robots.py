"""Nominal robot tables (lengths mm, angles rad) and the small JSON format for any other arm.

JSON: ``{"name": "...", "convention": "std"|"mdh", "tool_mm": [x, y, z], "links": [{"a_mm": 0,
"alpha_deg": 90, "d_mm": 127.3, "theta_deg": 0, "joint": "R"|"P"|"F", "beta": true|false}]}``
(``beta`` optional: automatic for parallel consecutive axes; ``joint`` defaults to R).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

from clikit import BadInput
from sysid.kincal.dh import Link, RobotTable

_PI2 = math.pi / 2

UR10_PROBE_MM = 109.0
"""T-Mac probe 109.0 mm along the flange z axis (ipa data set, Trafo_TM_F_init.txt)."""


@dataclass(frozen=True)
class URLengths:
    """The lengths of a UR CB-series arm in ur_kin.cpp's standard DH layout (mm): d1, a2, a3,
    d4, d5, d6 (the other a and d are zero; the twists are pi/2, 0, 0, pi/2, -pi/2, 0)."""

    d1_mm: float
    a2_mm: float
    a3_mm: float
    d4_mm: float
    d5_mm: float
    d6_mm: float


def _ur(name: str, lengths: URLengths, tool_mm, source: str) -> RobotTable:
    """A UR CB-series table in the ur_kin.cpp standard DH layout."""
    alphas = (_PI2, 0.0, 0.0, _PI2, -_PI2, 0.0)
    a = (0.0, lengths.a2_mm, lengths.a3_mm, 0.0, 0.0, 0.0)
    d = (lengths.d1_mm, 0.0, 0.0, lengths.d4_mm, lengths.d5_mm, lengths.d6_mm)
    return RobotTable(name, "std", tuple(Link(a[i], alphas[i], d[i], 0.0) for i in range(6)),
                      tool_mm, source, base_rz_rad=math.pi)


UR10 = _ur("ur10", URLengths(127.3, -612.0, -572.3, 163.941, 115.7, 92.2),
           (0.0, 0.0, UR10_PROBE_MM),
           "ros-industrial/universal_robot ur_kinematics/src/ur_kin.cpp (UR10_PARAMS), the "
           "table that matches the ipa UR10 (docs/reference.md §9); tool = T-Mac probe; "
           "frame = ROS base_link (ur_kin's base turned by pi about z)")
UR5 = _ur("ur5", URLengths(89.159, -425.0, -392.25, 109.15, 94.65, 82.3), (0.0, 0.0, 0.0),
          "ros-industrial/universal_robot ur_kinematics/src/ur_kin.cpp (UR5_PARAMS)")

KR4_R600 = RobotTable(
    "kr4", "std",
    (Link(0.0, math.pi, -330.0, 0.0),
     Link(0.0, _PI2, 0.0, 0.0),
     Link(290.0, 0.0, 0.0, _PI2),
     Link(20.0, _PI2, -310.0, 0.0),
     Link(0.0, -_PI2, 0.0, 0.0),
     Link(0.0, _PI2, -75.0, 0.0)),
    (0.0, 0.0, 0.0),
    "the configuration-to-error forest study's Table 1 (standard DH of the KUKA KR4 R600; "
    "columns alpha, a, d, theta as printed; theta3 offset 90 deg)")


class Table1Row(NamedTuple):
    """One row of the wearable arm's DH table as the paper prints it (m, deg)."""

    a_m: float
    alpha_deg: float
    d_m: float
    theta_deg: float
    joint: str
    """R revolute, P prismatic (d is the joint variable), F fixed."""


WEARABLE_TABLE1 = (Table1Row(0.0, 90.0, -0.08, 0.0, "R"),     # DoF-1 horizontal panning
                   Table1Row(0.0, 90.0, 0.0, 0.0, "R"),       # DoF-2 vertical pitching
                   Table1Row(0.0, 0.0, 0.0, 180.0, "P"),      # DoF-3 extension, d = d3
                   Table1Row(0.0, 90.0, 0.045, 0.0, "R"),     # DoF-4 wrist rotation
                   Table1Row(0.0, 90.0, 0.0, 0.0, "R"),       # DoF-5 wrist pitching
                   Table1Row(0.135, 0.0, 0.0, 0.0, "F"))      # end-effector
"""The wearable arm's paper, Table 1 (docs/reference.md §1): the one home of its DH table
(`stabilizer.arm.kinematics` takes its planar constants from here)."""

WEARABLE_D3_RANGE_M = (0.33, 0.45)
"""Table 1's range of the prismatic DoF-3's d3: 12 cm of travel."""
WEARABLE_PLANAR_FIXED_DEG = {2: 90.0, 4: 0.0, 5: 90.0}
"""Angles of the joints that do not move in the planar task (arm level, wrist straight,
docs/reference.md §1): DoF-2 and DoF-5 at 90 deg, DoF-4 at 0."""


def _wearable(planar: bool) -> RobotTable:
    """The wearable arm; planar: only pan (rad) and extension d3 (mm) are joints."""
    links = []
    for i, (a, alpha, d, theta, joint) in enumerate(WEARABLE_TABLE1, start=1):
        if planar and i in WEARABLE_PLANAR_FIXED_DEG:
            theta, joint = WEARABLE_PLANAR_FIXED_DEG[i], "F"
        links.append(Link(a * 1e3, math.radians(alpha), d * 1e3, math.radians(theta), joint))
    name = "wearable-pan-ext" if planar else "wearable"
    return RobotTable(name, "std", tuple(links), (0.0, 0.0, 0.0),
                      "paper Table 1 (docs/reference.md §1); prismatic q = d3 in mm")


WEARABLE = _wearable(planar=False)
WEARABLE_PAN_EXT = _wearable(planar=True)

ROBOTS = {t.name: t for t in (UR10, UR5, KR4_R600, WEARABLE, WEARABLE_PAN_EXT)}


class RobotFileError(BadInput):
    """A robot JSON file that cannot be read as a DH table."""


def table_from_dict(spec: dict) -> RobotTable:
    """A RobotTable from the JSON format of this module's docstring."""
    try:
        links = tuple(
            Link(float(row.get("a_mm", 0.0)), math.radians(float(row.get("alpha_deg", 0.0))),
                 float(row.get("d_mm", 0.0)), math.radians(float(row.get("theta_deg", 0.0))),
                 str(row.get("joint", "R")), row.get("beta"))
            for row in spec["links"])
        tool = tuple(float(v) for v in spec.get("tool_mm", (0.0, 0.0, 0.0)))
        table = RobotTable(str(spec.get("name", "custom")), str(spec.get("convention", "std")),
                           links, tool, str(spec.get("source", "")),
                           math.radians(float(spec.get("base_rz_deg", 0.0))))
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise RobotFileError(f"bad robot table: {exc}") from exc
    if len(tool) != 3 or not links or table.convention not in ("std", "mdh"):
        raise RobotFileError("bad robot table: needs links, tool_mm [x, y, z], convention std|mdh")
    if any(link.joint not in ("R", "P", "F") for link in links):
        raise RobotFileError("bad robot table: joint must be R, P or F")
    return table


def table_to_dict(table: RobotTable) -> dict:
    """The JSON form of a RobotTable (inverse of table_from_dict)."""
    return {"name": table.name, "convention": table.convention, "tool_mm": list(table.tool_mm),
            "source": table.source, "base_rz_deg": math.degrees(table.base_rz_rad),
            "links": [{"a_mm": lk.a_mm, "alpha_deg": math.degrees(lk.alpha_rad), "d_mm": lk.d_mm,
                       "theta_deg": math.degrees(lk.theta_rad), "joint": lk.joint,
                       "beta": lk.beta} for lk in table.links]}


def load_robot(name_or_path: str) -> RobotTable:
    """A built-in table by name (ur10, ur5, kr4, wearable, wearable-pan-ext) or a JSON file."""
    if name_or_path in ROBOTS:
        return ROBOTS[name_or_path]
    path = Path(name_or_path)
    if not path.is_file():
        raise RobotFileError(f"unknown robot {name_or_path!r} (built in: {', '.join(ROBOTS)}; "
                             "or a JSON file)")
    try:
        spec = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise RobotFileError(f"{path}: not a JSON robot table ({exc})") from exc
    if not isinstance(spec, dict):
        raise RobotFileError(f"{path}: not a JSON robot table")
    return table_from_dict(spec)
