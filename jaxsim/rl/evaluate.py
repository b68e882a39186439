"""Held-out evaluation of compensators: batched JAX (vmap over scenarios, lax.scan over decisions).

Each scenario runs as a campaign scenario does (jaxsim.campaign.runner): from rest on its preset
track, `pre_roll` s (default the campaign's 10 s) whose errors are not counted, then the
`exposure` (120 s) over which the requirement is judged, as the campaign judges it
(jaxsim.campaign.layout.JUDGED_ON): the cryostat error, the preset track minus the cryostat's angle
against the ground, support twist included; its rms about the exposure mean and its PtV
(jaxsim.simulate.Summary's "cryostat" moments, restarted at the exposure's start). Compensators:

- "classical": the cascaded controller alone (compensation "none");
- "lugre": the same with the model-based LuGre compensation (`make_model(..., compensation="lugre")`),
  its friction model the configuration's nominal one, as a compensator identified once would have;
- "lugre_exact" (`exact`): the oracle bound, the LuGre compensation with each scenario's own LuGre
  levels (`jaxsim.rl.scenarios.exact_compensator`: what it still does not know is the angle harmonics,
  the fine-scale field, the drift and the step);
- a learned policy: the classical controller plus the policy's torque, decided every
  `ticks_per_step` ticks from the environment's observation (jaxsim.rl.core.observe), engaged
  from the policy's training pre-roll on (10 s by default, the campaign's: the state the environment
  hands it first); before that the classical loop runs alone, as in the environment.

A scenario passes with: finite, no tick at the motor's torque limit, rms <= 2 arcsec, PtV <= 6 arcsec
(the campaign's `passed`, whose zenith/altitude flags exclude the scenario beforehand here).
"""

from __future__ import annotations

import dataclasses
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from .. import ARCSEC
from ..campaign.layout import JUDGED_ON
from ..metrics import REQUIREMENT_PTV_ARCSEC, REQUIREMENT_RMS_ARCSEC
from ..simulate import moments_stats
from . import core
from .policies import Policy, apply_policy

SEGMENT_MAX = 2000  # decisions per jitted call at most (progress granularity)


@dataclasses.dataclass
class Compensator:
    name: str
    compensation: str = "none"  # the controller's model-based compensation
    policy: Policy | None = None
    exact: bool = False  # the LuGre compensation with each scenario's own levels (the oracle bound)

    @property
    def ticks_per_step(self) -> int:
        return int(self.policy.meta.get("env", {}).get("ticks_per_step", core.TICKS_PER_STEP)) if self.policy else 0

    @property
    def engage(self) -> float:
        return float(self.policy.meta.get("env", {}).get("pre_roll", core.PRE_ROLL)) if self.policy else 0.0


@dataclasses.dataclass
class Metrics:
    rms: np.ndarray  # (n,) arcsec, the cryostat error's rms about its exposure mean (the requirement's)
    ptv: np.ndarray  # (n,) arcsec, its peak-to-valley
    encoder_rms: np.ndarray  # (n,) arcsec, rms of theta_ref - band encoder (what the loop sees), for reference
    passed: np.ndarray  # (n,) bool
    finite: np.ndarray  # (n,) bool
    saturated: np.ndarray  # (n,) bool
    action_rms: np.ndarray  # (n,) rms of the action over the engaged decisions (1 = action_torque)


def _initial(spec, const, scenario):
    loop = core.scenario_loop(spec, const, scenario)
    carry = loop.initial()
    zero = jnp.zeros((), loop.dtype)
    return core.EnvState(carry, jnp.zeros((), jnp.int32), jnp.zeros((), jnp.int32), core.Row(*([zero] * len(core.Row._fields))),
                         core.initial_judge(loop.dtype))


@partial(jax.jit, static_argnames=("spec",))
def initial_states(spec, const, scenarios):
    return jax.vmap(lambda s: _initial(spec, const, s))(scenarios)


@partial(jax.jit, static_argnames=("spec", "activation", "output", "n"))
def run_segment(spec, scales, const, scenarios, states, layers, activation, output, n, engage, pre):
    """`n` decisions of every scenario; returns (states, sum of a^2 per scenario over the engaged decisions).

    Decision d (counted from t = 0 in `EnvState.step`) is the policy's from d >= `engage` on (else action 0;
    no policy: `layers` empty); the error statistics restart before decision `pre` (the exposure's start).
    Both are traced, so one compilation serves every phase."""
    from ..simulate import initial_summary

    def one(s, st):
        loop = core.scenario_loop(spec, const, s)
        dtype = loop.dtype
        fresh = initial_summary(dtype)

        def body(st, _):
            restart = st.step == pre
            summary = jax.tree_util.tree_map(lambda f, old: jnp.where(restart, f, old), fresh, st.carry.summary)
            st = st._replace(carry=st.carry._replace(summary=summary))
            if layers:
                # the float32 observation the environment hands an agent, in float64
                obs = core.observe(scales, loop.ratio, st.row).astype(jnp.float32).astype(dtype)
                a = apply_policy(layers, activation, output, obs).astype(jnp.float32).astype(dtype)  # float32 action
                a = jnp.where(st.step >= engage, a, 0.0)
            else:
                a = jnp.zeros((), dtype)
            carry, row, _, _ = core.advance(loop, s.key, st.carry, st.tick, a * scales.action_torque,
                                            spec.ticks_per_step)
            return st._replace(carry=carry, tick=st.tick + spec.ticks_per_step, step=st.step + 1, row=row), a * a

        st, a2 = jax.lax.scan(body, st, None, length=n)
        return st, jnp.sum(a2)

    return jax.vmap(one)(scenarios, states)


def _segments(total: int) -> list[int]:
    """Decisions per jitted call: full segments of at most SEGMENT_MAX, then the rest (<= 2 compilations)."""
    seg = min(total, SEGMENT_MAX)
    out = [seg] * (total // seg)
    if total % seg:
        out.append(total % seg)
    return out


def _lane_sharding(n: int):
    devices = jax.local_devices()
    if len(devices) < 2 or n % len(devices):
        return None
    from jax.sharding import Mesh, NamedSharding, PartitionSpec

    return NamedSharding(Mesh(np.array(devices), ("lanes",)), PartitionSpec("lanes"))


def evaluate_compensator(comp: Compensator, scenario_sets: dict, ids: np.ndarray, pre_roll: float, exposure: float,
                         lanes: int = 1024, progress=None, scales_kwargs: dict | None = None) -> Metrics:
    """Metrics of `comp` on plan rows `ids` of the held-out set (scenario_sets[compensation])."""
    ss = scenario_sets[comp.compensation]
    k = comp.ticks_per_step or core.TICKS_PER_STEP
    spec = core.make_env_spec(ss.model, k, pre_roll, exposure)
    env = (comp.policy.meta.get("env", {}) if comp.policy else {})
    scales = core.make_scales(spec, ss.constants.params,
                              env.get("error_scale_arcsec", core.ERROR_SCALE_ARCSEC),
                              env.get("action_penalty", core.ACTION_PENALTY))
    dt_step = k * ss.model.dt
    pre = spec.pre_roll_ticks // k
    if spec.pre_roll_ticks % k:
        raise ValueError(f"pre_roll {pre_roll} s is not a whole number of {comp.name}'s decisions ({dt_step:g} s)")
    engage = round(comp.engage / dt_step) if comp.policy else pre
    if comp.policy and not 0 < engage <= pre:
        raise ValueError(f"{comp.name} engages at {comp.engage} s: the evaluation's pre-roll ({pre_roll} s) must be "
                         "at least that")
    segments = _segments(pre + spec.episode_steps)
    layers = comp.policy.layers if comp.policy else ()
    act = comp.policy.activation if comp.policy else "tanh"
    out = comp.policy.output if comp.policy else "tanh"
    results = []
    for start in range(0, len(ids), lanes):
        block = np.asarray(ids[start:start + lanes])
        pad = lanes - len(block) if len(ids) > lanes else 0
        rows = np.concatenate([block, np.full(pad, block[0])]) if pad else block
        scen = ss.inputs(rows, exact=comp.exact)
        sharding = _lane_sharding(len(rows))
        if sharding is not None:  # several JAX devices (XLA_FLAGS=--xla_force_host_platform_device_count=2)
            scen = jax.device_put(scen, sharding)
        states = initial_states(core.step_key(spec), ss.constants, scen)
        a2 = jnp.zeros(len(rows))
        for n in segments:
            states, s = run_segment(core.step_key(spec), scales, ss.constants, scen, states, layers, act, out, n,
                                    np.int32(engage), np.int32(pre))
            a2 = a2 + s
            if progress:
                jax.block_until_ready(a2)
                progress(len(block) * n / sum(segments))
        summ = jax.device_get(states.carry.summary)
        judged = moments_stats(summ.signals[JUDGED_ON], summ.n)
        n_act = pre + spec.episode_steps - engage if comp.policy else 1
        results.append({
            "sum2": np.asarray(summ.sum_error2)[:len(block)], "n": np.asarray(summ.n)[:len(block)],
            "std": judged["std"][:len(block)], "ptv": judged["ptv"][:len(block)],
            "finite": np.asarray(summ.finite)[:len(block)], "sat": np.asarray(summ.n_saturated)[:len(block)] > 0,
            "a": np.sqrt(np.asarray(a2)[:len(block)] / n_act)})
    cat = {k: np.concatenate([r[k] for r in results]) for k in results[0]}
    with np.errstate(invalid="ignore"):
        encoder_rms = np.sqrt(cat["sum2"] / np.maximum(cat["n"], 1)) / ARCSEC
        rms, ptv = cat["std"] / ARCSEC, cat["ptv"] / ARCSEC
    finite = cat["finite"] & np.isfinite(rms) & np.isfinite(ptv)
    passed = finite & ~cat["sat"] & (rms <= REQUIREMENT_RMS_ARCSEC) & (ptv <= REQUIREMENT_PTV_ARCSEC)
    return Metrics(rms, ptv, encoder_rms, passed, finite, cat["sat"], cat["a"])


@partial(jax.jit, static_argnames=("spec", "activation", "output"))
def _episode_returns(spec, scales, const, scenarios, layers, activation, output):
    def one(s):
        st, _ = core.reset_scenario(spec, scales, const, s)
        loop = core.scenario_loop(spec, const, s)

        def body(st, _):
            obs = core.observe(scales, loop.ratio, st.row).astype(jnp.float32).astype(st.row.omega_ref.dtype)
            a = apply_policy(layers, activation, output, obs).astype(jnp.float32).astype(obs.dtype)
            carry, row, _, judge = core.advance(loop, s.key, st.carry, st.tick, a * scales.action_torque,
                                                spec.ticks_per_step, judge=st.judge)
            r = core.reward(scales, st.judge, judge, a)
            return core.EnvState(carry, st.tick + spec.ticks_per_step, st.step + 1, row, judge), r

        _, r = jax.lax.scan(body, st, None, length=spec.episode_steps)
        return jnp.sum(r)

    return jax.vmap(one)(scenarios)


def episode_returns(policy: Policy, scenario_set, ids, env: dict | None = None) -> np.ndarray:
    """Undiscounted return of one environment episode per scenario (rows `ids` of `scenario_set`), the policy
    acting on the environment's float32 observation (batched)."""
    env = {**policy.meta.get("env", {}), **(env or {})}
    spec = core.make_env_spec(scenario_set.model, env.get("ticks_per_step", core.TICKS_PER_STEP),
                              env.get("pre_roll", core.PRE_ROLL), env.get("exposure", core.EXPOSURE))
    scales = core.make_scales(spec, scenario_set.constants.params, env.get("error_scale_arcsec", core.ERROR_SCALE_ARCSEC),
                              env.get("action_penalty", core.ACTION_PENALTY))
    return np.asarray(_episode_returns(spec, scales, scenario_set.constants, scenario_set.inputs(ids), policy.layers,
                                       policy.activation, policy.output))
