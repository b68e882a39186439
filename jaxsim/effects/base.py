"""The effect interface: a physical effect is a small set of optional hooks.

An effect has parameters (each with default, unit and meaning); at its defaults
it must leave the plant unchanged. The simulation calls three hooks, each a pure
function of one scenario:

    friction_levels(p, ctx, levels) -> levels   bearing friction parameters (LuGre)
    force(p, ctx, params, mech)     -> (n,)     generalised force on the bodies
    encoder_error(p, ctx)           -> rad      band-encoder reading error
    initial_offset(p, params, mech) -> (n,)     initial body angles (e.g. which flank a gap starts on)

`ctx` is an `EffectContext` (angles absolute, velocities, time). Effects that need
a part of the drive train (backlash needs the pinion/gear mesh) say so in
`requires`, and configurations without it are refused when the effect is added.
"""

from __future__ import annotations

import dataclasses
from typing import Any, ClassVar, NamedTuple

import jax.numpy as jnp


@dataclasses.dataclass(frozen=True)
class Param:
    default: Any  # float, or a tuple of floats for an array parameter
    unit: str  # rotary unit; the linear axis reads rad -> m, N m -> N
    meaning: str


class EffectContext(NamedTuple):
    t: Any  # s
    theta: Any  # bearing angle (inner vs outer ring), rad, absolute
    v: Any  # bearing relative velocity, rad/s
    theta_gear: Any  # gear wheel (inner ring) angle, rad, absolute
    theta_motor: Any  # motor shaft angle, rad, absolute
    mesh_twist: Any  # pinion/gear twist at mid-step, rad at the HD output
    tau_motor: Any  # motor torque over the step, N m


class Effect:
    name: ClassVar[str]
    summary: ClassVar[str]
    parameters: ClassVar[dict[str, Param]]
    requires: ClassVar[tuple[str, ...]] = ()

    def default_params(self) -> dict:
        return {k: jnp.asarray(spec.default, dtype=float) for k, spec in self.parameters.items()}

    def check(self, p: dict) -> str | None:
        """A message if the parameters are inconsistent or non-physical, else None."""
        return None

    def friction_levels(self, p: dict, ctx: EffectContext, levels: dict) -> dict:
        return levels

    def force(self, p: dict, ctx: EffectContext, params: dict, mech):
        return None

    def encoder_error(self, p: dict, ctx: EffectContext):
        return None

    def initial_offset(self, p: dict, params: dict, mech):
        """Offset of the initial body angles dq, rad (n,), or None: state the effect starts in."""
        return None


def same_length(p: dict, *keys: str) -> str | None:
    lengths = {k: p[k].shape[-1] for k in keys}
    if len(set(lengths.values())) > 1:
        return "parameters " + ", ".join(f"{k} ({n})" for k, n in lengths.items()) + " must have the same length"
    return None


def fourier(theta, cos_coefficients, sin_coefficients):
    """sum_k a_k cos(k theta) + b_k sin(k theta), k = 1..K."""
    k = jnp.arange(1, cos_coefficients.shape[-1] + 1, dtype=jnp.result_type(theta))
    angle = k * theta
    return jnp.sum(cos_coefficients * jnp.cos(angle) + sin_coefficients * jnp.sin(angle), axis=-1)


def periodic_interp(theta, table):
    """Linear interpolation of a table of S equal sectors around the circle."""
    s = table.shape[-1]
    x = (theta % (2 * jnp.pi)) / (2 * jnp.pi) * s
    i = jnp.floor(x)
    frac = x - i
    i0 = i.astype(jnp.int32) % s
    i1 = (i0 + 1) % s
    return table[i0] * (1 - frac) + table[i1] * frac
