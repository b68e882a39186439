"""The pure, vmappable core of the derotator environment (envs/derotator.py is its stateful shell).

One *episode* is one field-rotation track of the campaign scenario space (jaxsim.campaign): the
classical closed loop (`simulate.ClosedLoop`, the campaign's) tracks the preset track from rest for
`pre_roll` s on its own (the start transient), then for `exposure` s the agent adds a
compensation torque every `ticks_per_step` controller periods (zero-order hold in between).

    spec = make_env_spec()                       # static: model, ticks per step, lengths
    scales = make_scales(spec, plan.params)      # leaves: the physical units of obs / action / reward
    state, obs = reset_scenario(spec, scales, const, scenario)
    state, obs, reward, terminated, error_ms = env_step(spec, scales, const, scenario, state, action)

Every function takes one scenario; `batched_reset` / `batched_step` are `jax.vmap` of them over
scenarios with the constants shared, jitted once per shape. Units (docs/rl.md):

- action a in [-1, 1] -> torque a * scales.action_torque (N m at the motor shaft, 2 Fs / N), added to the
  classical torque command before saturation (`tau_extra` of ClosedLoop.tick);
- observation: OBSERVATION (jaxsim.rl.episode), each quantity divided by its scale, clipped to +-OBS_BOUND:
  only what a real derotator measures (band and motor encoders, the torque command and the torque sensor)
  and the reference;
- reward: what the requirement names, on a signal the policy does not observe (privileged, training only):
  the cryostat error c = theta_ref - the cryostat's angle against the ground, support twist included
  (jaxsim.simulate.Trace.instrument_error, what the campaign judges). With its running statistics over
  the episode's ticks so far (`Judge`: Welford's mean and M2, max, min),
      f = h(M2 / (N rms_scale^2)) + h((PtV / ptv_scale)^2),   N = the episode's ticks,
  h(x^2) = x^2 up to x = 1, 2x - 1 beyond (`huber`), a step's reward is
  -episode_steps (f_after - f_before) - action_penalty a^2, so that the undiscounted return telescopes to
  -episode_steps [h((std_c / 2 arcsec)^2) + h((PtV_c / 6 arcsec)^2)] - action_penalty sum a^2: the
  requirement's two figures (rms about the exposure mean, PtV) in its own units, 1 each at its limit.
"""

from __future__ import annotations

from functools import partial
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .. import ARCSEC
from ..metrics import REQUIREMENT_PTV_ARCSEC, REQUIREMENT_RMS_ARCSEC
from ..params import merge
from .episode import EXPOSURE, OBSERVATION, PRE_ROLL, TICKS_PER_STEP  # noqa: F401 - the defaults, re-exported

OBS_BOUND = 10.0  # scaled quantities are clipped to +-OBS_BOUND (sin/cos lie in [-1, 1])
OBS_LOW = np.array([-OBS_BOUND] * 4 + [-1.0, -1.0] + [-OBS_BOUND] * 3, np.float32)
OBS_HIGH = -OBS_LOW
SEQUENTIAL_SUM_TICKS = 16  # advance sums e^2 tick by tick (unrolled) up to this many ticks (a step: 5)
RUNAWAY_ARCSEC = 3600.0  # |e| beyond this (1 deg), or a non-finite state, terminates the episode

# Defaults (docs/rl.md explains each choice)
ERROR_SCALE_ARCSEC = 0.1  # position-error unit of the observation (10x the 0.01 arcsec sensor noise; clipped at 1
# arcsec: the hard regimes' encoder errors are 0.1-1 arcsec, docs/rl.md)
ACTION_PENALTY = 1e-3  # weight of a^2 in the reward (a step's requirement term is ~1e-2 in the hard regimes)
RMS_SCALE_ARCSEC = REQUIREMENT_RMS_ARCSEC  # the reward's units: the requirement (seed Table 2)
PTV_SCALE_ARCSEC = REQUIREMENT_PTV_ARCSEC
ACTION_STICTIONS = 2.0  # action unit = this many nominal bearing stictions, referred to the motor (Fs / N)
ALPHA_SCALE = 1e-7  # rad/s^2: the sky sweep's largest field-rotation acceleration is ~7.5e-8 (measured, docs/rl.md)
OMEGA_SCALE = 1e-4  # rad/s: field-rotation rates of the sky sweep are ~1e-4 (median of 32 tracks 9.9e-5, largest
# 2.3e-4; measured, docs/rl.md), 60x below the Stribeck velocity: scaled by vs they would hide the sign in 0.016


class EnvSpec(NamedTuple):
    """Static structure of the environment (hashable: the jit key)."""

    model: Any  # jaxsim.model.Model
    ticks_per_step: int
    pre_roll_ticks: int
    episode_steps: int
    profile: str = "field"


class Scales(NamedTuple):
    """Physical units of the action, the observation and the reward (array leaves)."""

    action_torque: jnp.ndarray  # N m at the motor shaft per unit action
    error: jnp.ndarray  # rad
    velocity: jnp.ndarray  # rad/s (bearing)
    omega: jnp.ndarray  # rad/s (bearing)
    alpha: jnp.ndarray  # rad/s^2 (bearing)
    motor_velocity: jnp.ndarray  # rad/s (motor shaft)
    torque: jnp.ndarray  # N m (motor shaft)
    action_penalty: jnp.ndarray  # 1
    rms: jnp.ndarray  # rad, the reward's rms unit (2 arcsec)
    ptv: jnp.ndarray  # rad, its PtV unit (6 arcsec)
    exposure_ticks: jnp.ndarray  # N, the episode's ticks (float; a leaf, so the step is compiled once)
    episode_steps: jnp.ndarray  # its steps (float)


class Row(NamedTuple):
    """What the last tick of a step shows the observation (from `simulate.Trace`)."""

    encoder_error: jnp.ndarray  # rad
    omega_ref: jnp.ndarray  # rad/s
    alpha_ref: jnp.ndarray  # rad/s^2
    theta_ref: jnp.ndarray  # rad
    omega_motor: jnp.ndarray  # rad/s, motor shaft
    tau_classical: jnp.ndarray  # N m, motor shaft
    tau_measured: jnp.ndarray  # N m, motor shaft: the torque sensor's reading


class Judge(NamedTuple):
    """Running statistics of the cryostat error over the episode's ticks (Welford): privileged, the reward's."""

    n: jnp.ndarray  # ticks (float)
    mean: jnp.ndarray  # rad
    m2: jnp.ndarray  # rad^2, sum of squared deviations from the running mean
    max: jnp.ndarray  # rad
    min: jnp.ndarray  # rad


def initial_judge(dtype) -> Judge:
    zero = jnp.zeros((), dtype)
    return Judge(zero, zero, zero, jnp.full((), -jnp.inf, dtype), jnp.full((), jnp.inf, dtype))


def judge_update(j: Judge, x) -> Judge:
    n = j.n + 1
    d = x - j.mean
    mean = j.mean + d / n
    return Judge(n, mean, j.m2 + d * (x - mean), jnp.maximum(j.max, x), jnp.minimum(j.min, x))


def judge_stats(j: Judge) -> tuple:
    """(std about the mean, PtV) in rad (0 before the first tick)."""
    return jnp.sqrt(j.m2 / jnp.maximum(j.n, 1)), jnp.where(j.n > 0, j.max - j.min, 0.0)


def huber(x2):
    """x^2 up to x = 1, then 2x - 1 (given x^2 >= 0): the requirement's units squared inside it, linear beyond it,
    so that a scenario far outside the requirement (a saturated motor, 1000 arcsec) weighs as its excess, not its
    square, against those a compensator can bring in."""
    return jnp.where(x2 <= 1.0, x2, 2.0 * jnp.sqrt(jnp.maximum(x2, 1.0)) - 1.0)


def objective(scales: Scales, j: Judge):
    """f = huber(M2 / (N rms^2)) + huber((PtV / ptv)^2): -episode_steps f is the episode's return so far (without
    the action penalty); at the episode's end M2 / N is the cryostat error's variance about its mean."""
    _, ptv = judge_stats(j)
    return huber(j.m2 / (scales.exposure_ticks * scales.rms**2)) + huber((ptv / scales.ptv) ** 2)


class EnvState(NamedTuple):
    carry: Any  # jaxsim.simulate.Carry
    tick: jnp.ndarray  # int32, index of the next controller tick
    step: jnp.ndarray  # int32, env steps done in this episode
    row: Row
    judge: Judge  # the cryostat error's statistics over the episode so far (privileged: not observed)


class Scenario(NamedTuple):
    """One scenario's inputs (leaves may carry a leading batch axis)."""

    varying: dict  # the parameters that vary over the scenario space (campaign.scenarios.scenario_inputs)
    profile_varying: dict  # dec, ha of the preset track, rad
    key: jnp.ndarray  # sensor-noise PRNG key


class Constants(NamedTuple):
    """Shared by every scenario: the nominal parameter tree and the profile's constant parameters."""

    params: dict
    profile: dict


def default_episode_steps(ticks_per_step: int = TICKS_PER_STEP, exposure: float = EXPOSURE) -> int:
    """Decisions per default episode: `exposure` over `ticks_per_step` controller periods of the
    default campaign's configuration (micado, 1 kHz: 10 s / (5 x 1 ms) = 2000). Read from the
    configuration file, not a built model (the gymnasium registration calls it at import)."""
    from ..campaign import load_spec
    from ..config import load_config

    rate = load_config(load_spec().config).value("controller", "rate")  # Hz
    return round(exposure * rate / ticks_per_step)


def make_env_spec(model, ticks_per_step: int = TICKS_PER_STEP, pre_roll: float = PRE_ROLL,
                  exposure: float = EXPOSURE) -> EnvSpec:
    """Static spec; pre_roll and exposure in s (whole numbers of env steps / controller periods)."""
    if ticks_per_step < 1:
        raise ValueError(f"ticks_per_step must be >= 1, got {ticks_per_step}")
    pre = round(pre_roll / model.dt)
    if pre < 1 or abs(pre * model.dt - pre_roll) > 1e-9:
        raise ValueError(f"pre_roll = {pre_roll} s must be a positive whole number of controller periods ({model.dt} s)")
    step_s = ticks_per_step * model.dt
    steps = round(exposure / step_s)
    if steps < 1 or abs(steps * step_s - exposure) > 1e-9:
        raise ValueError(f"exposure = {exposure} s must be a positive whole number of env steps ({step_s:g} s)")
    return EnvSpec(model, int(ticks_per_step), int(pre), int(steps))


def make_scales(spec: EnvSpec, params: dict, error_scale_arcsec: float = ERROR_SCALE_ARCSEC,
                action_penalty: float = ACTION_PENALTY) -> Scales:
    """The units, from the nominal configuration (docs/rl.md):

    action_torque = 2 Fs / N (twice the nominal bearing stiction referred to the motor: 2 x 1700 / 4432.9 =
    0.767 N m on micado, below the motor's 2 N m; headroom for the +20 % stiction and +-10 % harmonics of the sky
    sweep's friction draws);
    error = error_scale_arcsec; velocity = Kp x error (the velocity command of one error unit);
    omega = OMEGA_SCALE; alpha = ALPHA_SCALE; motor_velocity = N OMEGA_SCALE; torque = Fs / N."""
    from ..mechanics import build_mechanics

    ratio = build_mechanics(spec.model.structure, params).ratio
    f = params["friction"]
    err = jnp.asarray(error_scale_arcsec * ARCSEC)
    return Scales(
        action_torque=ACTION_STICTIONS * f["stiction"] / ratio,
        error=err,
        velocity=params["controller"]["position_gain"] * err,
        omega=jnp.asarray(OMEGA_SCALE),
        alpha=jnp.asarray(ALPHA_SCALE),
        motor_velocity=ratio * OMEGA_SCALE,
        torque=f["stiction"] / ratio,
        action_penalty=jnp.asarray(action_penalty),
        rms=jnp.asarray(RMS_SCALE_ARCSEC * ARCSEC),
        ptv=jnp.asarray(PTV_SCALE_ARCSEC * ARCSEC),
        exposure_ticks=jnp.asarray(float(spec.episode_steps * spec.ticks_per_step)),
        episode_steps=jnp.asarray(float(spec.episode_steps)),
    )


def scenario_params(const: Constants, scenario: Scenario) -> tuple[dict, dict]:
    return merge(const.params, scenario.varying), {**const.profile, **scenario.profile_varying}


def scenario_loop(spec: EnvSpec, const: Constants, scenario: Scenario):
    """The closed loop of one scenario (built once per traced function)."""
    from ..simulate import ClosedLoop

    params, pp = scenario_params(const, scenario)
    return ClosedLoop(spec.model, params, spec.profile, pp)


def observe(scales: Scales, ratio, row: Row) -> jnp.ndarray:
    """The scaled observation (float64, clipped, non-finite -> bound) of one row."""
    theta = row.theta_ref - row.encoder_error
    x = jnp.stack([
        row.encoder_error / scales.error,
        (row.omega_ref - row.omega_motor / ratio) / scales.velocity,
        row.omega_ref / scales.omega,
        row.alpha_ref / scales.alpha,
        jnp.sin(theta),
        jnp.cos(theta),
        row.omega_motor / scales.motor_velocity,
        row.tau_classical / scales.torque,
        row.tau_measured / scales.torque,
    ])
    x = jnp.nan_to_num(x, nan=OBS_BOUND, posinf=OBS_BOUND, neginf=-OBS_BOUND)
    return jnp.clip(x, jnp.asarray(OBS_LOW, x.dtype), jnp.asarray(OBS_HIGH, x.dtype))


def reward(scales: Scales, before: Judge, after: Judge, action) -> jnp.ndarray:
    """-episode_steps (f_after - f_before) - action_penalty a^2 (`objective`; non-finite: -1e6)."""
    r = -scales.episode_steps * (objective(scales, after) - objective(scales, before)) - scales.action_penalty * action**2
    return jnp.where(jnp.isfinite(r), r, -1e6)


def advance(loop, key, carry, first_tick, tau, n_ticks: int, aligned: bool | None = None, judge: Judge | None = None):
    """`n_ticks` ticks of the closed loop `loop` (`scenario_loop`) from `carry` with the external torque
    `tau` (N m, motor shaft) held: `ClosedLoop.run`, the campaign's road, with its sensor noise and
    reference schedule.

    Returns (carry, last Row, sum of e^2 over the ticks in rad^2 (e: the encoder error), `judge` updated
    with the ticks' cryostat errors (None if `judge` is None))."""
    tau = jnp.asarray(tau, loop.dtype)
    carry, out = loop.run(key, carry, first_tick, n_ticks, record=True, tau_extra=tau, aligned=aligned)
    if n_ticks <= SEQUENTIAL_SUM_TICKS:  # a step: summed in tick order, unrolled
        s2 = jnp.zeros((), loop.dtype)
        for i in range(n_ticks):
            s2 = s2 + out.encoder_error[i] ** 2
            if judge is not None:
                judge = judge_update(judge, out.instrument_error[i])
    else:  # a long pre-roll (its sum is not used): not thousands of unrolled adds
        if judge is not None:
            raise ValueError("the judge follows env steps, not a pre-roll")
        s2 = jnp.sum(out.encoder_error**2)
    row = Row(out.encoder_error[-1], out.omega_ref[-1], out.alpha_ref[-1], out.theta_ref[-1], out.omega_motor[-1],
              out.tau_command[-1] - tau, out.tau_measured[-1])
    return carry, row, s2, judge


def reset_scenario(spec: EnvSpec, scales: Scales, const: Constants, scenario: Scenario):
    """From rest on the track: the classical loop alone for the pre-roll (one call from tick 0, on a
    reference anchor). Returns (state, observation)."""
    loop = scenario_loop(spec, const, scenario)
    carry, row, _, _ = advance(loop, scenario.key, loop.initial(), 0, 0.0, spec.pre_roll_ticks, aligned=True)
    state = EnvState(carry, jnp.asarray(spec.pre_roll_ticks, jnp.int32), jnp.zeros((), jnp.int32), row,
                     initial_judge(loop.dtype))
    return state, observe(scales, loop.ratio, row)


def env_step(spec: EnvSpec, scales: Scales, const: Constants, scenario: Scenario, state: EnvState, action):
    """One env step: `ticks_per_step` ticks with the action's torque held.

    Returns (state, observation, reward, terminated, mean e^2 over the step's ticks in rad^2)."""
    loop = scenario_loop(spec, const, scenario)
    a = jnp.clip(jnp.asarray(action, loop.dtype).reshape(()), -1.0, 1.0)
    carry, row, s2, judge = advance(loop, scenario.key, state.carry, state.tick, a * scales.action_torque,
                                    spec.ticks_per_step, judge=state.judge)
    mean_e2 = s2 / spec.ticks_per_step
    r = reward(scales, state.judge, judge, a)
    state = EnvState(carry, state.tick + spec.ticks_per_step, state.step + 1, row, judge)
    finite = jnp.isfinite(mean_e2) & jnp.all(jnp.isfinite(carry.plant.dq))
    terminated = ~finite | (jnp.abs(row.encoder_error) > RUNAWAY_ARCSEC * ARCSEC)
    return state, observe(scales, loop.ratio, row), r, terminated, mean_e2


def reset_key(spec: EnvSpec) -> EnvSpec:
    """The spec as the jit key of a reset (the fields a reset does not depend on zeroed)."""
    return spec._replace(episode_steps=0)  # the episode length does not enter the computation: one compilation


def step_key(spec: EnvSpec) -> EnvSpec:
    """The spec as the jit key of a step (the fields a step does not depend on zeroed)."""
    return spec._replace(episode_steps=0, pre_roll_ticks=0)


def batched_reset(spec: EnvSpec, scales: Scales, const: Constants, scenarios: Scenario):
    """reset_scenario over a leading scenario axis (constants shared), jitted."""
    return _batched_reset(reset_key(spec), scales, const, scenarios)


def batched_step(spec: EnvSpec, scales: Scales, const: Constants, scenarios: Scenario, states: EnvState, actions):
    """env_step over a leading scenario axis, jitted; observations come back float32, rewards float64."""
    return _batched_step(step_key(spec), scales, const, scenarios, states, actions)


def select_reset(spec: EnvSpec, scales: Scales, const: Constants, scenarios: Scenario, states: EnvState, mask):
    """Lanes where `mask` is True restart (pre-roll) on `scenarios`; the others keep `states`."""
    return _select_reset(reset_key(spec), scales, const, scenarios, states, mask)


@partial(jax.jit, static_argnames=("spec",))
def _batched_reset(spec: EnvSpec, scales: Scales, const: Constants, scenarios: Scenario):
    return jax.vmap(lambda s: reset_scenario(spec, scales, const, s))(scenarios)


@partial(jax.jit, static_argnames=("spec",))
def _batched_step(spec: EnvSpec, scales: Scales, const: Constants, scenarios: Scenario, states: EnvState, actions):
    st, obs, r, term, e2 = jax.vmap(lambda s, x, a: env_step(spec, scales, const, s, x, a))(scenarios, states, actions)
    return st, obs.astype(jnp.float32), r, term, e2


@partial(jax.jit, static_argnames=("spec",))
def _select_reset(spec: EnvSpec, scales: Scales, const: Constants, scenarios: Scenario, states: EnvState, mask):
    fresh, obs = jax.vmap(lambda s: reset_scenario(spec, scales, const, s))(scenarios)

    def pick(new, old):
        m = mask.reshape(mask.shape + (1,) * (new.ndim - 1))
        return jnp.where(m, new, old)

    return jax.tree_util.tree_map(pick, fresh, states), obs.astype(jnp.float32)
