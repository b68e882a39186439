"""The derotator plant: drive train + LuGre bearing + effects + motor torque loop.

State is carried *relative to the reference* (error state): the body angles are
q = r theta_ref(t) + dq and velocities p = r omega_ref(t) + dp, where r is the
rigid-body motion per rad of bearing angle (K r = 0). The arcsec-level errors then
live in small numbers, so float32 runs keep their meaning (absolute angles of
order pi would carry 2e-7 rad of float32 rounding), and float64 loses nothing.

Integration over one substep h (docs/model.md):
- motor torque: exact first-order lag towards the (held) command;
- bristles: exact exponential update with the relaxation rate frozen over the
  substep, at the mean velocity predicted by a first solve (predictor-corrector);
- drive train: trapezoidal rule (A-stable, no numerical damping of the ~80 Hz
  support and ~30 Hz HD modes), with the friction's velocity term implicit. The
  friction only adds a rank-one term b b^T, so the linear solve is a precomputed
  inverse plus a Sherman-Morrison correction: matrix-vector products per step.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp

from .effects import Active, EffectContext
from .fastmath import stored
from .friction import BristleStep, phi
from .mechanics import Mechanics, build_mechanics, dot, matvec
from .params import as_params


class PlantState(NamedTuple):
    dq: jnp.ndarray  # (n,) body angles minus rigid reference motion, rad
    dp: jnp.ndarray  # (n,) body velocities minus rigid reference motion, rad/s
    z: jnp.ndarray  # () LuGre bristle deflection, rad
    tau: jnp.ndarray  # () motor torque (output of the torque loop lag), N m


class Reference(NamedTuple):
    theta: jnp.ndarray  # rad
    omega: jnp.ndarray  # rad/s
    alpha: jnp.ndarray  # rad/s^2


def interpolate_reference(r0: Reference, r1: Reference, T, s: float) -> Reference:
    """The reference at t0 + s T (0 < s < 1, a Python number) from its values at t0 and t0 + T:
    quintic Hermite interpolation of (theta, omega, alpha) at both ends.

    The plant substeps need the reference inside a controller period only to split the
    motion into rigid reference motion + error state (q = r theta + dq); any smooth
    function through the tick values gives the same physical motion up to the integration
    error. Interpolation error: ~(w T)^6 / 46 080 relative for a sine of angular frequency
    w, 2e-8 for a 50 Hz chirp at 1 kHz, below float64 rounding for field tracks (hours).
    It replaces exact evaluations of the profile (the field track's atan2/arcsin are scalar
    library calls on CPU) at the substep points."""
    s2, s3, s4, s5 = s * s, s**3, s**4, s**5
    # Hermite basis on [0, 1] (H0 + H3 = 1) and its derivative, with constant weights for fixed s.
    h1, h2 = s - 6 * s3 + 8 * s4 - 3 * s5, 0.5 * (s2 - 3 * s3 + 3 * s4 - s5)
    h3, h4, h5 = 10 * s3 - 15 * s4 + 6 * s5, -4 * s3 + 7 * s4 - 3 * s5, 0.5 * (s3 - 2 * s4 + s5)
    d1, d2 = 1 - 18 * s2 + 32 * s3 - 15 * s4, 0.5 * (2 * s - 9 * s2 + 12 * s3 - 5 * s4)
    d3, d4, d5 = 30 * s2 - 60 * s3 + 30 * s4, -12 * s2 + 28 * s3 - 15 * s4, 0.5 * (3 * s2 - 8 * s3 + 5 * s4)
    dd1, dd2 = -36 * s + 96 * s2 - 60 * s3, 0.5 * (2 - 18 * s + 36 * s2 - 20 * s3)
    dd3, dd4, dd5 = 60 * s - 180 * s2 + 120 * s3, -24 * s + 84 * s2 - 60 * s3, 0.5 * (6 * s - 24 * s2 + 20 * s3)
    dtheta = r1.theta - r0.theta  # small: kept apart from the absolute angle (float32 runs)
    theta = r0.theta + (h1 * T * r0.omega + h2 * T * T * r0.alpha + h3 * dtheta + h4 * T * r1.omega
                        + h5 * T * T * r1.alpha)
    omega = (d1 * T * r0.omega + d2 * T * T * r0.alpha + d3 * dtheta + d4 * T * r1.omega + d5 * T * T * r1.alpha) / T
    alpha = (dd1 * T * r0.omega + dd2 * T * T * r0.alpha + dd3 * dtheta + dd4 * T * r1.omega
             + dd5 * T * T * r1.alpha) / (T * T)
    return Reference(theta, omega, alpha)


class Integrator(NamedTuple):
    """Per-scenario constants of the substep, computed once before the time loop."""

    mech: Mechanics
    h: jnp.ndarray  # s
    A0inv: jnp.ndarray  # (M + h/2 D + h^2/4 K)^-1
    A1: jnp.ndarray  # M - h/2 D - h^2/4 K
    A0inv_b: jnp.ndarray  # A0inv b
    s: jnp.ndarray  # b^T A0inv b
    Dr: jnp.ndarray  # D r (damping of the rigid reference motion)
    Mr: jnp.ndarray  # M r
    # Motor torque lag over a substep, x = h / time constant: constant per scenario, so computed
    # here once and not in every substep (two transcendental evaluations each).
    lag_phi: jnp.ndarray  # (1 - exp(-x)) / x: weight of the torque change in the mean over h
    lag_exp: jnp.ndarray  # exp(-x)


def make_integrator(model, params: dict) -> Integrator:
    mech = build_mechanics(model.structure, params)
    h = jnp.asarray(model.dt / model.substeps, dtype=mech.M.dtype)
    A0 = mech.M + 0.5 * h * mech.D + 0.25 * h * h * mech.K
    A0inv = jnp.linalg.inv(A0)
    A0inv_b = A0inv @ mech.b
    x = h / params["motor"]["torque_time_constant"]
    return Integrator(mech=mech, h=h, A0inv=A0inv, A1=mech.M - 0.5 * h * mech.D - 0.25 * h * h * mech.K,
                      A0inv_b=A0inv_b, s=dot(mech.b, A0inv_b), Dr=mech.D @ mech.r, Mr=mech.M @ mech.r,
                      lag_phi=phi(x), lag_exp=jnp.exp(-x))


def initial_state(model, params: dict) -> PlantState:
    """On the reference and moving with it (dq = dp = 0), bristles relaxed, torque zero;
    effects may offset the initial angles (backlash: which flank the pinion rests on)."""
    n = model.structure.n_dof
    dtype = as_params(params).dtype
    zero = jnp.zeros((), dtype)
    dq = jnp.zeros(n, dtype)
    active = Active(model, params)
    if active:
        dq = active.initial_offset(params, build_mechanics(model.structure, params), dq)
    return PlantState(dq=dq, dp=jnp.zeros(n, dtype), z=zero, tau=zero)


def effect_context(model, params: dict, integ: Integrator, state: PlantState, ref: Reference, t, tau_mean,
                   h) -> EffectContext:
    """What the effects see at the start of a step of length h; `mesh_twist` is the HD spring's (the geometric
    twist plus the effects' mesh offsets, `Effect.mesh_offset`)."""
    mech = integ.mech
    ctx = EffectContext(
        t=t,
        theta=ref.theta + dot(mech.b, state.dq),
        v=ref.omega + dot(mech.b, state.dp),
        theta_gear=ref.theta + dot(mech.gear, state.dq),
        theta_motor=mech.ratio * ref.theta + dot(mech.motor, state.dq),
        v_motor=mech.ratio * ref.omega + dot(mech.motor, state.dp),
        mesh_twist=dot(mech.mesh, state.dq + 0.5 * h * state.dp),  # mid-step estimate
        tau_motor=tau_mean,
    )
    active = Active(model, params)
    if active.with_hook("mesh_offset"):
        ctx = ctx._replace(mesh_twist=ctx.mesh_twist + active.mesh_offset(ctx))
    return ctx


def friction_levels(model, params: dict, ctx: EffectContext, tick_levels: dict | None = None) -> dict:
    """Friction levels at a substep: the configuration's through every effect's hook, or, given
    `tick_levels` (`tick_friction_levels` at the controller period's start), those through the
    hooks of the effects evaluated at every substep only."""
    active = Active(model, params)
    if tick_levels is None:
        return active.friction_levels(ctx, params["friction"])
    return active.friction_levels(ctx, tick_levels, per_tick=False)


def tick_friction_levels(model, params: dict, integ: Integrator, state: PlantState, ref: Reference, t):
    """The configuration's friction levels through the effects evaluated once per controller period
    (`Effect.levels_per_tick`), at its start; None when the model has none (nothing to hold)."""
    active = Active(model, params)
    if not active.has_per_tick_levels():
        return None
    ctx = effect_context(model, params, integ, state, ref, t, state.tau, 0.0)
    return active.friction_levels(ctx, params["friction"], per_tick=True)


def plant_substep(model, params: dict, integ: Integrator, state: PlantState, tau_command,
                  t, ref0: Reference, ref1: Reference, tick_levels: dict | None = None):
    """Advance the plant by one substep h with the motor torque command held.

    `tick_levels`: the friction levels of the per-period effects (`tick_friction_levels`), held
    over the controller period (None: every effect evaluated at this substep).
    Returns (new state, mean bearing friction torque over the substep in N m)."""
    new, friction, _ = substep(model, params, integ, state, tau_command, t, ref0, ref1, tick_levels)
    return new, friction


def substep(model, params: dict, integ: Integrator, state: PlantState, tau_command, t, ref0: Reference,
            ref1: Reference, tick_levels: dict | None = None, previous: BristleStep | None = None, one=None):
    """`plant_substep`, also returning the corrector's `BristleStep`; given the previous substep's
    (`previous`), this substep's predictor holds its Stribeck level g instead of evaluating it
    again at v_n (`BristleStep.at_velocity`; ClosedLoop.tick: within a controller period).
    `one`: a 1.0 XLA does not know at compile time (fastmath.runtime_one), with which the values
    used in many places are stored once (fastmath.stored); None: left to XLA."""
    mech, h = integ.mech, integ.h
    # Torque loop: first-order lag, exact for a held command; mean torque over h.
    tau_mean = tau_command + (state.tau - tau_command) * integ.lag_phi
    tau_next = tau_command + (state.tau - tau_command) * integ.lag_exp

    ctx = effect_context(model, params, integ, state, ref0, t, tau_mean, h)
    force = Active(model, params).force(ctx, params, mech, mech.B * tau_mean)
    levels = friction_levels(model, params, ctx, tick_levels)

    omega_mean = 0.5 * (ref0.omega + ref1.omega)
    b_dp = stored(dot(mech.b, state.dp), one)
    base = (matvec(integ.A1, state.dp)
            + h * (force - integ.Dr * omega_mean - matvec(mech.K, state.dq))
            - integ.Mr * (ref1.omega - ref0.omega))

    def solve(bristle):
        # Trapezoidal step with the friction's velocity term implicit: (A0 + beta b b^T) dp' = rhs.
        beta = 0.5 * h * bristle.Deff
        rhs = base - h * mech.b * (bristle.T0 + bristle.Deff * omega_mean) - beta * mech.b * b_dp
        y = matvec(integ.A0inv, rhs)
        dp_next = y - integ.A0inv_b * (beta * (dot(mech.b, y)) / (1.0 + beta * integ.s))
        return dp_next, omega_mean + 0.5 * (b_dp + dot(mech.b, dp_next))

    # Predictor: bristle relaxation rate and micro-damping at v_n; corrector: at the
    # predicted mean velocity v*. Both solves are implicit (stable for any rate); the
    # corrector makes the step second order (docs/integration-accuracy.md).
    # Within a period, the predictor holds the Stribeck level g of the previous substep's corrector
    # (at its mean velocity, h/2 before v_n) and re-evaluates the relaxation rate and the
    # micro-damping at v_n (BristleStep.at_velocity): two transcendentals instead of five.
    predictor = (BristleStep(levels, state.z, ctx.v, h, one=one) if previous is None
                 else previous.at_velocity(state.z, ctx.v, levels))
    _, v_pred = solve(predictor)
    bristle = BristleStep(levels, state.z, v_pred, h, one=one)
    dp_next, v_star = solve(bristle)
    dq_next = state.dq + 0.5 * h * (state.dp + dp_next)
    friction = bristle.mean_torque(v_star)
    z_next = bristle.next_z(v_star)
    return PlantState(dq=dq_next, dp=dp_next, z=z_next, tau=tau_next), friction, bristle


class Measurement(NamedTuple):
    """Sensor readings at a controller tick, in error form (relative to the reference)."""

    position_error: jnp.ndarray  # theta_ref - band encoder reading, rad
    motor_offset: jnp.ndarray  # motor encoder reading - N theta_ref, rad (motor shaft)
    torque: jnp.ndarray  # measured motor torque, N m
    # Band-encoder reading error of the effects (encoder_error), rad: noise-free reading minus the true bearing
    # angle (the error budget's graduation term, jaxsim.simulate.Summary); the controller does not read it.
    graduation: jnp.ndarray = 0.0


def _mod(x, step):
    """x mod step in [0, step), as x - step floor(x / step): vectorised arithmetic, where jnp.mod
    is a scalar fmod call per element on CPU, costly beside the arithmetic (docs/model.md).
    Differs from fmod by rounding of x (1e-16 rad), which moves a quantiser edge by as much."""
    return x - step * jnp.floor(x / step)


def _quantise(offset, value, step):
    """Quantise offset + value to `step`, return it minus offset (step 0: none).

    `offset` is the reference angle modulo the step: the quantiser sees the absolute
    angle, but only the small error part is carried in the working dtype."""
    safe = jnp.where(step > 0, step, 1.0)
    q = jnp.round((offset + value) / safe) * safe - offset
    return jnp.where(step > 0, q, value)


def measure(model, params: dict, integ: Integrator, state: PlantState, ref: Reference, t, noise,
            one=None) -> Measurement:
    """Band encoder, motor encoder and torque sensor; `noise` = 2 standard normals. `one`: the tick's
    runtime 1.0 (fastmath.stored), to store the effects' reading error once (its sin/cos would otherwise be
    recomputed in each of the reading's many consumers)."""
    mech = integ.mech
    sensors = params["sensors"]
    ctx = effect_context(model, params, integ, state, ref, t, state.tau, 0.0)
    bearing = dot(mech.b, state.dq)
    active = Active(model, params)
    if active.with_hook("encoder_error"):
        graduation = stored(active.encoder_error(ctx, bearing) - bearing, one)
        reading = bearing + graduation  # band encoder minus theta_ref
    else:
        graduation, reading = jnp.zeros_like(bearing), bearing
    torque = state.tau
    if model.noise:
        reading = reading + sensors["encoder_noise"] * noise[0]
        torque = torque + sensors["torque_noise"] * noise[1]
    res = sensors["encoder_resolution"]
    reading = _quantise(_mod(ref.theta, jnp.where(res > 0, res, 1.0)), reading, res)
    counts = sensors["motor_encoder_counts"]
    step_m = jnp.where(counts > 0, 2 * jnp.pi / jnp.where(counts > 0, counts, 1.0), 0.0)
    motor_abs_ref = mech.ratio * ref.theta
    motor = _quantise(_mod(motor_abs_ref, jnp.where(step_m > 0, step_m, 1.0)), dot(mech.motor, state.dq), step_m)
    return Measurement(position_error=-reading, motor_offset=motor, torque=torque, graduation=graduation)
