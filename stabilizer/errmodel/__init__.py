"""Learned error compensation: window models of the end-effector error, fed forward in the
loop, and the reader of the NIST UR5 logs the windowed method comes from."""

from clikit.lazy import lazy_exports

_MODULES = {
    "stabilizer.errmodel.model": ("ErrorFeedforward", "ErrorModel", "ErrorModelMismatch",
                                  "SessionDataError", "controller_label", "loop_feedforward",
                                  "session_windows", "servo_horizons"),
    "stabilizer.errmodel.nist_log": ("NistFormatError", "NistLog", "read_nist"),
}
"""module -> the public names it is the home of."""
_HOMES = {name: module for module, names in _MODULES.items() for name in names}
__all__ = sorted(_HOMES)
__getattr__, __dir__ = lazy_exports(__name__, _HOMES)
