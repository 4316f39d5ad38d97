"""AprilTag tracker: grey image -> base and end-effector positions in plane metres.

Built on pupil-apriltags 1.0.4 with the workarounds of docs/reference.md §7:
- `decode_sharpening` is truncated to an int by the binding: it is set on the C struct;
- only one family per detector (a space-separated list silently registers one): refused;
- `estimate_tag_pose` leaks memory and flips poses: never used; the pose comes from
  `cv2.solvePnP(..., SOLVEPNP_IPPE_SQUARE)` or, preferred overhead, a plane homography;
- library corners sit 0.5 px off OpenCV's pixel convention: shifted on the way out;
- a Detector is not thread-safe: one per thread (threading.local);
- `Detector.__del__` frees the tag families before the detector, whose destroy then walks
  the freed families (use after free: an intermittent segfault when trackers come and go
  in one process): `SafeDetector` frees them in the right order.

Pixel coordinates leaving this module use OpenCV's convention (centre of the top-left
pixel at (0, 0)); `PlaneCalibration` objects take pixels in that convention.

OpenCV and pupil-apriltags are imported where they are used (`SafeDetector` is built on
first use), so importing this module is cheap.
"""

from __future__ import annotations

import functools
import threading
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

import numpy as np

from stabilizer.interfaces import Frame, Observation
from stabilizer.vision.homography import apply_homography

if TYPE_CHECKING:
    import pupil_apriltags

LIBRARY_TO_OPENCV_PX = -0.5
"""pupil-apriltags corners minus 0.5 px = OpenCV pixel convention (docs/reference.md §7)."""

FAMILY_SIZES = {
    "tag16h5": 30, "tag25h9": 35, "tag36h11": 587, "tagCircle21h7": 38,
    "tagCircle49h12": 65535, "tagStandard41h12": 2115, "tagStandard52h13": 48714,
    "tagCustom48h12": 42211,
}
"""Number of valid ids in each family the library ships (its `ncodes`)."""


class TrackerConfigError(ValueError):
    """The tracker was configured with a family or tag ids that cannot be detected."""


@dataclass(frozen=True)
class TagDetection:
    """One detected tag: id, corners (4, 2) in OpenCV pixels, centre, decode quality."""

    tag_id: int
    corners_px: np.ndarray
    centre_px: np.ndarray
    hamming: int
    decision_margin: float


def check_tag_ids(family: str, *tag_ids: int) -> None:
    """Refuse an unknown family, ids outside it, or the same id used for two tags."""
    if family not in FAMILY_SIZES:
        raise TrackerConfigError(
            f"unknown tag family {family!r} (one of: {', '.join(sorted(FAMILY_SIZES))})")
    for tag_id in tag_ids:
        if not (isinstance(tag_id, (int, np.integer)) and 0 <= tag_id < FAMILY_SIZES[family]):
            raise TrackerConfigError(
                f"unknown tag id {tag_id!r}: family {family} has ids 0..{FAMILY_SIZES[family] - 1}")
    if len(set(tag_ids)) != len(tag_ids):
        raise TrackerConfigError(f"base and end-effector tag ids must differ, got {tag_ids}")


@functools.cache
def _safe_detector_class() -> type:
    """SafeDetector, built on first use (importing pupil-apriltags is slow)."""
    import pupil_apriltags

    class SafeDetector(pupil_apriltags.Detector):
        """pupil-apriltags Detector whose destructor frees the detector before its families
        (apriltag_detector_destroy clears the families it holds, so they must still exist)."""

        def __del__(self):
            if self.tag_detector_ptr is None:
                return
            self.libc.apriltag_detector_destroy.restype = None
            self.libc.apriltag_detector_destroy(self.tag_detector_ptr)
            self.tag_detector_ptr = None
            for family, tf in self.tag_families.items():
                destroy = getattr(self.libc, f"{family}_destroy")
                destroy.restype = None
                destroy(tf)
            self.tag_families = {}

    SafeDetector.__module__, SafeDetector.__qualname__ = __name__, "SafeDetector"
    return SafeDetector


def __getattr__(name: str):
    # PEP 562: `from stabilizer.vision.tracker import SafeDetector` builds the class then.
    if name == "SafeDetector":
        return _safe_detector_class()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


@dataclass(frozen=True)
class DetectorSettings:
    """How the tracker's detector searches a frame and which decodes it accepts.

    The defaults search quads on a half-size image blurred by sigma 0.8 px and refine the
    edges on the full image: on noisy frames this is both faster and more accurate than the
    full-size unblurred search, which pixel noise makes slow."""

    quad_decimate: float = 2.0
    """Image downscale factor of the quad search (1: full size)."""
    quad_sigma_px: float = 0.8
    """Gaussian blur (px) before the quad search (0: none)."""
    refine_edges: bool = True
    """Snap quad edges to the full-resolution image gradients."""
    decode_sharpening: float = 0.25
    """Sharpening of the decoded bit image (set on the C struct: the binding truncates it)."""
    max_hamming_bits: int = 1
    """A tag decoded with more corrected bits than this counts as not seen."""


FULL_RESOLUTION = DetectorSettings(quad_decimate=1.0, quad_sigma_px=0.0)
"""The quad search on the full, unblurred image: slower, for single frames (the plane fit of
`stabilize-calibrate`) and conformance checks."""


def make_detector(family: str = "tag36h11", settings: DetectorSettings = FULL_RESOLUTION,
                  nthreads: int = 1) -> pupil_apriltags.Detector:
    """A pupil-apriltags Detector (a SafeDetector) for one family searching as `settings` say,
    with decode_sharpening really applied."""
    if len(family.split()) != 1:
        raise TrackerConfigError(
            f"one family per detector (pupil-apriltags registers only one of {family!r})")
    check_tag_ids(family)
    detector = _safe_detector_class()(
        families=family, nthreads=nthreads, quad_decimate=settings.quad_decimate,
        quad_sigma=settings.quad_sigma_px, refine_edges=int(settings.refine_edges),
        decode_sharpening=0.0)
    # The binding casts decode_sharpening to int before passing it on; write the C field.
    detector.tag_detector_ptr.contents.decode_sharpening = float(settings.decode_sharpening)
    return detector


def detect_tags(detector: pupil_apriltags.Detector, image: np.ndarray) -> list[TagDetection]:
    """All tags in a grey uint8 image, corners and centres shifted to OpenCV's convention."""
    if image.ndim == 3:
        import cv2

        image = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    grey = np.ascontiguousarray(image, dtype=np.uint8)
    return [TagDetection(int(d.tag_id), np.asarray(d.corners, float) + LIBRARY_TO_OPENCV_PX,
                         np.asarray(d.center, float) + LIBRARY_TO_OPENCV_PX,
                         int(d.hamming), float(d.decision_margin))
            for d in detector.detect(grey, estimate_tag_pose=False)]


class PlaneCalibration(Protocol):
    """Maps a detected tag to its position on the table plane (m)."""

    def tag_plane_xy_m(self, detection: TagDetection) -> np.ndarray: ...


@dataclass(frozen=True)
class HomographyPlane:
    """Plane calibration as a homography from OpenCV pixels to plane metres.

    The tag position is the image of the tag centre (the diagonals' intersection, which a
    homography maps to the physical centre exactly)."""

    pixel_to_plane: np.ndarray

    def tag_plane_xy_m(self, detection: TagDetection) -> np.ndarray:
        """Tag centre in plane metres through the homography."""
        return apply_homography(self.pixel_to_plane, detection.centre_px[None])[0]


@dataclass(frozen=True)
class CameraPosePlane:
    """Plane calibration as the camera pose: plane->camera rotation/translation, intrinsics,
    distortion and the tag's black-square size; tag pose by IPPE_SQUARE PnP."""

    camera_matrix: np.ndarray
    dist_coeffs: np.ndarray
    plane_to_camera_r: np.ndarray
    plane_to_camera_t_m: np.ndarray
    tag_size_m: float

    def tag_plane_xy_m(self, detection: TagDetection) -> np.ndarray:
        """Tag centre in plane metres: solvePnP(IPPE_SQUARE) in the camera, then into the plane."""
        import cv2

        s = self.tag_size_m / 2
        # pupil-apriltags corner order: (-1, +1), (+1, +1), (+1, -1), (-1, -1) in the tag frame
        # with y down in the image; IPPE_SQUARE wants (-s, s), (s, s), (s, -s), (-s, -s).
        obj = np.array([[-s, s, 0], [s, s, 0], [s, -s, 0], [-s, -s, 0]], float)
        ok, _, tvec = cv2.solvePnP(obj, detection.corners_px.astype(float), self.camera_matrix,
                                   self.dist_coeffs, flags=cv2.SOLVEPNP_IPPE_SQUARE)
        if not ok:
            return np.full(2, np.nan)
        p_cam = np.asarray(tvec, float).reshape(3)
        t_plane = np.asarray(self.plane_to_camera_t_m, float).reshape(3)
        # p_cam = R p_plane + t  =>  p_plane = R^T (p_cam - t)
        p_plane = self.plane_to_camera_r.T @ (p_cam - t_plane)
        return p_plane[:2]


class AprilTagTracker:
    """Tracker over the base and end-effector tags of `family`; one pupil-apriltags Detector
    per thread, made with `settings`.

    Tags with other ids are ignored (listed in `Observation.seen_ids`); a tag decoded with
    more than `settings.max_hamming_bits` bit errors counts as not seen."""

    def __init__(self, plane: PlaneCalibration, base_id: int, ee_id: int,
                 family: str = "tag36h11", settings: DetectorSettings = DetectorSettings()):
        check_tag_ids(family, base_id, ee_id)
        self.plane = plane
        self.base_id, self.ee_id = int(base_id), int(ee_id)
        self.family, self.settings = family, settings
        self._local = threading.local()

    def detector(self) -> pupil_apriltags.Detector:
        """This thread's own Detector (created on first use)."""
        if not hasattr(self._local, "detector"):
            self._local.detector = make_detector(self.family, self.settings)
        return self._local.detector

    def detect(self, image: np.ndarray) -> list[TagDetection]:
        """All tags of the family in the image (any id), OpenCV pixel convention."""
        return [d for d in detect_tags(self.detector(), image)
                if d.hamming <= self.settings.max_hamming_bits]

    def observe(self, frame: Frame) -> Observation:
        """Plane positions of the base and end-effector tags in this frame (None if not seen)."""
        if frame.image is None:
            if frame.observation is None:
                return Observation(frame.t_s, None, None)
            return frame.observation
        found = {}
        for d in self.detect(frame.image):
            # Keep the most confident detection if an id appears twice (a reflection, a print).
            if d.tag_id not in found or d.decision_margin > found[d.tag_id].decision_margin:
                found[d.tag_id] = d

        def position(tag_id):
            if tag_id not in found:
                return None
            xy = np.asarray(self.plane.tag_plane_xy_m(found[tag_id]), float)
            return xy if np.all(np.isfinite(xy)) else None

        return Observation(frame.t_s, position(self.base_id), position(self.ee_id),
                           seen_ids=tuple(sorted(found)))
