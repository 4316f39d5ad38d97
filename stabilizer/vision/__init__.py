"""Vision: the AprilTag tracker (image -> base and end-effector in plane metres) and plane
homographies."""

from clikit.lazy import lazy_exports

_MODULES = {
    "stabilizer.vision.tracker": ("AprilTagTracker", "CameraPosePlane", "DetectorSettings",
                                  "HomographyPlane", "PlaneCalibration", "TagDetection",
                                  "TrackerConfigError", "check_tag_ids", "detect_tags",
                                  "make_detector"),
    "stabilizer.vision.homography": ("apply_homography", "plane_to_pixel_homography"),
}
"""module -> the public names it is the home of."""
_HOMES = {name: module for module, names in _MODULES.items() for name in names}
__all__ = sorted(_HOMES)
__getattr__, __dir__ = lazy_exports(__name__, _HOMES)
