"""Simulated Dynamixel MX-64 / MX-28 (Protocol 2.0 control table, P-only position loop).

Why this model: the paper's closed loop (manufacturer PID with only P non-zero) is third
order with no zeros (docs/reference.md §2). A DC-motor drive reproduces exactly that
structure:

    J w' = T - b w - T_load                         (gear-side shaft, effective inertia J)
    tau T' = sat(Kp (r - theta_enc)) - Kemf w - T   (drive: voltage saturated at stall torque,
                                                     back-EMF, command/sensing lag tau)

closed loop  theta/r = (Kp / (tau J)) / (s^3 + (1/tau + b/J) s^2 + (b + Kemf)/(tau J) s
+ Kp/(tau J)). Given the fitted A2, A1, A0 and the viscous friction b, requiring the drive's
torque-speed line to match the datasheet (stall torque, no-load speed
T_stall / (Kemf + b)) fixes J, tau, Kemf and Kp (`calibrate`). The lag tau is the fitted
third pole; docs/reference.md notes that no realistic inductance gives it, so it stands for the
firmware's command and sensing lag.

Where the speed limit acts: like the real firmware, a non-zero profile velocity register
shapes the goal into a constant-velocity reference; it does not clamp the shaft. Table 2 was
measured with profile velocity 0 (unlimited), which `sim step` uses by default; the
stabilizer writes the paper's speed limits (`stabilizer.arm.joint_maps.PROFILE_VELOCITY_LIMITS`)
for closed-loop runs.

Integration: the linear part is discretised exactly (zero-order hold of the saturated drive
command and of the load torque over each physics step), so a 1 ms step adds only the
firmware-like sample-and-hold; the encoder quantises to whole ticks
(`stabilizer.dynamixel.control_table`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from scipy.linalg import expm

from stabilizer.dynamixel.control_table import (
    ADDRESS,
    CONTROL_TABLE,
    ERR_OVERHEATING,
    ERR_OVERLOAD,
    MODEL_NUMBERS,
    RAD_PER_TICK,
    RAD_S_PER_VELOCITY_UNIT,
    TICKS_PER_RAD,
)
from sysid.paper import TABLE2

OVERLOAD_TIME_S = 1.0
"""Saturated drive for this long trips the overload error (torque off), like the firmware."""


class ControlTableError(ValueError):
    """A read or write the servo would reject (unknown address, wrong size, read-only, EEPROM
    locked by torque enable, out-of-range value)."""


@dataclass(frozen=True)
class ServoPhysics:
    """Physical parameters of one servo (SI units, gear side)."""

    name: str
    model_number: int
    stall_torque_Nm: float
    stall_current_A: float
    no_load_speed_rad_s: float
    viscous_Nms: float
    # calibrated (see calibrate)
    inertia_kgm2: float = 0.0
    lag_s: float = 0.0
    emf_Nms: float = 0.0
    kp_Nm_per_rad: float = 0.0
    p_gain_register: int = 850
    # thermal
    thermal_resistance_K_W: float = 20.0
    thermal_time_s: float = 300.0
    ambient_C: float = 25.0
    current_unit_A: float | None = 3.36e-3
    """Present current unit (MX-64); None: the item is present load in 0.1 % of stall torque."""

    @property
    def torque_constant_Nm_A(self) -> float:
        return self.stall_torque_Nm / self.stall_current_A

    @property
    def winding_resistance_ohm(self) -> float:
        return 12.0 / self.stall_current_A

    def closed_loop_den(self) -> np.ndarray:
        """Denominator [1, A2, A1, A0] of the linear closed loop theta/r (no zeros)."""
        j, tau, b = self.inertia_kgm2, self.lag_s, self.viscous_Nms
        return np.array([1.0, 1 / tau + b / j, (b + self.emf_Nms) / (tau * j),
                         self.kp_Nm_per_rad / (tau * j)])


def calibrate(model: ServoPhysics, a2: float, a1: float, a0: float) -> ServoPhysics:
    """Solve J, tau, Kemf, Kp so the closed loop is B0/(s^3+A2 s^2+A1 s+A0), B0 = A0, and the
    drive's no-load speed T_stall/(Kemf+b) equals the datasheet's."""
    # no-load speed w_0 = T_stall / (Kemf + b)  ->  Kemf + b = T_stall / w_0
    damping = model.stall_torque_Nm / model.no_load_speed_rad_s
    # A1 = (b + Kemf) / (tau J)  ->  tau J = (Kemf + b) / A1
    tau_j = damping / a1
    # A2 = 1/tau + b/J  ->  J = tau_j (A2 - b/J)  ->  J^2 - tau_j A2 J + tau_j b = 0, larger root
    disc = (tau_j * a2) ** 2 - 4 * tau_j * model.viscous_Nms
    if disc <= 0 or damping <= model.viscous_Nms:
        raise ValueError(f"{model.name}: no physical drive reproduces A2={a2}, A1={a1}")
    j = 0.5 * (tau_j * a2 + math.sqrt(disc))
    tau = tau_j / j
    # A0 = Kp / (tau J)  ->  Kp = A0 tau J
    return replace(model, inertia_kgm2=j, lag_s=tau, emf_Nms=damping - model.viscous_Nms,
                   kp_Nm_per_rad=a0 * tau_j)


MX64 = calibrate(ServoPhysics("MX-64", MODEL_NUMBERS["mx64"], stall_torque_Nm=6.0,
                              stall_current_A=4.1, no_load_speed_rad_s=63 * 2 * math.pi / 60,
                              viscous_Nms=0.012),
                 *TABLE2["MX-64"])
MX28 = calibrate(ServoPhysics("MX-28", MODEL_NUMBERS["mx28"], stall_torque_Nm=2.5,
                              stall_current_A=1.4, no_load_speed_rad_s=55 * 2 * math.pi / 60,
                              viscous_Nms=0.004, current_unit_A=None),
                 *TABLE2["MX-28"])


def _discretise(model: ServoPhysics, dt_s: float) -> tuple[tuple, tuple]:
    """Exact ZOH discretisation of x=[theta, w, T] with inputs [drive command, load torque]."""
    j, tau = model.inertia_kgm2, model.lag_s
    # x' = A x + B [u, T_load]: theta' = w; J w' = T - b w - T_load; tau T' = u - Kemf w - T
    a = np.array([[0, 1, 0], [0, -model.viscous_Nms / j, 1 / j], [0, -model.emf_Nms / tau,
                                                                   -1 / tau]])
    b = np.array([[0, 0], [0, -1 / j], [1 / tau, 0]])
    # [[A_d, B_d], [0, I]] = expm([[A, B], [0, 0]] dt)  (Van Loan)
    m = np.zeros((5, 5))
    m[:3, :3], m[:3, 3:] = a, b
    e = expm(m * dt_s)
    return tuple(map(tuple, e[:3, :3])), tuple(map(tuple, e[:3, 3:]))


class SimDynamixel:
    """One servo: Protocol 2.0 control table (read/write by address and size) over a
    drive-and-shaft model advanced by `step(dt_s, load_torque_Nm)`.

    Shaft angle theta (rad) maps to ticks as theta / RAD_PER_TICK (extended-position
    semantics, signed 32 bit). hard_stops_rad are the mechanical end stops of the joint.
    """

    def __init__(self, model: ServoPhysics, dxl_id: int = 1, theta0_rad: float = 0.0,
                 hard_stops_rad: tuple[float, float] | None = None):
        self.model = model
        self.hard_stops_rad = hard_stops_rad
        self._step_dt = None
        self.theta = float(theta0_rad)
        self.omega = 0.0
        self.torque = 0.0
        self.reference = self.theta
        self.temperature_C = model.ambient_C
        self._integral = 0.0
        self._last_error = 0.0
        self._saturated_s = 0.0
        start_tick = self.ticks()
        self._regs = {name: 0 for name in CONTROL_TABLE}
        self._regs.update(model_number=model.model_number, id=dxl_id, baud_rate=1,
                          return_delay_time=250, temperature_limit=80,
                          max_position_limit=2**31 - 1, min_position_limit=-(2**31),
                          position_p_gain=model.p_gain_register, goal_position=start_tick)

    # ---- control table
    def read(self, address: int, size: int) -> int:
        """Read an item by its address and byte size (as a sync/bulk read would)."""
        name = self._item(address, size)
        return self._live(name)

    def write(self, address: int, size: int, value: int) -> None:
        """Write an item by address and size; ControlTableError like a status-packet error."""
        name = self._item(address, size)
        _, _, writable, eeprom = CONTROL_TABLE[name]
        if not writable:
            raise ControlTableError(f"{self.model.name}: item {name} ({address}) is read-only")
        if eeprom and self._regs["torque_enable"]:
            raise ControlTableError(f"{self.model.name}: EEPROM item {name} is locked while "
                                    f"torque is enabled")
        value = int(value)
        lo, hi = (0, 2 ** (8 * size) - 1) if size < 4 else (-(2**31), 2**31 - 1)
        if not lo <= value <= hi:
            raise ControlTableError(f"{self.model.name}: value {value} out of range for {name}")
        if name == "torque_enable":
            if value and self._regs["hardware_error_status"]:
                raise ControlTableError(f"{self.model.name}: hardware error "
                                        f"{self._regs['hardware_error_status']:#04x}; reboot first")
            if value and not self._regs["torque_enable"]:
                self.reference = self.theta          # firmware holds the present position
                self._regs["goal_position"] = self.ticks()
                self._integral = 0.0
        if name == "goal_position":
            value = min(max(value, self._regs["min_position_limit"]),
                        self._regs["max_position_limit"])
        self._regs[name] = value

    def __getitem__(self, name: str) -> int:
        addr, size, _, _ = CONTROL_TABLE[name]
        return self.read(addr, size)

    def __setitem__(self, name: str, value: int) -> None:
        addr, size, _, _ = CONTROL_TABLE[name]
        self.write(addr, size, value)

    def reboot(self) -> None:
        """Clear the hardware error and turn torque off (Protocol 2.0 reboot instruction)."""
        self._regs["hardware_error_status"] = 0
        self._regs["torque_enable"] = 0
        self._saturated_s = 0.0

    def _item(self, address: int, size: int) -> str:
        entry = ADDRESS.get(address)
        if entry is None:
            raise ControlTableError(f"{self.model.name}: no control-table item at {address}")
        if entry[1] != size:
            raise ControlTableError(f"{self.model.name}: item {entry[0]} at {address} has "
                                    f"{entry[1]} bytes, not {size}")
        return entry[0]

    def _live(self, name: str) -> int:
        if name == "present_position":
            return self.ticks()
        if name == "present_velocity":
            return int(round(self.omega / RAD_S_PER_VELOCITY_UNIT))
        if name == "present_current":
            if self.model.current_unit_A is None:       # MX-28: load in 0.1 % of stall torque
                value = round(1000 * self.torque / self.model.stall_torque_Nm)
            else:
                value = round(self.torque / self.model.torque_constant_Nm_A
                              / self.model.current_unit_A)
            return int(value) & 0xFFFF                  # signed 16 bit on the wire
        if name == "present_temperature":
            return int(round(self.temperature_C))
        if name == "moving":
            return int(abs(self.omega) > 0.01 or abs(self.reference - self.goal_rad) > 0)
        return self._regs[name]

    # ---- physics
    def ticks(self) -> int:
        """Encoder reading: shaft angle quantised to whole ticks."""
        return math.floor(self.theta * TICKS_PER_RAD + 0.5)

    @property
    def goal_rad(self) -> float:
        return self._regs["goal_position"] * RAD_PER_TICK

    def step(self, dt_s: float, load_torque_Nm: float = 0.0) -> None:
        """Advance the firmware loop and the shaft by dt_s under an external load torque."""
        if dt_s != self._step_dt:
            self._prepare(dt_s)
        regs = self._regs
        goal = regs["goal_position"] * RAD_PER_TICK
        # profile velocity: the reference ramps to the goal, r += clip(goal - r, -v dt, v dt)
        # (the shaft itself is not clamped); 0 = no profile, r = goal
        vmax_step = regs["profile_velocity"] * self._profile_per_step
        if vmax_step > 0:
            d = goal - self.reference
            self.reference += vmax_step if d > vmax_step else (-vmax_step if d < -vmax_step
                                                               else d)
        else:
            self.reference = goal
        th, w, tq = self.theta, self.omega, self.torque
        if regs["torque_enable"]:
            # P-only position loop on the quantised encoder: e = r - q(theta),
            # u = Kp (P / P_cal) e with Kp calibrated at the register value P_cal
            err = self.reference - math.floor(th * TICKS_PER_RAD + 0.5) * RAD_PER_TICK
            cmd = self._gain_per_unit * regs["position_p_gain"] * err
            if regs["position_i_gain"] or regs["position_d_gain"]:
                # firmware scaling: KPI = I / 65536 per ms, KPD = D / 16 (relative to P / 128)
                self._integral += err * dt_s * 1000
                cmd += self._gain_per_unit * 128 * (
                    regs["position_i_gain"] / 65536 * self._integral
                    + regs["position_d_gain"] / 16 * (err - self._last_error))
                self._last_error = err
            # the drive saturates at the stall torque: u = sat(u, T_stall); held for
            # OVERLOAD_TIME_S it trips the overload shutdown
            stall = self._stall
            if cmd > stall or cmd < -stall:
                cmd = stall if cmd > 0 else -stall
                self._saturated_s += dt_s
                if self._saturated_s > OVERLOAD_TIME_S:
                    self.fault(ERR_OVERLOAD)
            else:
                self._saturated_s = 0.0
        else:
            cmd = 0.0                                    # drive off: back-EMF braking only
        a01, a02, a11, a12, a21, a22, b00, b01, b10, b11, b20, b21 = self._coef
        # x_{k+1} = A_d x_k + B_d [u, T_load], x = [theta, w, T] (A_d's theta column is e1)
        th = th + a01 * w + a02 * tq + b00 * cmd + b01 * load_torque_Nm
        self.omega = a11 * w + a12 * tq + b10 * cmd + b11 * load_torque_Nm
        self.torque = a21 * w + a22 * tq + b20 * cmd + b21 * load_torque_Nm
        stops = self.hard_stops_rad
        if stops is not None:
            if th < stops[0]:
                th, self.omega = stops[0], max(self.omega, 0.0)
            elif th > stops[1]:
                th, self.omega = stops[1], min(self.omega, 0.0)
        self.theta = th
        # winding loss i^2 R into a first-order thermal mass, i = T / K_t:
        # T_C += (T_amb + R_th R i^2 - T_C) dt / tau_th
        temp = self.temperature_C
        temp += (self._ambient + self._heat_per_Nm2 * tq * tq - temp) * self._thermal_alpha
        self.temperature_C = temp
        if temp > regs["temperature_limit"]:
            self.fault(ERR_OVERHEATING)

    def _prepare(self, dt_s: float) -> None:
        """Per-step constants: exact discretisation and unit conversions for this dt."""
        m = self.model
        (_, a01, a02), (_, a11, a12), (_, a21, a22) = _discretise(m, dt_s)[0]
        (b00, b01), (b10, b11), (b20, b21) = _discretise(m, dt_s)[1]
        self._coef = (a01, a02, a11, a12, a21, a22, b00, b01, b10, b11, b20, b21)
        self._profile_per_step = RAD_S_PER_VELOCITY_UNIT * dt_s
        self._gain_per_unit = m.kp_Nm_per_rad / m.p_gain_register
        self._stall = m.stall_torque_Nm
        self._ambient = m.ambient_C
        self._heat_per_Nm2 = (m.winding_resistance_ohm * m.thermal_resistance_K_W
                              / m.torque_constant_Nm_A ** 2)
        self._thermal_alpha = dt_s / m.thermal_time_s
        self._step_dt = dt_s

    def fault(self, bit: int) -> None:
        """Set a hardware error bit and shut the torque off, as the firmware's shutdown does."""
        self._regs["hardware_error_status"] |= bit
        self._regs["torque_enable"] = 0
