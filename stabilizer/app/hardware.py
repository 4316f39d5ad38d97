"""The hardware backend (`stabilize --backend dynamixel`): Dynamixel servos on a serial bus
(`stabilizer.devices.dynamixel_bus`) and a camera: a live device or a video file through OpenCV
(`stabilizer.devices.camera_live`, plane calibration from `--calibration`), or an emulated arm's
camera stream (`--camera-device stream:SOCK`, calibration included).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass, replace
from pathlib import Path

from stabilizer.devices.camera_live import CameraError, CameraFrames
from stabilizer.devices.camera_socket import PREFIX, StreamCamera, StreamError
from stabilizer.devices.dynamixel_bus import DynamixelActuators, default_servos
from stabilizer.interfaces import Frame, Tracker
from stabilizer.session.meta import SessionError, SessionMeta, read_meta
from stabilizer.vision.tracker import AprilTagTracker, HomographyPlane, TrackerConfigError
from sysid.model_file import same_rate


def start_position(camera: CameraFrames, tracker: Tracker) -> tuple[float, float]:
    """Where the end-effector is before the run (first frame): the position to hold, which
    is also the reference `stabilize --replay --evaluate` measures a recording against."""
    frame = next(iter(CameraFrames(camera.device, pace=False, max_frames=1).frames()), None)
    obs = tracker.observe(frame) if frame is not None else None
    if obs is None or obs.ee_xy_m is None:
        raise HardwareConfigError(f"end-effector tag not seen in the first frame of "
                                  f"{camera.device}; point the camera at the arm")
    return float(obs.ee_xy_m[0]), float(obs.ee_xy_m[1])


def read_calibration(path: Path) -> SessionMeta:
    """A calibration file (`stabilize-calibrate`) or any session.json."""
    return read_meta(path)


class HardwareConfigError(ValueError):
    """The hardware backend cannot be built from the options (one line)."""


@dataclass
class HardwareParts:
    """What stabilizer.app.backends wraps into a Backend; tracker None = the frames carry exact
    observations (an emulated ideal camera)."""

    frames: Callable[[], Iterator[Frame]]
    tracker: Tracker | None
    arm: DynamixelActuators
    frame_period_s: float
    n_frames: int
    metadata: SessionMeta
    ee_target_xy_m: tuple[float, float] | None = None


def dynamixel_parts(options) -> HardwareParts:
    """Camera, tracker and servos for options.kind == 'dynamixel'."""
    error_cls = HardwareConfigError
    target = None  # an emulated arm starts in the nominal start pose, like the simulator
    if not options.port:
        raise error_cls("--backend dynamixel needs --port (e.g. /dev/ttyUSB0 for a U2D2)")
    if not options.camera_device:
        raise error_cls("--backend dynamixel needs --camera-device INDEX|PATH|stream:SOCK")
    try:
        if str(options.camera_device).startswith(PREFIX):
            camera = StreamCamera(options.camera_device)
            meta = camera.meta
            # Tracked like `--backend sim` tracks its rendered frames, for a like-for-like run.
            tracker = (None if camera.camera == "ideal" else
                       AprilTagTracker(HomographyPlane(meta.homography()), meta.base_tag_id,
                                       meta.ee_tag_id, family=meta.tag_family))
        else:
            if options.calibration is None:
                raise error_cls("--camera-device needs --calibration FILE (written by "
                                "stabilize-calibrate, or a session.json)")
            meta = read_calibration(options.calibration)
            camera = CameraFrames(options.camera_device, duration_s=options.duration_s)
            # one timebase: a camera that says its rate must run at the calibration's
            if camera.rate_hz and not same_rate(camera.rate_hz, meta.nominal_rate_hz):
                raise error_cls(f"camera {options.camera_device} runs at {camera.rate_hz:g} "
                                f"Hz, calibration {options.calibration} is for "
                                f"{meta.nominal_rate_hz:g} Hz (stabilize-calibrate --rate)")
            if camera.size_wh != (meta.frame_width, meta.frame_height):
                raise error_cls(f"camera {options.camera_device} gives {camera.size_wh[0]}x"
                                f"{camera.size_wh[1]} frames, calibration is for "
                                f"{meta.frame_width}x{meta.frame_height}")
            # Built exactly as the replay builds its tracker (stabilizer.session.tag_track), so
            # that a recording evaluates to the live run's numbers.
            tracker = AprilTagTracker(HomographyPlane(meta.homography()), meta.base_tag_id,
                                      meta.ee_tag_id, family=meta.tag_family)
            target = start_position(camera, tracker)
    except (CameraError, StreamError, SessionError, TrackerConfigError) as exc:
        raise error_cls(str(exc)) from None
    # BusFault (no servo, wrong model, ...) propagates: the CLI exits 3 with its reason.
    arm = DynamixelActuators(options.port, options.baud,
                             default_servos(tuple(options.ids), tuple(options.models)))
    period = 1.0 / meta.nominal_rate_hz
    return HardwareParts(camera.frames, tracker, arm, period, int(options.duration_s / period),
                         replace(meta, source="camera",
                                 notes=f"recorded live from {options.camera_device}"), target)
