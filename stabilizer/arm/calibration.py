"""Calibration of the wearable arm from a recorded pose sweep: the still poses of a pan /
extension pose sweep (tags from the video, joints from motors.csv), the arm's problem for
kincal's generic fit (`sysid.kincal.lm_fit`: identifiability by a pivoted QR of the scaled
Jacobian, 1 mm ~ 1 mrad, its condition limit, Levenberg-Marquardt, the parameter covariance)
over the planar build parameters of `stabilizer.arm.model` (its forward map and analytic
Jacobian), the Monte Carlo of the end-effector beside its linearisation
(`sysid.kincal.uncertainty`, kincal's draw count and level), an optional residual forest
(`sysid.kincal.residual_models`) and the calibration file `stabilize --arm-calibration` reads.

What is the arm's own here: its parameters and which are fixed (the tag offsets a pose sweep
cannot separate), its plausibility limits and its file format. Why not kincal's chain
calibration: its chains have no joint gain (the pinion radius is a transmission ratio, not a
DH parameter), it fits 3-D tool points while the camera measures 2-D, and its file stores DH
tables; the planar model here is the pan + extension chain of paper Table 1
(`kincal.robots.WEARABLE_PAN_EXT`) with those two additions.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import sysid.kincal.uncertainty as uncertainty
from clikit import BadInput, FailedCheck, InputFileError
from stabilizer.arm.kinematics import PINION_RADIUS_M
from stabilizer.arm.model import (
    NOMINAL_ARM,
    NOMINAL_PARAMS,
    PARAM_NAMES,
    PARAM_UNITS,
    ArmModel,
    end_effector_jacobian,
    end_effector_m,
    tag_offset_jacobian,
    tag_offset_m,
)
from stabilizer.dynamixel.control_table import RAD_PER_TICK
from stabilizer.interfaces import TrackedSession
from sysid.kincal.lm_fit import (
    COND_LIMIT,
    FitReport,
    Problem,
    fit,
    identifiable_parameters,
)
from sysid.kincal.uncertainty import LEVEL, MC_DRAWS

FORMAT = "arm-calibration/1"
STILL_S = 0.2
"""A frame belongs to a pose when both encoders have moved at most STILL_TICKS and the goals
not at all for this long before its capture; consecutive such frames of one goal are a pose."""
STILL_TICKS = 1.0
MIN_FRAMES_PER_POSE = 2
MAX_FIT_RMS_M = 0.001
"""A pose sweep whose tags miss the fitted model by more than 1 mm RMS is not this arm (or the
session's plane calibration is wrong): the fit fails its check (exit 3)."""
PLAUSIBLE = {"base_tag_x_m": 0.02, "base_tag_y_m": 0.02, "pan_offset_rad": 0.1,
             "ext_zero_m": 0.02, "ee_tag_along_m": 0.02, "ee_tag_lateral_m": 0.02}
"""Largest build deviations `stabilize --arm-calibration` accepts (m, rad); the pinion radius
within PLAUSIBLE_RADIUS_REL of the drawing's. Beyond them a file is not of this arm."""
PLAUSIBLE_RADIUS_REL = 0.1
SCALE = 1e-3
"""The fit's parameter scale (m or rad per fit unit: kincal's 1 mm ~ 1 mrad) and its row unit
(the tag-offset residual in mm)."""


MEASURED_ON_PART = ("ee_tag_along_m", "ee_tag_lateral_m")
"""Held at their drawing values unless freed: the end-effector tag's offset, which a pose
sweep cannot separate from the extension zero (along) or the horn offset (across, through the
0.51-0.63 m lever only); measure it on the part (sim.as_built)."""


class ArmCalibrationError(BadInput):
    """A pose-sweep session or calibration file that cannot be used (one line, exit 2)."""


@dataclass(frozen=True)
class StillPoses:
    """Still poses of a pose sweep: encoder readings (rad), median tag positions (m), frames used,
    and the simulator's truth (pivot, end-effector) where the session has truth.csv."""

    pan_rad: np.ndarray
    ext_motor_rad: np.ndarray
    base_tag_xy_m: np.ndarray
    ee_tag_xy_m: np.ndarray
    frames: np.ndarray
    true_ee_xy_m: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.pan_rad)

    @property
    def offset_m(self) -> np.ndarray:
        """Measured ee_tag - base_tag (N,2)."""
        return self.ee_tag_xy_m - self.base_tag_xy_m


def still_goals(motors: dict[str, np.ndarray], t_s: np.ndarray) -> list[tuple | None]:
    """Per capture time, the (pan, ext) goal being held if both joints stood still for STILL_S
    before it (motors.csv), else None."""
    mt = motors["t"]
    cols = [motors[c] for c in ("goal_pan", "present_pan", "goal_ext", "present_ext")]
    tol = STILL_TICKS * RAD_PER_TICK + 1e-9
    out: list[tuple | None] = []
    for t in t_s:
        i = int(np.searchsorted(mt, t, side="right")) - 1
        j = int(np.searchsorted(mt, t - STILL_S, side="left"))
        if i < 0 or j < 0 or mt[i] - mt[j] < STILL_S - 0.03:
            out.append(None)
            continue
        still = all(np.ptp(c[j:i + 1]) <= tol for c in cols)
        out.append((float(cols[0][i]), float(cols[2][i])) if still else None)
    return out


def require_motors(motors: dict[str, np.ndarray] | None, name: str) -> dict[str, np.ndarray]:
    """The session's motors.csv columns; ArmCalibrationError if the session has none."""
    if motors is None:
        raise ArmCalibrationError(f"{name}: no motors.csv; an arm sweep needs the encoder "
                                  "readings (record it with `sim sweep` or "
                                  "`stabilize --arm-sweep`)")
    return motors


def still_poses(motors: dict[str, np.ndarray] | None, tracked: TrackedSession,
                truth: dict[str, np.ndarray] | None = None, name: str = "session") -> StillPoses:
    """Group the frames captured while both joints stood still into poses: per pose the
    encoders and the median of the tags over its frames (both tags seen)."""
    mt = require_motors(motors, name)["t"]
    cols = [motors[c] for c in ("goal_pan", "present_pan", "goal_ext", "present_ext")]
    seen = np.all(np.isfinite(tracked.base_xy_m), 1) & np.all(np.isfinite(tracked.ee_xy_m), 1)
    goal = still_goals(motors, tracked.t_s)
    groups: list[list[int]] = []
    for k, key in enumerate(goal):
        if key is None or not seen[k]:
            continue
        if groups and goal[groups[-1][-1]] == key:
            groups[-1].append(k)
        else:
            groups.append([k])
    groups = [g for g in groups if len(g) >= MIN_FRAMES_PER_POSE]
    if not groups:
        raise ArmCalibrationError(f"{name}: no still poses with both tags seen (a sweep holds "
                                  f"each pose for at least {STILL_S + 0.1:g} s)")
    # the encoders at each frame's capture (the latest bus sample before it)
    at = np.searchsorted(mt, tracked.t_s, side="right") - 1
    enc = np.c_[cols[1][np.clip(at, 0, None)], cols[3][np.clip(at, 0, None)]]
    med = lambda a: np.array([np.median(a[g], axis=0) for g in groups])  # noqa: E731
    pose = med(enc)
    true_ee = None
    if truth is not None:
        ee = np.c_[np.interp(tracked.t_s, truth["t"], truth["ee_x"]),
                   np.interp(tracked.t_s, truth["t"], truth["ee_y"])]
        true_ee = med(ee)
    return StillPoses(pose[:, 0], pose[:, 1], med(tracked.base_xy_m), med(tracked.ee_xy_m),
                      np.array([len(g) for g in groups]), true_ee)


@dataclass(frozen=True)
class ArmCalibration(FitReport):
    """The fitted build parameters: the fit's report (parameters, covariance,
    identifiability) with the pose count, the fit's RMS and the residual covariance."""

    n_poses: int
    fit_rms_m: float
    residual_cov_m2: np.ndarray
    """Covariance of the per-pose tag-offset residual (2x2, m^2, dof-corrected)."""

    def model(self, source: str = "calibration") -> ArmModel:
        """The calibrated kinematics for the loop."""
        return ArmModel(self.params.copy(), source)


REQUIRED = tuple(n for n in PARAM_NAMES if n not in MEASURED_ON_PART)
"""Every one of these moves the end-effector: a pose sweep that cannot identify one of them (no
pan or no extension motion) gives no calibration."""


def arm_problem(poses: StillPoses) -> Problem:
    """The generic fit's problem of a pose sweep: the tag-offset residual rows in mm, the
    parameters scaled by SCALE (1 mm ~ 1 mrad), the model's analytic Jacobian."""
    pan, ext, meas = poses.pan_rad, poses.ext_motor_rad, poses.offset_m
    scale = np.full(len(PARAM_NAMES), SCALE)

    def residual(p):
        # r = (T(p) - T_meas) / 1 mm,  T = ee_tag - base_tag
        return ((tag_offset_m(p, pan, ext) - meas) / SCALE).ravel()

    def jacobian(p, cols):
        # d r / d z = dT/dp S / 1 mm
        j = tag_offset_jacobian(p, pan, ext).reshape(-1, len(PARAM_NAMES))
        return j[:, cols] * scale[cols] / SCALE

    return Problem(residual, jacobian, NOMINAL_PARAMS, scale, PARAM_NAMES)


def calibrate_arm(poses: StillPoses, fixed: tuple[str, ...] = MEASURED_ON_PART,
                  required: tuple[str, ...] = REQUIRED) -> ArmCalibration:
    """Levenberg-Marquardt over the identifiable build parameters (the rest held at the
    drawing's values).

    BadInput: too few poses; FailedCheck: a required parameter unidentifiable, an
    ill-conditioned pose sweep, no convergence, or tags that do not fit the arm model
    (MAX_FIT_RMS_M)."""
    unknown = [n for n in fixed if n not in PARAM_NAMES]
    if unknown:
        raise ArmCalibrationError(f"no parameter(s) {', '.join(unknown)} in the arm model")
    problem = arm_problem(poses)
    free = np.array([i for i, n in enumerate(PARAM_NAMES) if n not in fixed])
    found = identifiable_parameters(problem.jacobian(NOMINAL_PARAMS, free), free,
                                    len(PARAM_NAMES))
    lost = [PARAM_NAMES[i] for i in found.drop if PARAM_NAMES[i] in required]
    if lost:
        raise FailedCheck(f"the sweep does not identify {', '.join(lost)} (pivoted QR): sweep "
                          "pan and extension over their ranges")
    need = int(np.ceil((len(found.keep) + 3) / 2))
    if len(poses) < need:
        raise ArmCalibrationError(f"{len(poses)} still poses are too few for "
                                  f"{len(found.keep)} identifiable parameters (need at least "
                                  f"{need})")
    found.check_conditioning(COND_LIMIT, "sweep pan and extension wider")
    report = fit(problem, found)
    resid = tag_offset_m(report.params, poses.pan_rad, poses.ext_motor_rad) - poses.offset_m
    rms = float(np.sqrt(np.mean(np.sum(resid ** 2, axis=1))))
    if rms > MAX_FIT_RMS_M:
        raise FailedCheck(f"the tags miss the fitted arm by {rms * 1e3:.2f} mm RMS (> "
                          f"{MAX_FIT_RMS_M * 1e3:g} mm): not a sweep of this arm, or a wrong "
                          "plane calibration")
    # C_res = E^T E / (N - K / 2)
    res_cov = resid.T @ resid / max(len(resid) - len(found.keep) / 2.0, 1.0)
    return ArmCalibration(**vars(report), n_poses=len(poses), fit_rms_m=rms,
                          residual_cov_m2=res_cov)


def ee_errors_m(params: np.ndarray, poses: StillPoses) -> np.ndarray:
    """Per pose, |predicted - true| end-effector (m): the base tag and the encoders through the
    model against the simulator's truth (None-safe: needs poses.true_ee_xy_m)."""
    pred = end_effector_m(params, poses.base_tag_xy_m, poses.pan_rad, poses.ext_motor_rad)
    return np.linalg.norm(pred - poses.true_ee_xy_m, axis=1)


def monte_carlo(cal: ArmCalibration, pan_rad, ext_motor_rad, draws: int = MC_DRAWS,
                seed: int = 0) -> dict:
    """Uncertainty of the end-effector relative to the base tag from the parameter covariance:
    per axis (x, y) the Monte Carlo standard uncertainty u, the expanded U = k u of the
    central LEVEL interval and the linearised u (J Sigma J^T), RMS over the poses (m); and
    u_total with the fit's residual (what a new pose carries: encoder ticks, backlash, lens
    distortion, tracker noise - the per-pose tag-offset scatter)."""
    from scipy.stats import norm

    pan, ext = np.atleast_1d(pan_rad), np.atleast_1d(ext_motor_rad)

    def forward(samples, points):
        # x_dn = E(p_d, q_n) - base tag
        return np.stack([end_effector_m(s, np.zeros(2), pan[points], ext[points])
                         for s in samples])

    _, cov_mc, interval = uncertainty.monte_carlo(forward, cal.params, cal.cov, len(pan),
                                                  draws, seed, LEVEL,
                                                  chunk_rows=draws * len(pan))
    cov_lin = uncertainty.linearised(end_effector_jacobian(cal.params, pan, ext), cal.cov)
    summary = uncertainty.summarise(cov_mc, interval, cov_lin, cal.residual_cov_m2)
    return {"draws": draws, "seed": seed, "level": LEVEL, **summary.as_dict("m"),
            "k_normal": float(norm.ppf(0.5 + LEVEL / 2))}


def residual_forest(poses: StillPoses, cal: ArmCalibration, seed: int) -> dict:
    """kincal's residual forest from the joints to the tag-offset residual (mm), scored by
    leave-one-out-by-halves: fitted on every other pose, scored on the rest (the
    configuration-to-error forest's R^2 / RMSE / MAE), then refitted on all. The loop does not
    apply it: on a pose sweep it
    mixes the camera's lens distortion (not the arm's) with backlash."""
    from sysid.kincal.residual_models import fit_forest, scores

    q = np.c_[poses.pan_rad, poses.ext_motor_rad]
    r = (poses.offset_m - tag_offset_m(cal.params, poses.pan_rad, poses.ext_motor_rad)) * 1e3
    train = np.arange(len(q)) % 2 == 0
    forest = fit_forest(q[train], r[train], seed)
    out = {"kind": "forest", "seed": seed, "q": q.tolist(), "residual_mm": r.tolist(),
           "test": scores(r[~train], forest.predict(q[~train])),
           "residual_rms_mm": float(np.sqrt(np.mean(np.sum(r ** 2, axis=1)))),
           "after_forest_rms_mm": float(np.sqrt(np.mean(np.sum(
               (r[~train] - forest.predict(q[~train])) ** 2, axis=1))))}
    return out


def report(cal: ArmCalibration, poses: StillPoses, session: str, mc: dict | None) -> dict:
    """The --json object of an arm calibration (and the body of the calibration file)."""
    out = {
        "format": FORMAT, "session": session, "n_poses": cal.n_poses,
        "frames_per_pose": float(np.mean(poses.frames)),
        **cal.summary(NOMINAL_PARAMS, PARAM_UNITS),
        "fit_rms_mm": cal.fit_rms_m * 1e3,
        "params": cal.params.tolist(), "cov": cal.cov.tolist(),
        "residual_cov_m2": cal.residual_cov_m2.tolist(),
    }
    for p in out["parameters"]:
        p["fixed"] = p["name"] in cal.unidentifiable
    if mc is not None:
        out["uncertainty"] = mc
    if poses.true_ee_xy_m is not None:
        nominal, calibrated = ee_errors_m(NOMINAL_PARAMS, poses), ee_errors_m(cal.params, poses)
        out["truth"] = {"nominal_mean_mm": float(nominal.mean() * 1e3),
                        "nominal_max_mm": float(nominal.max() * 1e3),
                        "calibrated_mean_mm": float(calibrated.mean() * 1e3),
                        "calibrated_max_mm": float(calibrated.max() * 1e3),
                        "note": "end-effector from the base tag and encoders against the "
                                "simulator's truth.csv, on the sweep's own poses"}
    return out


def arm_model(path: str | Path | None) -> ArmModel:
    """The loop's kinematics: the drawing's (None) or a calibration file's."""
    return NOMINAL_ARM if path is None else load_arm_calibration(path)


def load_arm_calibration(path: str | Path) -> ArmModel:
    """The calibrated kinematics of a file written by `stabilize-calibrate --arm`; a file that
    is not one, or whose build is not this arm's (PLAUSIBLE), is bad input (exit 2)."""
    path = Path(path)
    try:
        d = json.loads(path.read_text())
    except OSError as exc:
        raise InputFileError(path, f"cannot read the arm calibration ({exc.strerror or exc})"
                             ) from None
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputFileError(path, f"not an arm calibration file ({exc})") from None
    if not isinstance(d, dict) or d.get("format") != FORMAT:
        raise InputFileError(path, f"not an arm calibration file (format is not {FORMAT}; "
                                   "write one with stabilize-calibrate --arm SESSION --save)")
    try:
        names = [p["name"] for p in d["parameters"]]
        params = np.array(d["params"], float)
    except (KeyError, TypeError, ValueError) as exc:
        raise InputFileError(path, f"bad arm calibration file ({exc})") from None
    if tuple(names) != PARAM_NAMES or params.shape != NOMINAL_PARAMS.shape:
        raise InputFileError(path, f"parameters {names} are not the arm model's {PARAM_NAMES}")
    if not np.all(np.isfinite(params)):
        raise InputFileError(path, "parameters are not finite")
    for name, limit in PLAUSIBLE.items():
        v = params[PARAM_NAMES.index(name)]
        if abs(v) > limit:
            raise InputFileError(path, f"{name} = {v:.4g} is beyond {limit:g}: not this arm")
    r = params[PARAM_NAMES.index("pinion_radius_m")]
    if abs(r / PINION_RADIUS_M - 1.0) > PLAUSIBLE_RADIUS_REL:
        raise InputFileError(path, f"pinion_radius_m = {r:.4g} is not within "
                                   f"{100 * PLAUSIBLE_RADIUS_REL:.0f} % of the drawing's "
                                   f"{PINION_RADIUS_M:g} m: not this arm")
    return ArmModel(params, str(path))
