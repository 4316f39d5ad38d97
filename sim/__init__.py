"""Simulator of the wearable arm's planar task.

- `sim.backend`: `SimConfig`, `make_sim(cfg) -> SimBackend` (camera FrameSource, arm Actuators,
  true base/end-effector, session metadata, truth and bus logs); the delay budget.
- `sim.world`: pymunk world (kinematic forearm base, pan link, extension slide, limits).
- `sim.dynamixel`: `SimDynamixel` (Protocol 2.0 control table, P-only loop, calibrated MX-64 /
  MX-28 models reproducing the paper's Table 2).
- `sim.camera`: overhead pinhole camera and tag36h11 renderer.
- `predict.motion`: the wearer's motion (AR(11) of Table 3, recorded files, sines, series).
- `sim.runs`: step tests and session recording; `sim.cli`: the `sim` command.
"""
