"""Device drivers: Dynamixel servos through dynamixel-sdk (the only module that imports the
SDK), a live camera through OpenCV, and a camera served over a Unix socket."""
