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
- observation: OBSERVATION (jaxsim.rl.episode), each quantity divided by its scale, clipped to +-OBS_BOUND;
- reward of a step: -(mean over its ticks of e^2) / error_scale^2 - action_penalty a^2,
  e = theta_ref - band encoder reading (the requirement's error).
"""

from __future__ import annotations

from functools import partial
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .. import ARCSEC
from ..params import merge
from .episode import EXPOSURE, OBSERVATION, PRE_ROLL, TICKS_PER_STEP  # noqa: F401 - the defaults, re-exported

OBS_BOUND = 10.0  # scaled quantities are clipped to +-OBS_BOUND (sin/cos lie in [-1, 1])
OBS_LOW = np.array([-OBS_BOUND] * 4 + [-1.0, -1.0] + [-OBS_BOUND] * 2, np.float32)
OBS_HIGH = -OBS_LOW
SEQUENTIAL_SUM_TICKS = 16  # advance sums e^2 tick by tick (unrolled) up to this many ticks (a step: 5)
RUNAWAY_ARCSEC = 3600.0  # |e| beyond this (1 deg), or a non-finite state, terminates the episode

# Defaults (docs/rl.md explains each choice)
ERROR_SCALE_ARCSEC = 0.05  # reward and position-error unit (5x the 0.01 arcsec sensor-noise floor)
ACTION_PENALTY = 0.01  # weight of a^2 in the reward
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


class Row(NamedTuple):
    """What the last tick of a step shows the observation (from `simulate.Trace`)."""

    encoder_error: jnp.ndarray  # rad
    omega_ref: jnp.ndarray  # rad/s
    alpha_ref: jnp.ndarray  # rad/s^2
    theta_ref: jnp.ndarray  # rad
    omega_motor: jnp.ndarray  # rad/s, motor shaft
    tau_classical: jnp.ndarray  # N m, motor shaft


class EnvState(NamedTuple):
    carry: Any  # jaxsim.simulate.Carry
    tick: jnp.ndarray  # int32, index of the next controller tick
    step: jnp.ndarray  # int32, env steps done in this episode
    row: Row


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
    ])
    x = jnp.nan_to_num(x, nan=OBS_BOUND, posinf=OBS_BOUND, neginf=-OBS_BOUND)
    return jnp.clip(x, jnp.asarray(OBS_LOW, x.dtype), jnp.asarray(OBS_HIGH, x.dtype))


def reward(scales: Scales, mean_error2, action) -> jnp.ndarray:
    """-(mean e^2 over the step's ticks) / error_scale^2 - action_penalty a^2 (non-finite: -1e6)."""
    r = -mean_error2 / scales.error**2 - scales.action_penalty * action**2
    return jnp.where(jnp.isfinite(r), r, -1e6)


def advance(loop, key, carry, first_tick, tau, n_ticks: int, aligned: bool | None = None):
    """`n_ticks` ticks of the closed loop `loop` (`scenario_loop`) from `carry` with the external torque
    `tau` (N m, motor shaft) held: `ClosedLoop.run`, the campaign's road, with its sensor noise and
    reference schedule.

    Returns (carry, last Row, sum of e^2 over the ticks in rad^2)."""
    tau = jnp.asarray(tau, loop.dtype)
    carry, out = loop.run(key, carry, first_tick, n_ticks, record=True, tau_extra=tau, aligned=aligned)
    if n_ticks <= SEQUENTIAL_SUM_TICKS:  # a step: summed in tick order, unrolled
        s2 = jnp.zeros((), loop.dtype)
        for i in range(n_ticks):
            s2 = s2 + out.encoder_error[i] ** 2
    else:  # a long pre-roll (its sum is not used): not thousands of unrolled adds
        s2 = jnp.sum(out.encoder_error**2)
    row = Row(out.encoder_error[-1], out.omega_ref[-1], out.alpha_ref[-1], out.theta_ref[-1], out.omega_motor[-1],
              out.tau_command[-1] - tau)
    return carry, row, s2


def reset_scenario(spec: EnvSpec, scales: Scales, const: Constants, scenario: Scenario):
    """From rest on the track: the classical loop alone for the pre-roll (one call from tick 0, on a
    reference anchor). Returns (state, observation)."""
    loop = scenario_loop(spec, const, scenario)
    carry, row, _ = advance(loop, scenario.key, loop.initial(), 0, 0.0, spec.pre_roll_ticks, aligned=True)
    state = EnvState(carry, jnp.asarray(spec.pre_roll_ticks, jnp.int32), jnp.zeros((), jnp.int32), row)
    return state, observe(scales, loop.ratio, row)


def env_step(spec: EnvSpec, scales: Scales, const: Constants, scenario: Scenario, state: EnvState, action):
    """One env step: `ticks_per_step` ticks with the action's torque held.

    Returns (state, observation, reward, terminated, mean e^2 over the step's ticks in rad^2)."""
    loop = scenario_loop(spec, const, scenario)
    a = jnp.clip(jnp.asarray(action, loop.dtype).reshape(()), -1.0, 1.0)
    carry, row, s2 = advance(loop, scenario.key, state.carry, state.tick, a * scales.action_torque,
                             spec.ticks_per_step)
    mean_e2 = s2 / spec.ticks_per_step
    state = EnvState(carry, state.tick + spec.ticks_per_step, state.step + 1, row)
    finite = jnp.isfinite(mean_e2) & jnp.all(jnp.isfinite(carry.plant.dq))
    terminated = ~finite | (jnp.abs(row.encoder_error) > RUNAWAY_ARCSEC * ARCSEC)
    return state, observe(scales, loop.ratio, row), reward(scales, mean_e2, a), terminated, mean_e2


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
