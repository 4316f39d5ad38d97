"""What selects and configures a backend (stabilizer.app.backends): the options of
`stabilize` as one frozen record. Its defaults are the command's defaults, so this module
stays cheap to import for `stabilize --help`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from predict.paper import PAPER_RATE_HZ
from stabilizer.dynamixel.control_table import DEFAULT_BAUD

if TYPE_CHECKING:
    from stabilizer.arm.model import ArmModel

FOV_HALF_M = 0.075
"""The camera's field of view fits ~15 cm of arm motion (paper): `scale="fov"` shrinks a
recorded motion so its largest deviation from the start is 7.5 cm (never enlarges it)."""


@dataclass(frozen=True)
class BackendOptions:
    """Everything that selects and configures a backend."""

    kind: str = "sim"
    motion: str = "ar11"
    seed: int = 0
    camera: str = "render"
    duration_s: float = 60.0
    motion_t_s: np.ndarray | None = None
    motion_xy_m: np.ndarray | None = None
    scale: float | str = 1.0
    port: str | None = None
    baud: int = DEFAULT_BAUD
    ids: tuple[int, int] = (1, 2)
    models: tuple[str, str] = ("mx64", "mx28")
    camera_device: str | None = None
    calibration: Path | None = None
    camera_rate_hz: float = PAPER_RATE_HZ
    """The simulated camera's rate (Hz): the paper's 26 Hz, or a replayed session's nominal
    rate; the predictor's training data is sampled at it. A live camera has its own rate."""
    as_built: int | None = None
    """Simulator: the seed of an as-built arm (sim.as_built); None: the drawing's arm."""
    arm_calibration: Path | None = None
    """The arm's calibrated build (stabilize-calibrate --arm) for the loop's kinematics."""

    def arm_kinematics(self) -> ArmModel:
        """The loop's kinematics: the drawing's, or the calibrated build of arm_calibration."""
        from stabilizer.arm.calibration import arm_model

        return arm_model(self.arm_calibration)

    @property
    def true_error(self) -> bool:
        """Score the simulator's true end-effector, not the camera's tag (as-built arm or a
        calibrated build: the tags are not the end-effector)."""
        return self.kind == "sim" and (self.as_built is not None
                                       or self.arm_calibration is not None)
