"""The arm: the paper's planar kinematics (eq. 1, the rack-and-pinion extension, limits), the
arm model with its build parameters, the joints' servo tick maps, calibration pose sweeps and
the calibration of the build from a recorded pose sweep. Importing the package imports none
of its modules (clikit.lazy)."""

from clikit.lazy import lazy_exports

_HOMES = {
    **dict.fromkeys(("ik_planar", "fk_planar", "reach_to_motor", "motor_to_reach",
                     "start_end_effector", "goal_for", "clamp_goal", "wrap_angle",
                     "EXTENSION_RANGE_M", "EE_OFFSET_M", "PINION_RADIUS_M"),
                    "stabilizer.arm.kinematics"),
    **dict.fromkeys(("ArmModel", "NOMINAL_ARM", "NOMINAL_PARAMS", "PARAM_NAMES"),
                    "stabilizer.arm.model"),
    **dict.fromkeys(("PAN_MAP", "EXT_MAP"), "stabilizer.arm.joint_maps"),
    **dict.fromkeys(("SweepDriver", "sweep_poses"), "stabilizer.arm.pose_sweep"),
    **dict.fromkeys(("ArmCalibration", "calibrate_arm", "load_arm_calibration", "arm_model"),
                    "stabilizer.arm.calibration"),
}
__all__ = sorted(_HOMES)
__getattr__, __dir__ = lazy_exports(__name__, _HOMES)
