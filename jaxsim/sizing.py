"""Drive sizing: the motor torque estimate of seed Appendix A.1, from a configuration.

The seed's chain (App. A.1, nominal MICADO bearing):

    T_F   = T_FG / (I_G I_HD)                 bearing friction at the motor (starting friction T_FG)
    alpha = (omega_HD - omega_0) / t          motor acceleration, omega_HD = omega_G I_G I_HD,
                                              from rest to omega_G = 1 rpm at the bearing in t = 5 s
    T_a   = J_T alpha                         acceleration torque, J_T the inertia at the motor
    T_HD  = T_F + T_a                         (the seed's "HD output torque", referred to the motor)
    T_M   = T_HD / eta_HD                     motor torque, Harmonic Drive efficiency eta_HD = 57 %
    T_TM  = K_S T_M                           required motor torque, safety factor K_S = 2.5

with I_G = Z_G / Z_P (the seed prints "Z_P / Z_G" but its value 27.71 is 471/17) and I_HD the
Harmonic Drive ratio. Seed values: T_F = 0.38, alpha = 92.84 rad/s^2, T_a = 0.06, T_HD = 0.45,
T_M = 0.8, T_TM = 2 N m.

From the configuration: T_FG = [friction] stiction, Z_G, Z_P, I_HD from [transmission],
and J_T = (bearing-side inertia) / (I_G I_HD)^2 + pinions J_P / I_HD^2 (+ J_M + J_HD, the motor
rotor and wave generator, which the motor accelerates too; `include_drive`). The bearing side
is everything that turns with the bearing: [load] inertia (gear wheel + instrument) plus the
[cold_structure] inertia where the configuration has one.

The seed's J_T = 7e-4 kg m^2 is larger than the sum of its own printed terms
(J_C + J_G + 3 J_P = 2.5e-4 + 3.8e-5 + 4.8e-7 = 2.9e-4 kg m^2); `inertia` overrides J_T to
follow its arithmetic exactly.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from .config import Config

RPM = 2 * math.pi / 60  # rad/s per rpm


class MotorTorqueEstimate(NamedTuple):
    friction_bearing: float  # T_FG, N m at the bearing
    gear_ratio: float  # I_G = Z_G / Z_P
    hd_ratio: float  # I_HD
    friction_motor: float  # T_F, N m at the motor
    bearing_speed: float  # omega_G, rad/s
    motor_speed: float  # omega_HD = omega_G I_G I_HD, rad/s
    accel_time: float  # t, s
    acceleration: float  # alpha at the motor, rad/s^2
    inertia_bearing_side: float  # everything turning with the bearing, at the motor, kg m^2
    inertia_pinions: float  # pinions at the motor, kg m^2
    inertia_drive: float  # motor rotor + wave generator, kg m^2 (0 unless include_drive)
    inertia: float  # J_T, kg m^2 at the motor
    accel_torque: float  # T_a = J_T alpha, N m
    load_torque: float  # T_F + T_a, N m at the motor (the seed's "T_HD output")
    hd_efficiency: float  # eta_HD
    motor_torque: float  # T_M = (T_F + T_a) / eta_HD, N m
    safety_factor: float  # K_S
    required_torque: float  # T_TM = K_S T_M, N m

    @property
    def hd_output_torque(self) -> float:
        """(T_F + T_a) I_HD: the torque at the Harmonic Drive output shaft, N m."""
        return self.load_torque * self.hd_ratio

    @property
    def motor_speed_rpm(self) -> float:
        return self.motor_speed / RPM


def motor_torque_estimate(config: Config, *, safety_factor: float = 2.5, hd_efficiency: float = 0.57,
                          bearing_speed: float = 1.0 * RPM, accel_time: float = 5.0, pinions: int = 1,
                          include_drive: bool = True, friction_bearing: float | None = None,
                          inertia: float | None = None) -> MotorTorqueEstimate:
    """Seed App. A.1's required motor torque for the drive of `config` (see the module docstring).

    Defaults are the seed's: K_S = 2.5, eta_HD = 57 %, 0 -> 1 rpm at the bearing in 5 s, the
    starting friction ([friction] stiction) as T_FG. `inertia` (kg m^2 at the motor) replaces
    the J_T computed from the configuration."""
    if not config.has("transmission"):
        raise ValueError(f"configuration '{config.name}' has no [transmission]: App. A.1 sizes a geared drive")
    if not 0 < hd_efficiency <= 1:
        raise ValueError("hd_efficiency must be in (0, 1]")
    v = config.value
    i_g = v("transmission", "gear_teeth") / v("transmission", "pinion_teeth")
    i_hd = v("transmission", "hd_ratio")
    n = i_g * i_hd
    t_fg = v("friction", "stiction") if friction_bearing is None else float(friction_bearing)
    t_f = t_fg / n
    motor_speed = bearing_speed * n
    alpha = motor_speed / accel_time
    bearing_side = v("load", "inertia") + (v("cold_structure", "inertia") if config.has("cold_structure") else 0.0)
    j_side = bearing_side / n**2
    j_pinions = pinions * v("transmission", "pinion_inertia") / i_hd**2
    j_drive = (v("motor", "inertia") + v("transmission", "hd_inertia")) if include_drive else 0.0
    j_t = j_side + j_pinions + j_drive if inertia is None else float(inertia)
    t_a = j_t * alpha
    load = t_f + t_a
    t_m = load / hd_efficiency
    return MotorTorqueEstimate(
        friction_bearing=t_fg, gear_ratio=i_g, hd_ratio=i_hd, friction_motor=t_f, bearing_speed=bearing_speed,
        motor_speed=motor_speed, accel_time=accel_time, acceleration=alpha, inertia_bearing_side=j_side,
        inertia_pinions=j_pinions, inertia_drive=j_drive, inertia=j_t, accel_torque=t_a, load_torque=load,
        hd_efficiency=hd_efficiency, motor_torque=t_m, safety_factor=safety_factor,
        required_torque=safety_factor * t_m)
