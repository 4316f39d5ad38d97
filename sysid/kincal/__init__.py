"""Robot kinematic calibration (docs/kincal.md, docs/reference.md §9): DH chains with an
analytic error Jacobian, the generic fit (Levenberg-Marquardt with identifiability and
covariance) and Monte Carlo propagation every robot's calibration uses (the wearable arm's
too), MDH calibration with error propagation, configuration-to-error forests and feedforward
compensation. Importing the package imports none of its modules (clikit.lazy)."""

from clikit.lazy import lazy_exports

_HOMES = {
    # chains and tables
    "Chain": "sysid.kincal.chain", "fk": "sysid.kincal.chain",
    "fk_frames": "sysid.kincal.chain", "jacobians": "sysid.kincal.chain",
    "Link": "sysid.kincal.dh", "RobotTable": "sysid.kincal.dh",
    "build_chain": "sysid.kincal.dh",
    "FastChain": "sysid.kincal.compiled_chain", "compile_chain": "sysid.kincal.compiled_chain",
    "ROBOTS": "sysid.kincal.robots", "load_robot": "sysid.kincal.robots",
    "WEARABLE_TABLE1": "sysid.kincal.robots",
    # the generic fit and propagation
    "Problem": "sysid.kincal.fit", "FitReport": "sysid.kincal.fit",
    "CalibrationFailed": "sysid.kincal.fit", "identify": "sysid.kincal.fit",
    "solve": "sysid.kincal.fit", "covariance": "sysid.kincal.fit", "fit": "sysid.kincal.fit",
    "monte_carlo": "sysid.kincal.uncertainty", "linearised": "sysid.kincal.uncertainty",
    "summarise": "sysid.kincal.uncertainty",
    # chain calibration, its data, propagation, residual models, compensation, file
    "Calibration": "sysid.kincal.chain_fit", "FitOptions": "sysid.kincal.chain_fit",
    "calibrate": "sysid.kincal.chain_fit",
    "PoseSet": "sysid.kincal.data", "DataError": "sysid.kincal.data",
    "load_ipa": "sysid.kincal.data", "load_csv": "sysid.kincal.data",
    "robot_frame": "sysid.kincal.propagate", "sensitivity": "sysid.kincal.propagate",
    "coverage": "sysid.kincal.propagate",
    "fit_forest": "sysid.kincal.residual_models",
    "compensate": "sysid.kincal.compensate",
    "CalFile": "sysid.kincal.model_file",
}
__all__ = sorted(_HOMES)
__getattr__, __dir__ = lazy_exports(__name__, _HOMES)
