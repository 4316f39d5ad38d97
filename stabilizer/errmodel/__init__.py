"""Learned error compensation: window models of the end-effector error, fed forward in the
loop, and the reader of the NIST UR5 logs the method was first shown on."""
