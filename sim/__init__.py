"""Simulator of the wearable arm's planar task, and an emulated Dynamixel bus.

The in-process simulator (what `stabilize --backend sim` runs against):
- `sim.backend`: `SimConfig`, `make_sim(cfg) -> SimBackend` (camera FrameSource, arm
  Actuators, true base/end-effector, session metadata, truth and bus logs); the delay budget.
- `sim.world`: `World`, the pymunk bodies (kinematic forearm base, pan link, extension slide,
  limits) and the loads they put on the servos.
- `sim.dynamixel`: `SimDynamixel` (Protocol 2.0 control table over a P-only position loop),
  `MX64` / `MX28` calibrated to the paper's Table 2.
- `sim.camera`: `PinholeCamera` (overhead) and `TagRenderer` (tag36h11 frames).
- `sim.as_built`: `AsBuilt` (drawn by `sim.as_built.as_built(seed)`), a seeded build whose
  geometry is not the drawing's, for the arm calibration.
- `sim.runs`: `run_step`, `record_session`, `record_pose_sweep` (step tests, recorded camera
  sessions, arm-calibration pose sweeps); `sim.cli`: the `sim` command.

The emulated bus (what `stabilize --backend dynamixel` talks to through the real SDK):
- `sim.protocol2`: Protocol 2.0 packets over bytes (CRC, stuffing, instruction layouts).
- `sim.servo_registers`: `ServoOnBus`, a `SimDynamixel` as control-table bytes.
- `sim.bus_server`: `Bus`, the status packets a bus of servos answers an instruction with.
- `sim.emulator`: `make_bus`, `PtyEmulator` (the bus on a pty, with wire timing and
  scheduled faults), `LoopbackPort` (the bus behind the SDK's port API, no wire).
- `sim.emulator_world`: `WorldSession`, the emulated servos in the pymunk world with its
  camera on a socket; `sim.emulator_cli`: `sim emulate`.

The wearer's motion lives in `predict.motion` (the simulator and the predictors share it).
Names import lazily: `import sim` loads none of pymunk, OpenCV or scipy.
"""

from clikit.lazy import lazy_exports

__all__, __getattr__, __dir__ = lazy_exports(__name__, {
    "sim.backend": ("make_sim", "SimBackend", "SimConfig"),
    "sim.world": ("World",),
    "sim.dynamixel": ("MX28", "MX64", "SimDynamixel"),
    "sim.camera": ("PinholeCamera", "TagRenderer"),
    "sim.as_built": ("AsBuilt",),
    "sim.runs": ("record_pose_sweep", "record_session", "run_step", "StepRun"),
    "sim.servo_registers": ("ServoOnBus",),
    "sim.bus_server": ("Bus",),
    "sim.emulator": ("LoopbackPort", "make_bus", "PtyEmulator", "ScheduledFault"),
    "sim.emulator_world": ("WorldSession",),
})
