"""The arm: the paper's planar kinematics (eq. 1, the rack-and-pinion extension, limits), the
arm model with its build parameters, the joints' servo tick maps, calibration pose sweeps and
the calibration of the build from a recorded pose sweep. Importing the package imports none
of its modules (clikit.lazy)."""

from clikit.lazy import lazy_exports

__all__, __getattr__, __dir__ = lazy_exports(__name__, {
    "stabilizer.arm.kinematics": ("clamp_goal", "EE_OFFSET_M", "EXTENSION_RANGE_M", "fk_planar",
                                  "goal_for", "ik_planar", "motor_to_reach", "PINION_RADIUS_M",
                                  "reach_to_motor", "start_end_effector", "wrap_angle"),
    "stabilizer.arm.model": ("ArmModel", "NOMINAL_ARM", "NOMINAL_PARAMS", "PARAM_NAMES"),
    "stabilizer.arm.joint_maps": ("EXT_MAP", "PAN_MAP"),
    "stabilizer.arm.pose_sweep": ("sweep_poses", "SweepDriver"),
    "stabilizer.arm.calibration": ("arm_model", "ArmCalibration", "calibrate_arm",
                                   "load_arm_calibration"),
})
