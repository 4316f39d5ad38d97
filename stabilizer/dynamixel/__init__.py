"""Dynamixel facts as pure data (no SDK): the Protocol 2.0 control table, units, error bits
and the joint <-> tick map. The simulator, the bus emulator and the hardware driver share
them."""

# Pure data that depends on nothing but `stabilizer` (tests/test_layers.py) and is cheap to
# import: its names are imported here, not lazily.
from stabilizer.dynamixel.control_table import (
    CONTROL_TABLE,
    DEFAULT_BAUD,
    HARDWARE_ERRORS,
    MODEL_NUMBERS,
    JointMap,
    decode_hardware_error,
    profile_velocity_units,
)

__all__ = ["CONTROL_TABLE", "DEFAULT_BAUD", "HARDWARE_ERRORS", "MODEL_NUMBERS", "JointMap",
           "decode_hardware_error", "profile_velocity_units"]
