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

In the diagnosis's kinematic replay the dead zone is a mesh law (`replay_mesh`): the twist
follows the measured motion through the gap and the compliance in contact.
"""

import math

import jax
import jax.numpy as jnp

from .base import Effect, Param


class Backlash(Effect):
    name = "backlash"
    summary = "dead zone of the pinion/gear mesh (free play at the bearing)"
    requires = ("transmission",)
    parameters = {
        "width": Param(0.0, "rad", "total free play of the gear wheel at the bearing (20 arcsec = 9.7e-5 rad)",
                       (0.0, math.inf)),
        "initial_contact": Param(0.0, "1", "start position in the gap: -1 on the negative flank (after a negative "
                                           "move), 0 centred, +1 on the positive flank", (-1.0, 1.0)),
    }
    fit_free = ("width",)  # initial_contact: placed from the data (MeshReplay.contact_sign)
    fit_polar = ()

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

    def replay_mesh(self, p, mech, mesh):
        """Mesh twist d through the dead zone along the measured motion.

        In contact the mesh spring carries the measured mesh torque m (quasi-static: d = sigma g + m/k
        on the flank sigma = sign(m) it pushes to). Inside the gap the mesh carries nothing and the
        twist moves with the measured motion, d = d_meas + e, e held from where the pinion left a
        flank, until the twist reaches the flank m pushes to (sigma d >= g): contact. The kinematic
        channel so checks where the flanks are (the width) and the compliance in contact; the free
        flight itself (the motor side accelerated by the torque alone, m = 0) is checked by the torque
        channel, which balances the measured torque against the motor side's measured acceleration. A
        double integration of m across the gap is not used: a bias of 0.3 N m in m (filtered
        accelerations at a run's start) moves the twist by a half gap in 0.15 s. Where the pinion
        rests at a run's start is not measured: it is put, moving with the measured motion, in
        contact at the run's first contact (`MeshReplay.contact_index`, `contact_sign`)."""
        half_gap = 0.5 * mech.n2 * p["width"]
        ic = mesh.contact_index
        e0 = mesh.contact_sign * half_gap + mesh.t_mesh[ic] / mesh.k_mesh - mesh.d_meas[ic]
        e_start = jnp.zeros_like(mesh.d_meas).at[mesh.start_index].set(e0)
        k_mesh = mesh.k_mesh

        def step(e, inp):
            m, dm, st, es = inp
            e = jnp.where(st > 0, es, e)
            d_free = dm + e
            sigma = jnp.where(m >= 0, 1.0, -1.0)
            contact = sigma * d_free >= half_gap
            d = jnp.where(contact, sigma * half_gap + m / k_mesh, jnp.clip(d_free, -half_gap, half_gap))
            return d - dm, d

        _, d = jax.lax.scan(step, jnp.zeros((), mesh.t_mesh.dtype), (mesh.t_mesh, mesh.d_meas, mesh.start, e_start))
        return d
