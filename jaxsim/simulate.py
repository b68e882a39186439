"""Closed-loop simulation: sensors -> controller -> plant substeps, on `lax.scan`.

    model, params = make_model(load_config("test_stand"))
    trace = simulate(model, params, "sine-velocity", profile_params("sine-velocity"),
                     jax.random.PRNGKey(0), n_ticks=60_000)

One scenario per call; batch with `jax.vmap` over params / profile params / keys. The loop
itself is `ClosedLoop` (one road for every caller); `simulate` and `run_ticks` are its
jitted entry points.
With `record=True` every tick's signals come back (a `Trace`); with `record=False`
only running error statistics (`Summary`), so 10 000 scenarios x 120 s fit in memory.
"""

from __future__ import annotations

from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax.extend.random import threefry_2x32

from . import ARCSEC
from .controller import ControllerState, controller_step, initial_controller_state
from .effects import prepared
from .fastmath import runtime_one, stored
from .mechanics import dot
from .metrics import REQUIREMENT_RMS_ARCSEC
from .params import as_params
from .plant import (
    PlantState,
    Reference,
    initial_state,
    interpolate_reference,
    make_integrator,
    measure,
    substep,
    tick_friction_levels,
)
from .profiles import PROFILES, SMOOTH_PROFILES, evaluate, prepare
from .specialise import bind_constants


class Trace(NamedTuple):
    """Per controller tick, sampled at the tick before the command is applied."""

    t: jnp.ndarray  # s
    theta_ref: jnp.ndarray  # rad, commanded bearing angle
    omega_ref: jnp.ndarray  # rad/s
    alpha_ref: jnp.ndarray  # rad/s^2
    encoder_error: jnp.ndarray  # rad, theta_ref - band encoder reading (what the loop sees)
    bearing_error: jnp.ndarray  # rad, theta_ref - true inner-vs-outer ring angle
    instrument_error: jnp.ndarray  # rad, theta_ref - true instrument (GC) angle vs ground: support twist included
    motor_offset: jnp.ndarray  # rad, motor encoder reading - N theta_ref
    omega_motor: jnp.ndarray  # rad/s, motor-encoder velocity (backward difference)
    tau_measured: jnp.ndarray  # N m, measured motor torque
    tau_command: jnp.ndarray  # N m, saturated torque command
    friction: jnp.ndarray  # N m, true bearing friction (mean over the last substep)
    velocity: jnp.ndarray  # rad/s, true bearing relative velocity
    ratio: jnp.ndarray  # () total gear ratio N (motor angle = N theta_bearing)
    cold_error: jnp.ndarray  # rad, theta_ref - true cold-structure (I) angle vs ground (= instrument_error without I)
    servo_error: jnp.ndarray  # rad, theta_ref - noise-free band-encoder reading (the loop's own error)
    support_twist: jnp.ndarray  # rad, minus the bearing outer ring's (BF's) angle vs ground
    graduation_error: jnp.ndarray  # rad, band-encoder reading error of the effects (encoder_error)


class Moments(NamedTuple):
    """Running moments and extremes of one error signal (rad) over the ticks since the last restart.

    The sums are of x - shift, with shift the signal's first value: the rms about the mean stays
    exact where a steady offset (the support twist, ~1 arcsec) dwarfs the variation (0.01 arcsec),
    in float32 too."""

    shift: jnp.ndarray  # rad, the first tick's value
    sum: jnp.ndarray  # rad, sum of (x - shift)
    sum2: jnp.ndarray  # rad^2, sum of (x - shift)^2
    max: jnp.ndarray  # rad
    min: jnp.ndarray  # rad


# The error signals a Summary follows (docs/campaigns.md, "What is judged"), each theta_ref-referred (rad):
# cryostat = servo + graduation + support_twist; cold_structure = cryostat + cold_deflection;
# encoder error (what the loop sees) = servo + sensor_noise.
ERROR_SIGNALS = {
    "cryostat": "preset track minus the cryostat's (GC's) angle against the ground, support twist included "
                "(the seed's requirement, 3.1; Trace.instrument_error)",
    "cold_structure": "preset track minus the cold structure's (I's) angle against the ground (the cryostat's "
                      "without [cold_structure])",
    "servo": "preset track minus the noise-free band-encoder reading: the loop's own error (Trace.servo_error)",
    "support_twist": "minus the bearing outer ring's (BF's) angle against the ground: the support's twist "
                     "under the friction and drive torques (zero without [support])",
    "cold_deflection": "cryostat (GC) minus cold structure (I) angle: the cold structure's deflection",
    "graduation": "band-encoder reading error of the effects (encoder_error: graduation, eccentricity), which "
                  "the loop servoes into the bearing",
    "sensor_noise": "encoder error minus servo error: the band encoder's noise and quantisation",
}


def update_moments(m: Moments, x, first) -> Moments:
    """`m` after one more value x; `first`: x is the first value since the restart (it becomes the shift)."""
    shift = jnp.where(first, x, m.shift)
    d = x - shift
    return Moments(shift, m.sum + d, m.sum2 + d * d, jnp.maximum(m.max, x), jnp.minimum(m.min, x))


def moments_stats(m: Moments, n) -> dict:
    """{mean, std (rms about the mean), rms, ptv, max_abs} of the signal in rad (numpy, any batch shape)."""
    import numpy as np

    n = np.maximum(np.asarray(n, np.float64), 1.0)
    shift, s1, s2 = (np.asarray(x, np.float64) for x in (m.shift, m.sum, m.sum2))
    hi, lo = np.asarray(m.max, np.float64), np.asarray(m.min, np.float64)
    with np.errstate(invalid="ignore", over="ignore"):
        d = s1 / n
        var = np.maximum(s2 / n - d * d, 0.0)
        mean = shift + d
        return {"mean": mean, "std": np.sqrt(var), "rms": np.sqrt(var + mean * mean), "ptv": hi - lo,
                "max_abs": np.maximum(np.abs(hi), np.abs(lo))}


class Summary(NamedTuple):
    """Running statistics over the ticks: the encoder error (theta_ref - reading) and ERROR_SIGNALS."""

    n: jnp.ndarray
    sum_error: jnp.ndarray  # rad
    sum_error2: jnp.ndarray  # rad^2
    max_error: jnp.ndarray  # rad
    min_error: jnp.ndarray  # rad
    max_abs_instrument_error: jnp.ndarray  # rad
    max_abs_torque: jnp.ndarray  # N m (command)
    finite: jnp.ndarray  # bool
    # The drive's peaks, for campaigns (jaxsim.campaign).
    max_abs_velocity: jnp.ndarray  # rad/s, true bearing relative velocity
    n_saturated: jnp.ndarray  # ticks with the torque command at the motor's limit (torque_max)
    signals: dict  # {ERROR_SIGNALS name: Moments}
    # The last tick (counted from 1 since the restart; 0: none) whose |servo error| exceeded SETTLE_BAND:
    # a slew's settle time (jaxsim.campaign). The servo error, not the cryostat's: the steady support twist
    # (T_f / k_S, over 2 arcsec at 4x friction) is an offset the loop cannot and need not settle.
    last_unsettled: jnp.ndarray


SETTLE_BAND = REQUIREMENT_RMS_ARCSEC * ARCSEC  # rad: the requirement's rms, 2 arcsec (seed Table 2)


def initial_summary(dtype) -> Summary:
    """Statistics over no ticks yet (campaigns restart them after a pre-roll)."""
    zero = jnp.zeros((), dtype)
    low, high = jnp.full((), -jnp.inf, dtype), jnp.full((), jnp.inf, dtype)
    count = jnp.zeros((), jnp.int32)
    signals = {name: Moments(zero, zero, zero, low, high) for name in ERROR_SIGNALS}
    return Summary(count, zero, zero, low, high, zero, zero, jnp.ones((), bool), zero, count, signals, count)


NOISE_CHUNK = 16  # ticks whose sensor noise (and, for smooth profiles, reference) run_ticks prepares at once
_NOISE_WORD = 0x6E6F6973  # second counter word of the noise hash ("nois"); the first is the tick index


def tick_noise(model, key, k, dtype):
    """The two standard normals of tick k (encoder, torque sensor; zeros without `model.noise`), the
    numbers `run_ticks` draws: one threefry block (counter = (k, _NOISE_WORD)) under the scenario's
    key, its two 32-bit words turned into float32 normals by the inverse error function.

    One hash per tick, where jax.random.normal(fold_in(key, k), (2,), float64) takes three (the
    fold_in, then 64 bits per float64) and a float64 erf_inv, whose cost is a sizeable share of a
    tick on CPU (docs/model.md). float32 normals are ample for sensor noise: 23-bit uniforms give
    normals to 5.3 sigma, each with 1e-7 relative rounding, scaled by noise of nrad."""
    if not model.noise:
        return jnp.zeros(2, dtype)
    data = jax.random.key_data(key)
    if data.shape[-1] != 2:  # not a threefry key: the generic (slower) draw
        return jax.random.normal(jax.random.fold_in(key, k), (2,), jnp.float32).astype(dtype)
    k = jnp.asarray(k).astype(jnp.uint32)
    return normals_from_bits(threefry_2x32(data, jnp.stack([k, jnp.full_like(k, _NOISE_WORD)]))).astype(dtype)


def normals_from_bits(bits):
    """Standard normals (float32) from uniform 32-bit words: the top 23 bits m, centred in their
    bins, u = (m + 1/2) 2^-22 - 1 in (-1, 1), symmetric and never +-1 (every step exact in
    float32: m + 1/2 < 2^23 needs 24 bits), then sqrt(2) erfinv(u): |z| <= 5.3."""
    m = (bits >> 9).astype(jnp.float32)
    u = (m + 0.5) * jnp.float32(2.0**-22) - 1.0
    return jnp.sqrt(jnp.float32(2.0)) * jax.scipy.special.erfinv(u)


class Carry(NamedTuple):
    """Everything the closed loop carries from one tick to the next."""

    plant: PlantState
    controller: ControllerState
    ref: Reference  # reference at the start of the next tick
    summary: Summary
    # The reference at the end of the next tick, evaluated one tick ahead: as a value of the loop
    # carry it is computed once and stored, where XLA on CPU would fuse its evaluation (sin, or the
    # field track's atan2/arcsin: scalar library calls) into every consumer at the substeps and
    # evaluate it many times per tick (jax.lax.optimization_barrier does not survive XLA's CPU
    # pipeline).
    ref_next: Reference
    # For a smooth profile, the exact reference at the anchor of the interval the next ticks' references
    # are interpolated in (`ClosedLoop.run`: anchors at ticks 1, 17, 33, ...); else unused.
    anchor: Reference


class ClosedLoop:
    """The closed loop of one scenario: sensors -> controller -> `model.substeps` plant substeps per tick.

        loop = ClosedLoop(model, params, profile, profile_p)   # integrator, prepared track, once
        carry = loop.initial()
        carry, trace = loop.run(key, carry, first_tick, n_ticks)

    Built inside a traced function (jit, vmap, grad), once per scenario; `tick` is one controller
    period, `run` a stretch of them on `lax.scan`. Everything that drives the loop goes through it:
    `simulate`, the campaign, the gymnasium environment (jaxsim.rl.core), diffsim, the diagnosis's
    tracking replay, so a scenario gets the same numerics on every road."""

    def __init__(self, model, params, profile: str, profile_p: dict):
        # The batch's shared parameters as constants where the model has them (jaxsim.specialise), then the
        # effects' per-scenario tables, once.
        params = prepared(model, bind_constants(model, as_params(params)))
        self.model, self.params, self.profile = model, params, profile
        self.raw_profile_p = profile_p
        self.profile_p = prepare(profile, profile_p)  # track constants once, not per substep
        self.dtype = params.dtype
        self.integ = make_integrator(model, params)
        self.theta_fn = PROFILES[profile][0]
        self.smooth = profile in SMOOTH_PROFILES
        self.T = jnp.asarray(model.dt, self.dtype)

    @property
    def ratio(self):
        """Total gear ratio N (motor angle = N bearing angle)."""
        return self.integ.mech.ratio

    def reference(self, t) -> Reference:
        """The profile exactly at time t (s)."""
        return evaluate(self.theta_fn, self.profile_p, t)

    def initial(self) -> Carry:
        """At rest on the reference at t = 0."""
        # The profile's raw parameters here, not the prepared ones: the start state is part of every result's
        # bits (campaign results are reproducible across versions), and prepared track constants give the
        # same angle to rounding only.
        t0 = jnp.zeros((), self.dtype)
        ref0 = evaluate(self.theta_fn, self.raw_profile_p, t0)
        ref1 = evaluate(self.theta_fn, self.raw_profile_p, t0 + jnp.asarray(self.model.dt, self.dtype))
        return Carry(initial_state(self.model, self.params), initial_controller_state(self.params, ref0), ref0,
                     initial_summary(self.dtype), ref1, ref1)

    def tick(self, carry: Carry, k, noise, record: bool = True, tau_extra=None, ref_after: Reference | None = None):
        """One controller period from `carry` at tick index `k` (t = k dt).

        `noise`: two standard normals (encoder, torque sensor; ignored without `model.noise`);
        `tau_extra`: an external torque (N m, motor shaft) added to the command before saturation
        (a learned compensator's action; None: none); `ref_after`: the reference at t = (k + 2) dt,
        for the next tick (None: evaluated here). Pure: returns (next carry, `Trace` row or None)."""
        model, params, integ, dtype = self.model, self.params, self.integ, self.dtype
        # The period as a constant made here, inside the scan body: XLA folds it into the tick's arithmetic
        # (self.T, made outside, would enter the scan as an operand and round differently).
        T = jnp.asarray(model.dt, dtype)
        mech = integ.mech
        state, cstate, ref, acc, ref_end, anchor = carry
        t = jnp.asarray(k).astype(dtype) * T
        # The substeps' much-used values are stored once (fastmath.stored; XLA on CPU would recompute them in
        # each consumer), the interpolated references and the encoder reading's effects among them (`one`).
        one = runtime_one(t)
        meas = measure(model, params, integ, state, ref, t, noise, one)
        cstate_next, tau_cmd = controller_step(model, params, cstate, meas, ref, mech.ratio, tau_extra)
        s = state
        r0 = ref
        friction = jnp.zeros((), dtype)
        # The reference exactly at the end of the period (the next tick's, which the controller
        # sees) comes from the carry; between, it is interpolated at the substep points
        # (plant.interpolate_reference). The one after it is evaluated here for the next tick.
        if ref_after is None:
            ref_after = self.reference((jnp.asarray(k) + 1).astype(dtype) * T + T)
        # Friction levels of the slowly varying effects (position, time): once per period.
        tick_levels = tick_friction_levels(model, params, integ, state, ref, t)
        bristle = None  # the first substep's predictor evaluates the friction at v_n
        for j in range(model.substeps):
            t0 = t + j * integ.h
            last = j == model.substeps - 1
            r1 = ref_end if last else Reference(*(stored(x, one) for x in interpolate_reference(
                ref, ref_end, T, (j + 1) / model.substeps)))
            s, friction, bristle = substep(model, params, integ, s, tau_cmd, t0, r0, r1, tick_levels,
                                           bristle, one)
            r0 = r1
        encoder_error = meas.position_error
        bearing_error = -(dot(mech.b, state.dq))
        instrument_error = -(dot(mech.gear, state.dq))
        cold_error = -(dot(mech.cold, state.dq))
        servo_error = bearing_error - meas.graduation
        support_twist = -(dot(mech.support, state.dq))
        if record:
            omega_motor = (mech.ratio * 0.5 * (ref.omega + cstate.omega_ref)
                           + (meas.motor_offset - cstate.motor_offset) / T)
            out = Trace(t, ref.theta, ref.omega, ref.alpha, encoder_error, bearing_error, instrument_error,
                        meas.motor_offset, omega_motor, meas.torque, tau_cmd, friction,
                        ref.omega + dot(mech.b, state.dp), mech.ratio, cold_error, servo_error, support_twist,
                        meas.graduation)
        else:
            out = None
        first = acc.n == 0
        values = {"cryostat": instrument_error, "cold_structure": cold_error, "servo": servo_error,
                  "support_twist": support_twist, "cold_deflection": cold_error - instrument_error,
                  "graduation": meas.graduation, "sensor_noise": encoder_error - servo_error}
        acc_next = Summary(
            n=acc.n + 1,
            sum_error=acc.sum_error + encoder_error,
            sum_error2=acc.sum_error2 + encoder_error**2,
            max_error=jnp.maximum(acc.max_error, encoder_error),
            min_error=jnp.minimum(acc.min_error, encoder_error),
            max_abs_instrument_error=jnp.maximum(acc.max_abs_instrument_error, jnp.abs(instrument_error)),
            max_abs_torque=jnp.maximum(acc.max_abs_torque, jnp.abs(tau_cmd)),
            # isfinite of the sum of the angles: NaN and inf propagate through it, and it stays elementwise
            # (jnp.all over the n angles would be a reduction kernel per tick).
            finite=acc.finite & jnp.isfinite(encoder_error) & jnp.isfinite(dot(jnp.ones_like(mech.b), s.dq)),
            max_abs_velocity=jnp.maximum(acc.max_abs_velocity, jnp.abs(ref.omega + dot(mech.b, state.dp))),
            n_saturated=acc.n_saturated + (jnp.abs(tau_cmd) >= params["motor"]["torque_max"] * (1 - 1e-9)),
            signals={name: update_moments(acc.signals[name], x, first) for name, x in values.items()},
            last_unsettled=jnp.where(jnp.abs(servo_error) > SETTLE_BAND, acc.n + 1, acc.last_unsettled),
        )
        return Carry(s, cstate_next, r0, acc_next, ref_after, anchor), out

    def run(self, key, carry: Carry, first_tick, n_ticks: int, record: bool = True, tau_extra=None,
            aligned: bool | None = None):
        """Advance by `n_ticks` (static) periods from `carry` at tick index `first_tick`, the sensor noise of
        tick k drawn under `key` (`tick_noise`) and `tau_extra` (N m, motor shaft; None: none) held.

        Returns (carry, Trace of the ticks or None). Chunked runs (progress bars, campaigns, env
        steps) call this repeatedly; a smooth profile's reference at tick k is the same whatever the
        split (`_references`), so the result equals one long call to rounding (the same numbers,
        computed in other fused kernels), and bit for bit when every call starts on a multiple of
        NOISE_CHUNK ticks (the default campaign's segments do; a campaign whose pre-roll is not a
        multiple of NOISE_CHUNK ms has its exposure's chunks start between anchors: the general form,
        two anchor evaluations per chunk instead of one). `aligned` (static): True, the caller knows
        that first_tick is a multiple of NOISE_CHUNK; False, that it is not; None, decided per chunk
        at run time (both forms compiled)."""
        model, dtype = self.model, self.dtype

        def tick(carry, x):
            k, noise, ref_after = x
            return self.tick(carry, k, noise, record, tau_extra, ref_after=ref_after)

        ticks = jnp.asarray(first_tick, jnp.int32) + jnp.arange(n_ticks, dtype=jnp.int32)

        # A chunk of up to NOISE_CHUNK ticks gets its inputs prepared together, ahead of its scan:
        # - the sensor noise (on CPU, XLA would otherwise recompute the hash and erf_inv in each
        #   consumer of the reading);
        # - for a smooth profile (SMOOTH_PROFILES: the field track), the reference (`_references`).
        def chunk(carry, ks):
            noise = jax.vmap(lambda k: tick_noise(model, key, k, dtype))(ks)
            if not self.smooth:
                return jax.lax.scan(tick, carry, (ks, noise, None))
            refs, next_anchor = self._references(carry, ks, aligned)
            carry, outs = jax.lax.scan(tick, carry, (ks, noise, refs))
            return carry._replace(anchor=next_anchor(carry)), outs

        n_chunks, rest = divmod(n_ticks, NOISE_CHUNK)
        parts = []
        if n_chunks:
            carry, outs = jax.lax.scan(chunk, carry, ticks[:n_chunks * NOISE_CHUNK].reshape(n_chunks, NOISE_CHUNK))
            parts.append(jax.tree_util.tree_map(lambda x: x.reshape((-1,) + x.shape[2:]), outs))
        if rest or not n_chunks:
            carry, outs = chunk(carry, ticks[n_chunks * NOISE_CHUNK:])
            parts.append(outs)
        if len(parts) == 2:
            return carry, jax.tree_util.tree_map(lambda a, b: jnp.concatenate([a, b]), *parts)
        return carry, parts[0]


    def _references(self, carry: Carry, ks, aligned_start: bool | None = None):
        """The references a chunk of ticks `ks` (consecutive, at most NOISE_CHUNK) hands on to the next tick,
        at ticks j = ks + 2, and a function of the carry after the chunk giving the carry's next anchor.

        A smooth profile is evaluated exactly at the anchors, ticks 1 + NOISE_CHUNK m, and by quintic Hermite
        interpolation (plant.interpolate_reference) between two anchors: the reference at tick j is one
        function of j, however a run is split into calls (the campaign's segments, the environment's
        steps). The field track changes on time scales of minutes (a hundred seconds at the zenith
        limit), so over 16 ms the interpolation error, ~(T_chunk / tau)^6, is below float64 rounding,
        while the track's atan2/arcsin and their derivatives are a tenth of a tick's cost when evaluated
        every tick. A whole chunk starting on an anchor (the campaign's, simulate's) needs one new
        anchor; any other stretch, two."""
        C, dtype, T = NOISE_CHUNK, self.dtype, self.T
        n = ks.shape[0]

        def exact(tick):
            return self.reference(tick.astype(dtype) * T)

        def aligned(carry):
            # The chunk's references lie in one interval, from the carried anchor (= carry.ref_next) on.
            end = exact(ks[-1] + 2)
            s = (jnp.arange(1, n, dtype=dtype) / n).reshape((-1,) + (1,) * jnp.ndim(end.theta))
            inner = interpolate_reference(carry.ref_next, end, n * T, s)  # (n - 1, ...) by broadcasting
            return Reference(*(jnp.concatenate([a, b[None]]) for a, b in zip(inner, end, strict=True)))

        def any_start(carry):
            # j - 1 runs over ks + 1: at most two intervals, [a0, a1] and [a1, a2].
            m0 = (ks[0] + 1) // C
            a0, a1, a2 = carry.anchor, exact(C * (m0 + 1) + 1), exact(C * (m0 + 2) + 1)
            second = (ks + 1) // C > m0  # per tick: in the second interval
            phase = ((ks + 1) % C).astype(dtype)
            shape = (-1,) + (1,) * jnp.ndim(a0.theta)

            def pick(x, y):
                return jnp.where(second.reshape(shape), y[None], x[None])

            left = Reference(*(pick(x, y) for x, y in zip(a0, a1, strict=True)))
            right = Reference(*(pick(x, y) for x, y in zip(a1, a2, strict=True)))
            s = (phase / C).reshape(shape)
            inner = interpolate_reference(left, right, C * T, s)
            on = (phase == 0).reshape(shape)
            refs = Reference(*(jnp.where(on, x, y) for x, y in zip(left, inner, strict=True)))
            crossed = (ks[-1] + 2) // C > m0
            anchor = Reference(*(jnp.where(crossed, y, x) for x, y in zip(a0, a1, strict=True)))
            return refs, anchor

        if n < C or aligned_start is False:
            refs, anchor = any_start(carry)
            return refs, lambda after: anchor
        if aligned_start:  # the caller's word: every whole chunk of this call starts on an anchor
            return aligned(carry), lambda after: after.ref_next
        # A whole chunk: the aligned form, computed outside the cond (inside a branch XLA would fuse it
        # otherwise, and round it otherwise), replaced by the general one where the chunk does not start on
        # an anchor. The next
        # anchor of an aligned chunk is the reference it ends on, which the loop carries on as ref_next: it is
        # taken from the carry after the chunk, not from the chunk's evaluation of it (a second consumer of
        # that value would change how XLA fuses the aligned chunk, and so its rounding).
        on_anchor = (ks[0] + 1) % C == 1
        fast = aligned(carry)
        refs, anchor = jax.lax.cond(on_anchor, lambda c: (fast, c.anchor), any_start, carry)

        def next_anchor(after):
            return Reference(*(jnp.where(on_anchor, x, y) for x, y in zip(after.ref_next, anchor, strict=True)))

        return refs, next_anchor


def initial_carry(model, params: dict, profile: str, profile_p: dict) -> Carry:
    """At rest on the reference at t = 0 (`ClosedLoop.initial`)."""
    return ClosedLoop(model, params, profile, profile_p).initial()


@partial(jax.jit, static_argnames=("model", "profile", "n_ticks", "record", "aligned"))
def run_ticks(model, params: dict, profile: str, profile_p: dict, key, carry: Carry, first_tick, n_ticks: int,
              record: bool = True, aligned: bool | None = None):
    """`ClosedLoop(model, params, profile, profile_p).run(key, carry, first_tick, n_ticks, record, aligned=aligned)`,
    jitted."""
    return ClosedLoop(model, params, profile, profile_p).run(key, carry, first_tick, n_ticks, record, aligned=aligned)


def simulate(model, params: dict, profile: str, profile_p: dict, key, n_ticks: int, record: bool = True):
    """Run `n_ticks` controller periods from rest: a `Trace` (record) or a `Summary`."""
    carry = initial_carry(model, params, profile, profile_p)
    carry, outs = run_ticks(model, params, profile, profile_p, key, carry, 0, n_ticks, record, aligned=True)
    return outs if record else carry.summary
