"""Backlash: a dead zone in the pinion/gear mesh (seed 6.3.3: the ~20 arcsec error
peak at the start of the positioning test; the anti-backlash drives were not yet
installed).

The mesh spring acts on the twist d = theta_E1 - N2 theta_GC only outside the gap:
    T_mesh = k_HD * deadzone(d, N2 * width / 2)
`width` is the free play of the gear wheel with the pinion held, at the bearing.
The linear spring stays in the implicit integrator; this effect adds back
k_HD * clip(d, -g, g) along the mesh direction, evaluated at mid-step.
`initial_contact` says where in the gap a run starts: -1 is the pinion resting on
the negative flank, as after a move in the negative direction, so a positive
start must first cross the whole gap (the seed's start transient).
"""

import jax.numpy as jnp

from .base import Effect, Param


class Backlash(Effect):
    name = "backlash"
    summary = "dead zone of the pinion/gear mesh (free play at the bearing)"
    requires = ("transmission",)
    parameters = {
        "width": Param(0.0, "rad", "total free play of the gear wheel at the bearing (20 arcsec = 9.7e-5 rad)"),
        "initial_contact": Param(0.0, "1", "start position in the gap: -1 on the negative flank (after a negative "
                                           "move), 0 centred, +1 on the positive flank"),
    }

    def check(self, p):
        if p["width"] < 0:
            return "width must be >= 0"
        if abs(float(p["initial_contact"])) > 1:
            return "initial_contact must lie in [-1, 1]"
        return None

    def initial_offset(self, p, params, mech):
        # Move the pinion side (E1) so the mesh twist sits at initial_contact x the half gap.
        twist = p["initial_contact"] * 0.5 * mech.n2 * p["width"]
        e1 = mech.mesh + mech.n2 * mech.gear  # unit vector of E1
        return twist * e1

    def force(self, p, ctx, params, mech):
        half_gap = 0.5 * mech.n2 * p["width"]
        inside = jnp.clip(ctx.mesh_twist, -half_gap, half_gap)
        # The linear spring pushes -k d along `mesh`; cancel the part inside the gap.
        return mech.stiffness_mesh * inside * mech.mesh
