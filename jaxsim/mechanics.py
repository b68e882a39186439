"""Lumped-mass drive train (physics.md §3, seed 5.2 eqs. 65-73) as matrices.

Generalised coordinates, in this order, present when the configuration has them:

    E1  motor + Harmonic Drive, at the HD output         (with [transmission])
    GC  gear wheel + instrument = bearing inner ring     (always)
    BF  bearing outer ring + support structure           (with [support])
    I   cryostat cold structure                          (with [cold_structure])

The linear part is  M q'' + D q' + K q = B tau_m + f,  and the bearing friction acts
on v = b^T q' (inner vs outer ring) with force -b T_f. `r` is the rigid-body motion
per unit bearing angle (K r = 0), used to carry the state relative to the reference.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp


class Structure(NamedTuple):
    """Static structure of the drive train (hashable: part of the jit key)."""

    has_transmission: bool
    has_support: bool
    has_cold_structure: bool

    @property
    def n_dof(self) -> int:
        return 1 + self.has_transmission + self.has_support + self.has_cold_structure

    def index(self, body: str) -> int:
        order = ["E1"] * self.has_transmission + ["GC"] + ["BF"] * self.has_support + ["I"] * self.has_cold_structure
        return order.index(body)


class Mechanics(NamedTuple):
    M: jnp.ndarray  # (n, n) kg m^2
    D: jnp.ndarray  # (n, n) N m s/rad
    K: jnp.ndarray  # (n, n) N m/rad
    B: jnp.ndarray  # (n,) generalised force per N m of motor torque
    b: jnp.ndarray  # (n,) bearing relative coordinate: v = b . q'
    r: jnp.ndarray  # (n,) rigid-body motion per rad of bearing angle
    mesh: jnp.ndarray  # (n,) mesh twist = mesh . q (zeros without transmission), rad at HD output
    motor: jnp.ndarray  # (n,) motor shaft angle = motor . q, rad
    gear: jnp.ndarray  # (n,) gear wheel (GC) angle selector: the cryostat, which the GC carries
    support: jnp.ndarray  # (n,) bearing outer ring (BF) angle selector, the support twist (zeros without [support])
    cold: jnp.ndarray  # (n,) cold structure (I) angle selector (the GC's without [cold_structure])
    ratio: jnp.ndarray  # () total ratio N = N1 N2: bearing-referred torque = N tau_m
    n2: jnp.ndarray  # () pinion-to-gear ratio Z_G/Z_P (1 without transmission)
    stiffness_mesh: jnp.ndarray  # () k_HD (0 without transmission)


def matvec(A, x):
    """A @ x for the small (n <= 4) matrices of the drive train, as the sum of the n columns
    A[:, j] times the components x[j]: elementwise operations on (..., n) arrays that XLA fuses
    with their neighbours. A dot is a separate kernel per product, jnp.sum over the minor axis a
    reduction kernel that cannot fuse into its consumers (one per product, many per tick), and
    stacking n row sums (jnp.stack(axis=-1)) becomes (n, lanes) arrays, a concatenate and a
    transpose inside the substep's fusions (the gain: docs/model.md)."""
    n = x.shape[-1]
    return _sum([A[..., :, j] * x[..., j:j + 1] for j in range(n)])


def dot(a, x):
    """a . x over the last axis, unrolled (see matvec)."""
    n = max(a.shape[-1], x.shape[-1])
    a = jnp.broadcast_to(a, a.shape[:-1] + (n,))
    x = jnp.broadcast_to(x, x.shape[:-1] + (n,))
    return _sum([a[..., i] * x[..., i] for i in range(n)])


def _sum(terms):
    total = terms[0]
    for term in terms[1:]:
        total = total + term
    return total


def build_mechanics(structure: Structure, p: dict) -> Mechanics:
    """Matrices of the drive train from the parameter tree (differentiable in p)."""
    n = structure.n_dof
    dtype = jnp.result_type(p["load"]["inertia"])  # float32 parameters give float32 matrices
    e = jnp.eye(n, dtype=dtype)
    gc = structure.index("GC")
    motor, load = p["motor"], p["load"]
    M = jnp.zeros((n, n), dtype)
    D = jnp.zeros((n, n), dtype)
    K = jnp.zeros((n, n), dtype)
    if structure.has_transmission:
        tr = p["transmission"]
        e1 = structure.index("E1")
        n1 = tr["hd_ratio"]
        n2 = tr["gear_teeth"] / tr["pinion_teeth"]
        # E1: motor + HD referred to the HD output (seed eq. 65).
        M = M + (motor["inertia"] + tr["hd_inertia"]) * n1**2 * jnp.outer(e[e1], e[e1])
        D = D + motor["damping"] * n1**2 * jnp.outer(e[e1], e[e1])
        # GC carries the pinion inertia reflected through the mesh.
        M = M + (load["inertia"] + tr["pinion_inertia"] * n2**2) * jnp.outer(e[gc], e[gc])
        mesh = e[e1] - n2 * e[gc]  # twist theta_E1 - N2 theta_GC
        K = K + tr["stiffness"] * jnp.outer(mesh, mesh)
        B = n1 * e[e1]
        motor_row = n1 * e[e1]
        r = n2 * e[e1] + e[gc]
        ratio = n1 * n2
        k_mesh = tr["stiffness"]
    else:
        # Direct, rigid drive: the motor turns the load itself.
        n2 = jnp.asarray(1.0, dtype)
        M = M + (motor["inertia"] + load["inertia"]) * jnp.outer(e[gc], e[gc])
        D = D + motor["damping"] * jnp.outer(e[gc], e[gc])
        mesh = jnp.zeros(n, dtype)
        B = e[gc]
        motor_row = e[gc]
        r = e[gc]
        ratio = jnp.asarray(1.0, dtype)
        k_mesh = jnp.asarray(0.0, dtype)
    b = e[gc]
    support = jnp.zeros(n, dtype)
    cold = e[gc]
    if structure.has_support:
        bf = structure.index("BF")
        sp = p["support"]
        M = M + sp["inertia"] * jnp.outer(e[bf], e[bf])
        K = K + sp["stiffness"] * jnp.outer(e[bf], e[bf])
        D = D + sp["damping"] * jnp.outer(e[bf], e[bf])
        b = e[gc] - e[bf]
        support = e[bf]
    if structure.has_cold_structure:
        i = structure.index("I")
        cs = p["cold_structure"]
        rel = e[gc] - e[i]
        M = M + cs["inertia"] * jnp.outer(e[i], e[i])
        K = K + cs["stiffness"] * jnp.outer(rel, rel)
        D = D + cs["damping"] * jnp.outer(rel, rel)
        r = r + e[i]
        cold = e[i]
    return Mechanics(M=M, D=D, K=K, B=B, b=b, r=r, mesh=mesh, motor=motor_row, gear=e[gc], support=support, cold=cold,
                     ratio=jnp.asarray(ratio), n2=jnp.asarray(n2), stiffness_mesh=jnp.asarray(k_mesh))


def bearing_referred_inertia(structure: Structure, p: dict) -> jnp.ndarray:
    """Inertia that follows a rigid bearing rotation, kg m^2 (for torque feed-forward)."""
    mech = build_mechanics(structure, p)
    return mech.r @ mech.M @ mech.r
