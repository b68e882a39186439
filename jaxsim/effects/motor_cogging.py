"""Motor cogging: torque periodic in motor shaft angle.

    tau_cog = sum_k A_k sin(k P theta_motor + phase_k)

with P cogging periods per motor revolution (slots x poles related), acting like
an extra motor torque (through the Harmonic Drive ratio onto E1).
"""

import jax.numpy as jnp

from ..fastmath import sincos
from .base import Effect, Param, same_length


class MotorCogging(Effect):
    name = "motor_cogging"
    summary = "torque periodic in motor angle (cogging), harmonics k=1..K"
    parameters = {
        "amplitude": Param((0.0, 0.0), "N m", "amplitude A_k at the motor shaft"),
        "phase": Param((0.0, 0.0), "rad", "phase of each harmonic"),
        "periods_per_rev": Param(6.0, "1", "cogging periods per motor revolution P"),
    }
    fit_free = ()  # periods_per_rev: the motor's
    fit_polar = (("amplitude", "phase"),)

    def check(self, p):
        return same_length(p, "amplitude", "phase")

    def force(self, p, ctx, params, mech):
        k = jnp.arange(1, p["amplitude"].shape[-1] + 1, dtype=jnp.result_type(ctx.theta_motor))
        tau = jnp.sum(p["amplitude"] * sincos(k * p["periods_per_rev"] * ctx.theta_motor + p["phase"])[0])
        return tau * mech.B
