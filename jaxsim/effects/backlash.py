"""Backlash: a dead zone in the pinion/gear mesh (seed 6.3.3: the ~20 arcsec error
peak at the start of the positioning test; the anti-backlash drives were not yet
installed).

The mesh spring acts on the twist d = theta_E1 - N2 theta_GC only outside the gap:
    T_mesh = k_HD * deadzone(d, N2 * width / 2)
`width` is the free play of the gear wheel with the pinion held, at the bearing.
The linear spring stays in the implicit integrator; this effect adds back
k_HD * clip(d, -g, g) along the mesh direction, evaluated at mid-step.
"""

import jax.numpy as jnp

from .base import Effect, Param


class Backlash(Effect):
    name = "backlash"
    summary = "dead zone of the pinion/gear mesh (free play at the bearing)"
    requires = ("transmission",)
    parameters = {
        "width": Param(0.0, "rad", "total free play of the gear wheel at the bearing (20 arcsec = 9.7e-5 rad)"),
    }

    def check(self, p):
        return "width must be >= 0" if p["width"] < 0 else None

    def force(self, p, ctx, params, mech):
        half_gap = 0.5 * mech.n2 * p["width"]
        inside = jnp.clip(ctx.mesh_twist, -half_gap, half_gap)
        # The linear spring pushes -k d along `mesh`; cancel the part inside the gap.
        return mech.stiffness_mesh * inside * mech.mesh
