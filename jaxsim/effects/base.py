"""The effect interface: a physical effect is one file, a subclass of `Effect`.

An effect declares its parameters (each with default, unit, meaning and physical bounds);
at its defaults it must leave the plant unchanged. The simulation and the diagnosis call
its hooks through one `jaxsim.effects.Active` (the effects of a model with their
parameters), each hook a pure function of one scenario:

    friction_levels(p, ctx, levels) -> levels   bearing friction parameters (LuGre)
    force(p, ctx, params, mech)     -> (n,)     generalised force on the bodies
    encoder_error(p, ctx)           -> rad      band-encoder reading error
    initial_offset(p, params, mech) -> (n,)     initial body angles (e.g. which flank a gap starts on)
    replay_mesh(p, mech, mesh)      -> rad      mesh twist along a measured motion (diagnosis; a mesh
                                                nonlinearity such as backlash's dead zone)
    mesh_offset(p, ctx)             -> rad      kinematic offset of the HD spring's twist at the HD output (a
                                                transmission error): the spring and a mesh law see twist + offset
    prepare(p)                      -> p        per-scenario constants (a random field's table), computed
                                                once before the time loop (`jaxsim.effects.prepared`)

How the diagnosis fits the effect is declared beside its parameters: `fit_free` (fitted
directly), `fit_polar` ((amplitude, phase) pairs fitted as u = A cos, w = A sin) and
`diagnosis_overrides` (shape-setting values); `fit_free = None` fits every parameter
that is not in a polar pair (jaxsim.diagnosis.candidates).

`friction_levels` runs at every plant substep, or, for an effect with `levels_per_tick =
True` (its levels depend on angles and time only, and multiply), once per controller period.
`ctx` is an `EffectContext` (angles absolute, velocities, time).
An effect whose fit must move the configuration's friction and inertia with it (its torque
trades with theirs, as Harmonic Drive friction does with the bearing's) says `fit_with_base`;
an effect with a `friction_levels` hook is fitted so without saying it. Effects that need
a part of the drive train (backlash needs the pinion/gear mesh) say so in
`requires`, and configurations without it are refused when the effect is added.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, ClassVar, NamedTuple

import jax.numpy as jnp
import numpy as np

from ..fastmath import sincos


@dataclasses.dataclass(frozen=True)
class Param:
    default: Any  # float, or a tuple of floats for an array parameter: the neutral value
    unit: str  # rotary unit; the linear axis reads rad -> m, N m -> N
    meaning: str
    # Physical range (inclusive) of every element: values outside are refused when the effect is added,
    # fitted values are projected into it, campaign variables on the parameter are checked against it.
    bounds: tuple[float, float] = (-math.inf, math.inf)

    def __post_init__(self):
        if isinstance(self.default, list):  # an array parameter's default, however written
            object.__setattr__(self, "default", tuple(self.default))

    def outside(self, value) -> bool:
        """True if any element of `value` lies outside `bounds`."""
        lo, hi = self.bounds
        v = np.asarray(value)  # numpy: a concrete value, and no compilation per comparison
        return bool(((v < lo) | (v > hi)).any())


class MeshReplay(NamedTuple):
    """The mesh along a measured motion (diagnosis kinematic channel), at the HD output, per sample.

    t_mesh: the torque the mesh carries, from the measured motor torque and motion (N m);
    d_meas: the twist from the measured angles, up to the encoders' relative zero, plus the effects' mesh
    offsets (`Effect.mesh_offset`): the spring side's twist (rad);
    start: 1.0 at the first sample of each run; start_index, contact_index: per run, its first
    sample and the first sample where the mesh carries torque; contact_sign: the sign of that
    torque (the flank a pinion resting in a gap first meets); k_mesh: the linear mesh stiffness."""

    t_mesh: Any
    d_meas: Any
    start: Any
    start_index: Any
    contact_index: Any
    contact_sign: Any
    k_mesh: Any


class EffectContext(NamedTuple):
    t: Any  # s
    theta: Any  # bearing angle (inner vs outer ring), rad, absolute
    v: Any  # bearing relative velocity, rad/s
    theta_gear: Any  # gear wheel (inner ring) angle, rad, absolute
    theta_motor: Any  # motor shaft angle, rad, absolute
    v_motor: Any  # motor shaft velocity, rad/s
    mesh_twist: Any  # HD spring's twist at mid-step (geometric twist + mesh offsets), rad at the HD output
    tau_motor: Any  # motor torque over the step, N m


class Effect:
    name: ClassVar[str]
    summary: ClassVar[str]
    parameters: ClassVar[dict[str, Param]]
    requires: ClassVar[tuple[str, ...]] = ()
    # True for an effect whose friction_levels depends on slowly varying inputs only (angles, time;
    # not the velocity or the torque) and multiplies levels: the closed loop then evaluates it once
    # per controller period, at the period's start, instead of at every plant substep (the bearing
    # turns < 1e-4 rad in a 1 ms period, so a level with K harmonics of relative amplitude a moves
    # by < a K 1e-4 meanwhile; friction levels are held over each substep anyway). Per-period
    # effects are applied before the per-substep ones (the shipped ones all multiply, so commute).
    levels_per_tick: ClassVar[bool] = False
    # Fitting (jaxsim.diagnosis.candidates): parameters fitted directly (None: all but the polar pairs),
    # and (amplitude, phase) pairs fitted in polar form.
    fit_free: ClassVar[tuple[str, ...] | None] = None
    fit_polar: ClassVar[tuple[tuple[str, str], ...] | None] = None
    # True: when scored as a candidate, the base (friction, load inertia) is refitted with the effect (implied by
    # a friction_levels hook: jaxsim.diagnosis.workflow).
    fit_with_base: ClassVar[bool] = False

    def default_params(self) -> dict:
        return {k: jnp.asarray(spec.default, dtype=float) for k, spec in self.parameters.items()}

    def check(self, p: dict) -> str | None:
        """A message if the parameters are inconsistent or non-physical, else None."""
        return None

    def implausible(self, p: dict) -> str | None:
        """Why fitted parameters `p` are physically impossible, or None. The diagnosis never names an effect
        whose fit is (jaxsim.diagnosis.plausibility). The default: a value outside its parameter's `bounds`;
        an effect adds conditions on several parameters together (super() first)."""
        for key, spec in self.parameters.items():
            if key in p and spec.outside(p[key]):
                values = jnp.ravel(jnp.asarray(p[key]))
                lo, hi = spec.bounds
                worst = values[jnp.argmax(jnp.maximum(lo - values, values - hi))]
                return f"{key} = {float(worst):.4g} {spec.unit} outside its bounds [{lo:g}, {hi:g}]"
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

    def mesh_offset(self, p: dict, ctx: EffectContext):
        """A kinematic offset of the HD spring's twist, rad at the HD output, or None: the flexspline's output
        angle error of a transmission error. The spring (and a mesh law such as backlash's dead zone) acts on
        the geometric twist plus the offsets; `Active.force` adds the linear spring's part, -k_HD offset along
        the mesh, and the contexts carry the spring-side twist in `mesh_twist`."""
        return None

    def replay_mesh(self, p: dict, mech, mesh: MeshReplay):
        """The mesh twist d (rad at the HD output) along a measured motion, or None: the linear
        compliance t_mesh / k_mesh. An effect that makes the mesh nonlinear returns its twist here;
        in the replay it then acts through that twist, not through its `force`."""
        return None

    def prepare(self, p: dict) -> dict:
        """The parameters with per-scenario constants added (e.g. a table the hooks interpolate), computed
        once per scenario before the time loop (`jaxsim.effects.prepared`); hooks must also work on the
        unprepared parameters (computing the constant themselves)."""
        return p

    def diagnosis_overrides(self, t_max: float) -> dict:
        """Shape-setting parameter values for fitting the effect to runs of up to `t_max` s."""
        return {}

    def hooks(self) -> set[str]:
        """The hooks this effect defines (overrides of Effect's neutral ones)."""
        return {name for name in HOOKS if getattr(type(self), name) is not getattr(Effect, name)}


HOOKS = ("friction_levels", "force", "encoder_error", "initial_offset", "replay_mesh", "mesh_offset", "prepare")


def same_length(p: dict, *keys: str) -> str | None:
    lengths = {k: p[k].shape[-1] for k in keys}
    if len(set(lengths.values())) > 1:
        return "parameters " + ", ".join(f"{k} ({n})" for k, n in lengths.items()) + " must have the same length"
    return None


def harmonics(theta, k_max: int):
    """(cos(k theta), sin(k theta)) for k = 1..k_max, each a list of k_max arrays.

    Two transcendental evaluations whatever k_max: the higher harmonics by the angle-addition
    recurrence (rounding grows ~k eps, 1e-15 at k = 10). On CPU a sin/cos costs many times a
    multiply-add, and position-dependent friction needs several harmonics at every substep
    (figures: docs/model.md)."""
    s1, c1 = sincos(theta)  # vectorised arithmetic (jaxsim.fastmath): jnp.sin/cos are scalar calls on CPU
    cos_k, sin_k = [c1], [s1]
    for _ in range(k_max - 1):
        c, s = cos_k[-1], sin_k[-1]
        cos_k.append(c * c1 - s * s1)
        sin_k.append(s * c1 + c * s1)
    return cos_k[:k_max], sin_k[:k_max]


def fourier(theta, cos_coefficients, sin_coefficients, basis=None):
    """sum_k a_k cos(k theta) + b_k sin(k theta), k = 1..K (`basis`: `harmonics(theta, >= K)`, to share)."""
    k_max = cos_coefficients.shape[-1]
    if k_max == 0:
        return jnp.zeros_like(theta)
    cos_k, sin_k = basis if basis is not None else harmonics(theta, k_max)
    total = cos_coefficients[..., 0] * cos_k[0] + sin_coefficients[..., 0] * sin_k[0]
    for k in range(1, k_max):
        total = total + cos_coefficients[..., k] * cos_k[k] + sin_coefficients[..., k] * sin_k[k]
    return total


_HAT_MAX_SECTORS = 32  # up to this many sectors: hat-function weights instead of a gather


def periodic_interp(theta, table):
    """Linear interpolation of a table of S equal sectors around the circle.

    For small tables as a sum of periodic hat functions (plain arithmetic, which vectorises
    over a batch of scenarios; a gather with a batched index and table does not, on CPU);
    the same values as the indexed form below to rounding."""
    s = table.shape[-1]
    if s == 1:
        return table[..., 0] * jnp.ones_like(theta)
    turns = theta / (2 * jnp.pi)
    x = (turns - jnp.floor(turns)) * s  # position in sectors, [0, s]; not %: a scalar fmod call on CPU
    if s <= _HAT_MAX_SECTORS:
        total = jnp.zeros_like(x)
        for j in range(s):
            d = jnp.abs(x - j)
            d = jnp.minimum(d, s - d)  # distance around the circle, in sectors
            total = total + table[..., j] * jnp.maximum(0.0, 1.0 - d)
        return total
    x = jnp.minimum(x, s * (1 - 1e-16))  # turns - floor(turns) may round up to 1
    i = jnp.floor(x)
    frac = x - i
    i0 = i.astype(jnp.int32) % s
    i1 = (i0 + 1) % s
    return table[i0] * (1 - frac) + table[i1] * frac
