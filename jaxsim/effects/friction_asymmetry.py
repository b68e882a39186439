"""Direction-dependent friction: levels differ with the sign of rotation.

    X(+) = X (1 + a_X),  X(-) = X (1 - a_X)   for X in Fc, Fs, Fv

(as the EMPS identification finds: Fv+ 166.7, Fv- 240.4 N s/m, shared/data/emps).
"""

import jax.numpy as jnp

from .base import Effect, Param


class FrictionAsymmetry(Effect):
    name = "friction_asymmetry"
    summary = "Coulomb, Stribeck and viscous levels differ by direction of rotation"
    parameters = {
        "coulomb": Param(0.0, "1", "relative asymmetry a of Fc: Fc(+/-) = Fc (1 +/- a)", (-1.0, 1.0)),
        "stiction": Param(0.0, "1", "relative asymmetry of Fs", (-1.0, 1.0)),
        "viscous": Param(0.0, "1", "relative asymmetry of Fv", (-1.0, 1.0)),
    }

    def friction_levels(self, p, ctx, levels):
        s = jnp.where(ctx.v >= 0, 1.0, -1.0)
        return {
            **levels,
            "coulomb": levels["coulomb"] * (1 + s * p["coulomb"]),
            "stiction": levels["stiction"] * (1 + s * p["stiction"]),
            "viscous": levels["viscous"] * (1 + s * p["viscous"]),
        }
