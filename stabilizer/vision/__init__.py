"""Vision: the AprilTag tracker (image -> base and end-effector in plane metres), plane
homographies, and the plane fit from tags laid at known positions (`stabilize-calibrate`)."""

from clikit.lazy import lazy_exports

__all__, __getattr__, __dir__ = lazy_exports(__name__, {
    "stabilizer.vision.tracker": ("AprilTagTracker", "CameraPosePlane", "check_tag_ids",
                                  "detect_tags", "DetectorSettings", "FULL_RESOLUTION",
                                  "HomographyPlane", "make_detector", "PlaneCalibration",
                                  "TagDetection", "TrackerConfigError"),
    "stabilizer.vision.homography": ("apply_homography", "plane_to_pixel_homography"),
    "stabilizer.vision.plane_fit": ("default_camera_matrix", "fit_plane_from_image",
                                    "fit_plane_homography", "PlaneFit", "PlaneFitError"),
})
