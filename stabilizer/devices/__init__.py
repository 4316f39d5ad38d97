"""Device drivers: Dynamixel servos through dynamixel-sdk (the only module that imports the
SDK), a live camera through OpenCV, and a camera served over a Unix socket."""

from clikit.lazy import lazy_exports

__all__, __getattr__, __dir__ = lazy_exports(__name__, {
    "stabilizer.devices.dynamixel_bus": ("BusFault", "default_servos", "DynamixelActuators",
                                         "encode_goal", "PortError", "ServoSpec"),
    "stabilizer.devices.camera_live": ("CameraError", "CameraFrames"),
    "stabilizer.devices.camera_socket": ("StreamCamera", "StreamError"),
})
