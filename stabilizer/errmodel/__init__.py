"""Learned error compensation: window models of the end-effector error, fed forward in the
loop, and the reader of the NIST UR5 logs the windowed method comes from."""

from clikit.lazy import lazy_exports

__all__, __getattr__, __dir__ = lazy_exports(__name__, {
    "stabilizer.errmodel.model": ("controller_label", "ErrorFeedforward", "ErrorModel",
                                  "ErrorModelMismatch", "loop_feedforward", "servo_horizons",
                                  "session_windows", "SessionDataError"),
    "stabilizer.errmodel.nist_log": ("NistFormatError", "NistLog", "read_nist"),
})
