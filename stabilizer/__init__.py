"""Closed-loop stabilizer: tracker, kinematics, loop, actuators, sessions, metrics."""
