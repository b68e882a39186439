"""Friction in the Harmonic Drive: Coulomb plus viscous, reversing with the motor velocity.

    T_HD = Tc tanh(omega_m / omega_s) + b omega_m          (N m at the motor shaft)

opposes the motor shaft's turning (wave generator against the housing) and acts on the motor
+ HD body E1 (or, without a transmission, on the directly driven load): it is a torque the
motor supplies that never reaches the mesh. tanh regularises the sign below omega_s, a
pre-sliding zone of the drive. The force is evaluated at the start of each plant substep, so
the slope Tc / omega_s is explicit: its gain Tc h / (omega_s J_motor) must stay well below 2,
where explicit damping goes unstable (h the substep, J_motor the motor + wave-generator inertia:
0.25 ms and 2.46e-4 kg m^2 on the test stand, seed Table 24; omega_s = 0.5 rad/s keeps the gain at
0.5 for Tc = 0.25 N m, 0.18 for the calibrated 0.088 N m).

Sizing (seed App. A.1): the drive sizing takes the HD efficiency as eta = 57 %, motor torque =
HD output torque / eta. A Coulomb loss Tc at an output torque T_out (motor-referred) gives
    eta = T_out / (T_out + Tc),   so   Tc = (1 / eta - 1) T_out      (`coulomb_for_efficiency`);
at the App. A operating point of the test stand (breakaway 660 N m / 1973 = 0.33 N m at the motor)
eta = 57 % is Tc = 0.25 N m; at its running friction (230 N m: 0.117 N m) Tc = 0.088 N m. The catalogue
efficiency is quoted at rated torque and speed; below them a Harmonic Drive's efficiency falls, which
a constant Tc reproduces (eta rises with the load).
"""

import math

import jax.numpy as jnp

from .base import Effect, Param


def coulomb_for_efficiency(eta: float, output_torque: float) -> float:
    """Tc (N m, motor shaft) for which a drive delivering `output_torque` (motor-referred) runs at efficiency
    `eta`: eta = T_out / (T_out + Tc)."""
    if not 0 < eta <= 1:
        raise ValueError("efficiency must lie in (0, 1]")
    return (1.0 / eta - 1.0) * output_torque


def efficiency(coulomb: float, viscous: float, output_torque: float, omega_motor: float,
               smoothing_velocity: float) -> float:
    """Closed form: the efficiency at a steady motor speed `omega_motor` (rad/s, either sign) delivering
    `output_torque` (N m, motor-referred), |T_out| / (|T_out| + |T_HD|), the drive motoring."""
    w = abs(omega_motor)
    loss = coulomb * math.tanh(w / smoothing_velocity) + viscous * w
    return abs(output_torque) / (abs(output_torque) + loss)


class HarmonicDriveFriction(Effect):
    name = "harmonic_drive_friction"
    summary = "Coulomb + viscous friction in the Harmonic Drive, reversing with the motor velocity (HD efficiency)"
    parameters = {
        "coulomb": Param(0.0, "N m", "Coulomb friction Tc at the motor shaft (seed App. A.1: eta_HD = 57 %)",
                         (0.0, math.inf)),
        "viscous": Param(0.0, "N m s/rad", "viscous friction b at the motor shaft", (0.0, math.inf)),
        "smoothing_velocity": Param(0.5, "rad/s", "motor speed omega_s of the tanh sign regularisation",
                                    (1e-6, math.inf)),
    }
    fit_free = ("coulomb", "viscous")
    fit_polar = ()
    # Its torque at steady speed is the bearing's Coulomb and viscous friction seen through the ratio: only
    # fitted together with them is the split (which the mesh twist and the support see) identified.
    fit_with_base = True

    def force(self, p, ctx, params, mech):
        w = ctx.v_motor
        torque = p["coulomb"] * jnp.tanh(w * (1.0 / p["smoothing_velocity"])) + p["viscous"] * w
        return -torque * mech.motor  # a torque at the motor shaft: generalised force motor-row x T
