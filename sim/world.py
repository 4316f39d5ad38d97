"""The pymunk world of the planar task: the wearer's forearm as a kinematic base driven by
velocity, the pan link on a pivot (DoF-1), the extension slide on a groove along the link
(DoF-3 through a rack and pinion), joint limits, the end-effector point.

Coupling with the servos: each servo model owns its motor dynamics (calibrated effective
inertia that already includes the link, see sim.dynamixel); pymunk enforces the servo's
joint motion on the links (a SimpleMotor for the pan, the rack as a PinJoint whose length
follows the pinion), the groove and the limits. What the servos feel as load is what the
link inertia in their own models does not cover: the inertial forces from the wearer's
accelerating forearm and the Coriolis/centripetal terms, computed from the bodies' state.
"""

from __future__ import annotations

import math

import pymunk

from stabilizer.arm.kinematics import EE_OFFSET_M, EXTENSION_RANGE_M, PAN_RANGE_RAD

LINK_MASS_KG = 0.25
LINK_LENGTH_M = 0.45
SLIDE_MASS_KG = 0.15
"""Slide, wrist and end-effector, carried at the slide anchor (d3 from the pivot)."""

_SET_VELOCITY = pymunk.Body.velocity.fset
_SET_RATE = pymunk.SimpleMotor.rate.fset
_SET_DISTANCE = pymunk.PinJoint.distance.fset


class World:
    """Bodies and constraints; `step(...)` advances them by one physics step."""

    def __init__(self, base_xy_m, pan_rad: float, d3_m: float):
        self.space = space = pymunk.Space()
        space.gravity = (0.0, 0.0)
        self.base = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        self.base.position = tuple(base_xy_m)
        self.link = pymunk.Body(LINK_MASS_KG, LINK_MASS_KG * LINK_LENGTH_M ** 2 / 12)
        self.link.center_of_gravity = (LINK_LENGTH_M / 2, 0.0)
        self.link.angle = pan_rad                      # angle first: it turns about the CoG
        self.link.position = tuple(base_xy_m)
        self.slide = pymunk.Body(SLIDE_MASS_KG, 1e-4)
        self.slide.angle = pan_rad
        self.slide.position = self.link.local_to_world((d3_m, 0.0))
        pivot = pymunk.PivotJoint(self.base, self.link, (0, 0), (0, 0))
        self.pan_motor = pymunk.SimpleMotor(self.base, self.link, 0.0)
        self.pan_motor.max_force = 50.0
        pan_limit = pymunk.RotaryLimitJoint(self.base, self.link, *PAN_RANGE_RAD)
        groove = pymunk.GrooveJoint(self.link, self.slide, (EXTENSION_RANGE_M[0], 0.0),
                                    (EXTENSION_RANGE_M[1], 0.0), (0, 0))
        self.rack = pymunk.PinJoint(self.link, self.slide, (0, 0), (0, 0))
        self.rack.distance = d3_m
        self.rack.max_force = 200.0
        # stiff rack: residual position error is removed within the step
        self.rack.error_bias = 1e-300
        self.rack.max_bias = math.inf
        lock = pymunk.GearJoint(self.link, self.slide, 0.0, 1.0)
        space.add(self.base, self.link, self.slide, pivot, self.pan_motor, pan_limit, groove,
                  self.rack, lock)
        self._angle = pan_rad
        self._slide_xy = tuple(self.slide.position)

    def step(self, dt_s: float, base_xy_m, base_next_xy_m, base_accel_xy_m_s2,
             pan_rad: float, d3_m: float) -> tuple:
        """Move the base from base_xy_m to base_next_xy_m by velocity over dt_s and make the
        links follow the servos. Returns (pan load N m, rack load N, end-effector x, y (m),
        pan angle (rad), d3 (m)) of the new state; the loads are what the servos feel beyond
        the links' own joint-space inertia (which the servo models carry)."""
        vx = (base_next_xy_m[0] - base_xy_m[0]) / dt_s
        vy = (base_next_xy_m[1] - base_xy_m[1]) / dt_s
        # property setters called directly: pymunk's __setattr__ guard costs ~1 us per write
        _SET_VELOCITY(self.base, (vx, vy))
        # SimpleMotor rate is the negative relative angular speed (docs/reference.md §8)
        # (the rate that lands the link on the servo's angle at the end of the step)
        _SET_RATE(self.pan_motor, -(pan_rad - self._angle) / dt_s)
        _SET_DISTANCE(self.rack, d3_m)
        # the pinion drives the slide: give it the velocity that lands it where the rack puts
        # it, so the pin constraint only removes residual error instead of lagging behind
        tx = base_next_xy_m[0] + d3_m * math.cos(pan_rad)
        ty = base_next_xy_m[1] + d3_m * math.sin(pan_rad)
        px, py = self._slide_xy
        _SET_VELOCITY(self.slide, ((tx - px) / dt_s, (ty - py) / dt_s))
        self.space.step(dt_s)
        a = self._angle = self.link.angle
        w = self.link.angular_velocity
        p = self.slide.position
        v = self.slide.velocity
        self._slide_xy = (p.x, p.y)
        dx, dy = p.x - base_next_xy_m[0], p.y - base_next_xy_m[1]
        d3 = math.sqrt(dx * dx + dy * dy)
        c, s = math.cos(a), math.sin(a)
        # d3' = (p - p_B) . (v - v_B) / d3
        d3_rate = (dx * (v.x - vx) + dy * (v.y - vy)) / d3
        torque, force = self._loads(base_accel_xy_m_s2, c, s, w, d3, d3_rate)
        return torque, force, p.x + EE_OFFSET_M * c, p.y + EE_OFFSET_M * s, a, d3

    @staticmethod
    def _loads(base_accel_xy_m_s2, c: float, s: float, w: float, d3: float,
               d3_rate: float) -> tuple[float, float]:
        """Loads from the moving base, in its accelerating frame: pan torque
        sum_i m_i (r_i x a_B) + 2 m_s d3 d3' w (Coriolis), rack force m_s (a_B . u - d3 w^2).

        pymunk reports constraint impulses as magnitudes (Chipmunk's cpfabs), so the signed
        reactions are computed from the bodies' state instead."""
        ax, ay = base_accel_xy_m_s2
        # sum_i m_i r_i = (m_l L / 2 + m_s d3) u along the link u = (c, s)
        moment_arm = LINK_MASS_KG * LINK_LENGTH_M / 2 + SLIDE_MASS_KG * d3
        # tau = (sum_i m_i r_i) (u x a_B) + 2 m_s d3 d3' w
        torque = moment_arm * (c * ay - s * ax) + 2 * SLIDE_MASS_KG * d3 * d3_rate * w
        # F = m_s (a_B . u - d3 w^2)
        force = SLIDE_MASS_KG * (c * ax + s * ay - d3 * w * w)
        return torque, force

    def end_effector_xy(self) -> tuple[float, float]:
        """End-effector point: EE_OFFSET_M beyond the slide anchor along the link."""
        p = self.slide.position
        a = self.slide.angle
        return p.x + EE_OFFSET_M * math.cos(a), p.y + EE_OFFSET_M * math.sin(a)

    def joints(self) -> tuple[float, float]:
        """World pan angle (rad) and extension d3 (m) as the bodies stand."""
        d = self.slide.position - self.link.position
        return self.link.angle, d.length
