"""The test stand's friction simulator (seed 6.3.3.1, Fig. 122): friction x a factor.

    k(t) = factor * interp(t, profile_time, profile_factor)

scales the steady-state levels Fc, Fs and Fv (the bristle stiffness is unchanged),
so the Stribeck curve is multiplied by k(t). A step profile up to 4x is e.g.
profile_time = (0, 10, 10.001, 20, 20.001), profile_factor = (1, 1, 2, 2, 4).
"""

import jax.numpy as jnp

from .base import Effect, Param, same_length


class FrictionScale(Effect):
    name = "friction_scale"
    summary = "friction simulator: Fc, Fs, Fv multiplied by a factor or a time profile (up to 4x)"
    levels_per_tick = True  # angle / time only: once per controller period (Effect.levels_per_tick)
    parameters = {
        "factor": Param(1.0, "1", "constant factor on the friction levels"),
        "profile_time": Param((0.0,), "s", "times of the factor profile (increasing)"),
        "profile_factor": Param((1.0,), "1", "factor at those times, linear in between, held outside"),
    }

    def check(self, p):
        if p["factor"] < 0 or (p["profile_factor"] < 0).any():
            return "friction factors must be >= 0"
        if (jnp.diff(p["profile_time"]) <= 0).any():
            return "profile_time must be strictly increasing"
        return same_length(p, "profile_time", "profile_factor")

    def friction_levels(self, p, ctx, levels):
        k = p["factor"] * jnp.interp(ctx.t, p["profile_time"], p["profile_factor"])
        return {**levels, "coulomb": levels["coulomb"] * k, "stiction": levels["stiction"] * k,
                "viscous": levels["viscous"] * k}
