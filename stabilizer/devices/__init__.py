"""Device drivers: Dynamixel servos through dynamixel-sdk (the only module that imports the
SDK), a live camera through OpenCV, and a camera served over a Unix socket."""

from clikit.lazy import lazy_exports

_MODULES = {
    "stabilizer.devices.dynamixel_bus": ("BusFault", "DynamixelActuators", "PortError",
                                         "ServoSpec", "default_servos", "encode_goal"),
    "stabilizer.devices.camera_live": ("CameraError", "CameraFrames"),
    "stabilizer.devices.camera_socket": ("StreamCamera", "StreamError"),
}
"""module -> the public names it is the home of."""
_HOMES = {name: module for module, names in _MODULES.items() for name in names}
__all__ = sorted(_HOMES)
__getattr__, __dir__ = lazy_exports(__name__, _HOMES)
