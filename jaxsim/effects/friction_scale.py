"""The test stand's friction simulator (seed 6.3.3.1, Fig. 122): friction x a factor.

    k(t) = factor * interp(t, profile_time, profile_factor)

scales the steady-state levels Fc, Fs and Fv (the bristle stiffness is unchanged),
so the Stribeck curve is multiplied by k(t). A step profile up to 4x is e.g.
profile_time = (0, 10, 10.001, 20, 20.001), profile_factor = (1, 1, 2, 2, 4).
"""

import math

import jax.numpy as jnp
import numpy as np

from .base import Effect, Param, same_length

PROFILE_KNOTS = 5  # knots of the time profile when the diagnosis fits it


class FrictionScale(Effect):
    name = "friction_scale"
    summary = "friction simulator: Fc, Fs, Fv multiplied by a factor or a time profile (up to 4x)"
    levels_per_tick = True  # angle / time only: once per controller period (Effect.levels_per_tick)
    parameters = {
        "factor": Param(1.0, "1", "constant factor on the friction levels", (0.0, math.inf)),
        "profile_time": Param((0.0,), "s", "times of the factor profile (increasing)"),
        "profile_factor": Param((1.0,), "1", "factor at those times, linear in between, held outside", (0.0, math.inf)),
    }
    fit_free = ("profile_factor",)  # on the knots of diagnosis_overrides: a slow drift of the level in time
    fit_polar = ()

    def diagnosis_overrides(self, t_max):
        # PROFILE_KNOTS knots spread over the longest run: a slow drift of the friction level in time,
        # the friction simulator's ramp.
        return {"profile_time": list(np.linspace(0.0, max(t_max, 1e-3), PROFILE_KNOTS)),
                "profile_factor": [1.0] * PROFILE_KNOTS}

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
