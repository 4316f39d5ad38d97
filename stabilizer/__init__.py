"""The wearable arm's stabilizer: a library in rooms, and the application that composes them.

This package's own module, `stabilizer.interfaces`, is the top unit: the small interfaces of
the data path (frame source -> tracker -> predictor -> kinematics -> actuators -> log) that
the rooms implement and the loop is written against. The rooms, each with one reason to
change; a room imports only rooms above it here (the exact table: `ALLOWED` in
tests/test_layers.py), and only the application imports `sim`:

    stabilizer.interfaces   the data path's interfaces: Frame, Observation, JointGoal, ...
    stabilizer.dynamixel    Dynamixel facts as pure data: control table, units, error bits
    stabilizer.arm          the paper's planar kinematics (eq. 1), the arm model, joint maps,
                            calibration pose sweeps and the calibration of the build
    stabilizer.vision       the AprilTag tracker (image -> plane metres), plane homographies
    stabilizer.control      the loop, its Table-4 metrics, fault injection, the choice of the
                            predictor, the lag-aware goal shapers (--preview, --mpc)
    stabilizer.session      recorded sessions: session.json, reader, writer, video, CSV
                            tables, tags tracked through a video, MCAP export and import
    stabilizer.devices      the hardware: Dynamixel servos (dynamixel-sdk), live and socket
                            cameras
    stabilizer.errmodel     learned error compensation, fed forward in the loop
    stabilizer.app          the composition root: every command, the experiment, backends
    stabilizer.sweep        grids of `stabilize` runs on Dask

    >>> from stabilizer import JointGoal
    >>> JointGoal(pan_rad=0.1, ext_motor_rad=-0.2)
    JointGoal(pan_rad=0.1, ext_motor_rad=-0.2)
"""

# The top unit depends on nothing (tests/test_layers.py), and its one module is cheap (numpy,
# dataclasses): its names are imported here, not lazily.
from stabilizer.interfaces import (
    Actuators,
    Frame,
    FrameSource,
    JointGoal,
    JointState,
    Observation,
    TrackedSession,
    Tracker,
)

__all__ = ["Actuators", "Frame", "FrameSource", "JointGoal", "JointState", "Observation",
           "TrackedSession", "Tracker"]
