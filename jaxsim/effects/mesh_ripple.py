"""Gear-mesh torque ripple at the tooth-pass frequency.

    T = sum_k A_k sin(k Z_G theta_gear + phase_k)

acts on the gear wheel (bearing inner ring), with the reaction on the pinion
(-T/N2 at the HD output); without a transmission, on the load alone. Z_G is the
gear's number of teeth (tooth passes per bearing revolution).
"""

import jax.numpy as jnp

from ..fastmath import sincos
from .base import Effect, Param, same_length


class MeshRipple(Effect):
    name = "mesh_ripple"
    summary = "torque periodic in the gear-mesh angle (tooth pass), harmonics k=1..K"
    parameters = {
        "amplitude": Param((0.0, 0.0), "N m", "amplitude A_k at the bearing, k = 1..K times tooth pass"),
        "phase": Param((0.0, 0.0), "rad", "phase of each harmonic"),
        "teeth": Param(0.0, "1", "tooth passes per bearing revolution; 0: the configuration's gear_teeth"),
    }
    fit_free = ()  # teeth: the configuration's
    fit_polar = (("amplitude", "phase"),)

    def check(self, p):
        return same_length(p, "amplitude", "phase")

    def force(self, p, ctx, params, mech):
        transmission = params.get("transmission")  # dict structure is static
        gear_teeth = transmission["gear_teeth"] if transmission is not None else 0.0
        z_g = jnp.where(p["teeth"] > 0, p["teeth"], gear_teeth)
        k = jnp.arange(1, p["amplitude"].shape[-1] + 1, dtype=jnp.result_type(ctx.theta_gear))
        torque = jnp.sum(p["amplitude"] * sincos(k * z_g * ctx.theta_gear + p["phase"])[0])
        if transmission is None:
            return torque * mech.gear
        # T on the gear wheel, -T/N2 on the pinion: -T/N2 (e_E1 - N2 e_GC).
        return -torque / mech.n2 * mech.mesh
