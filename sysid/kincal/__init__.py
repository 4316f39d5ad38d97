"""Robot kinematic calibration (docs/kincal.md, docs/reference.md §9): DH chains with an
analytic error Jacobian, the generic fit (Levenberg-Marquardt with identifiability and
covariance) and Monte Carlo propagation every robot's calibration uses (the wearable arm's
too), MDH calibration with error propagation, configuration-to-error forests and feedforward
compensation. Importing the package imports none of its modules (clikit.lazy)."""

from clikit.lazy import lazy_exports

__all__, __getattr__, __dir__ = lazy_exports(__name__, {
    "sysid.kincal.chain": ("Chain", "fk", "fk_frames", "jacobians"),
    "sysid.kincal.dh": ("build_chain", "Link", "RobotTable"),
    "sysid.kincal.compiled_chain": ("compile_chain", "FastChain"),
    "sysid.kincal.robots": ("load_robot", "ROBOTS", "WEARABLE_TABLE1"),
    "sysid.kincal.lm_fit": ("CalibrationFailed", "covariance", "fit", "FitReport",
                            "identifiable_parameters", "Problem", "solve"),
    "sysid.kincal.uncertainty": ("linearised", "monte_carlo", "summarise"),
    "sysid.kincal.chain_fit": ("calibrate", "Calibration", "FitOptions"),
    "sysid.kincal.data": ("DataError", "load_csv", "load_ipa", "PoseSet"),
    "sysid.kincal.propagate": ("coverage", "robot_frame", "sensitivity"),
    "sysid.kincal.residual_models": ("fit_forest",),
    "sysid.kincal.compensation": ("compensate",),
    "sysid.kincal.model_file": ("CalFile",),
})
