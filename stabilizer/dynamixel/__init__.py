"""Dynamixel facts as pure data (no SDK): the Protocol 2.0 control table, units, error bits
and the joint <-> tick map. The simulator, the bus emulator and the hardware driver share
them."""
