"""The control core: the loop over the interfaces (`stabilizer.interfaces`), its Table-4
metrics, fault injection, the choice of the base predictor, and the lag-aware goal shapers
(`--preview`, `--mpc`)."""

from clikit.lazy import lazy_exports

_MODULES = {
    "stabilizer.control.loop": ("LOG_COLUMNS", "Feedforward", "GoalShaper", "Horizon",
                                "LoopConfig", "LoopLog", "run_loop"),
    "stabilizer.control.metrics": ("extension_saturated", "gap_closed_pct", "reach_floor",
                                   "reduction_pct", "table4"),
    "stabilizer.control.faults": ("DroppingTracker",),
    "stabilizer.control.predictor_choice": ("LOOP_PREDICTORS", "OraclePredictor",
                                            "PredictionOptions", "PredictorChoiceError",
                                            "build_predictor", "prediction_entry"),
    "stabilizer.control.preview": ("EXT_MODEL", "PAN_MODEL", "ClosedLoopModel", "LagAwareShaper",
                                   "inverse_goal", "servo_model", "table2_model"),
    "stabilizer.control.mpc": ("JointMPC", "MPCShaper"),
}
"""module -> the public names it is the home of."""
_HOMES = {name: module for module, names in _MODULES.items() for name in names}
__all__ = sorted(_HOMES)
__getattr__, __dir__ = lazy_exports(__name__, _HOMES)
