"""The control core: the loop over the interfaces (`stabilizer.interfaces`), its Table-4
metrics, fault injection, the choice of the base predictor, and the lag-aware goal shapers
(`--preview`, `--mpc`)."""

from clikit.lazy import lazy_exports

__all__, __getattr__, __dir__ = lazy_exports(__name__, {
    "stabilizer.control.loop": ("Feedforward", "GoalShaper", "Horizon", "LOG_COLUMNS",
                                "LoopConfig", "LoopLog", "run_loop"),
    "stabilizer.control.metrics": ("extension_saturated", "gap_closed_pct", "reach_floor",
                                   "reduction_pct", "table4"),
    "stabilizer.control.faults": ("DroppingTracker",),
    "stabilizer.control.predictor_choice": ("build_predictor", "LOOP_PREDICTORS",
                                            "OraclePredictor", "prediction_entry",
                                            "PredictionOptions", "PredictorChoiceError"),
    "stabilizer.control.preview": ("ClosedLoopModel", "EXT_MODEL", "inverse_goal",
                                   "LagAwareShaper", "PAN_MODEL", "servo_model", "table2_model"),
    "stabilizer.control.mpc": ("JointMPC", "MPCShaper"),
})
