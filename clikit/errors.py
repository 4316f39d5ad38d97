"""Exit codes and the two error types every command raises for its user's mistakes."""

from __future__ import annotations

from pathlib import Path

EXIT_OK = 0
EXIT_INTERNAL = 1
"""A bug: an exception the command did not expect (one line, never a traceback). Python's own
code for an uncaught exception, so that 3 keeps meaning "the computation failed its checks"."""
EXIT_BAD_INPUT = 2
"""Bad input or usage: an option value, a file, an output path (also click's usage errors)."""
EXIT_FAILED_CHECK = 3
"""The computation ran but its result failed its own checks (or the hardware faulted)."""
EXIT_INTERRUPTED = 130
"""Ctrl-C (SIGINT) or SIGTERM: 128 + SIGINT, the shell's convention, for both signals."""

EXIT_CODES_HELP = ("Exit codes: 0 ok, 2 bad input or usage, 3 the computation failed its own "
                   "checks, 130 interrupted (Ctrl-C or SIGTERM), 1 internal error.")
"""The first paragraph of the epilog every command's --help shows (`epilog`)."""

COMMANDS = {
    "sysid": "identify a servo model from a step response",
    "predict": "fit and validate predictors of the wearer's motion",
    "sim": "simulated step tests, recorded sessions and the bus emulator",
    "stabilize": "run the stabilizing loop: simulator, replay or hardware",
    "stabilize-calibrate": "calibrate the camera against the plane",
    "stabilize-export": "export a session as MCAP, or import one",
    "errmodel": "learned tracking-error models",
    "kincal": "kinematic calibration of the arm",
    "stabilize-sweep": "grids of stabilize runs on Dask, resumable",
}
"""The console scripts (pyproject.toml [project.scripts]), as --help names them."""


def epilog(prog: str) -> str:
    """--help epilog: the exit codes and the other console scripts by name."""
    others = "\n".join(f"  {name} ({what})" for name, what in COMMANDS.items()
                        if name != prog.split()[0])
    return f"{EXIT_CODES_HELP}\n\n\b\nOther commands:\n{others}"  # \b: click keeps the lines


class BadInput(ValueError):
    """The user's input is unusable (exit 2); the message is the one line printed."""


class InputFileError(BadInput):
    """An input file is unusable; the message reads ``FILE:LINE: reason`` (or ``FILE: reason``)."""

    def __init__(self, path: str | Path, reason: str, line: int | None = None) -> None:
        self.path = str(path)
        self.line = line
        self.reason = reason
        where = self.path if line is None else f"{self.path}:{line}"
        super().__init__(f"{where}: {reason}")


class FailedCheck(Exception):
    """The computation ran but its result failed its own checks (exit 3)."""
