"""The arm: the paper's planar kinematics (eq. 1, the rack-and-pinion extension, limits), the
arm model with its build parameters, the joints' servo tick maps, calibration pose sweeps and
the calibration of the build from a recorded sweep."""
