"""Vision: the AprilTag tracker (image -> base and end-effector in plane metres) and plane
homographies."""
