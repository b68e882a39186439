"""A compensator trained by gradient descent *through* the differentiable plant (optax).

The policy is the small MLP of jaxsim.rl.policies (9 -> 32 -> 32 -> 1, tanh, last layer
initialised x0.01 so the untrained compensator adds ~0). The loss is the environment's negative
mean reward over whole episodes of a batch of training scenarios (jaxsim.rl.core.reward: the
requirement's figures of the cryostat error, a privileged signal the policy does not observe),

    loss = mean over scenarios and steps of [ episode_steps (f_after - f_before) + action_penalty a^2 ],

computed by the same pure functions the environment steps with (jaxsim.rl.core.advance and
observe), unrolled with `lax.scan` (one `jax.checkpoint` per decision, so memory stays at one
state per decision) and differentiated with `jax.value_and_grad`, truncated: the episode is cut
into windows of WINDOW decisions and no gradient flows into a window's start state (through whole
episodes the gradient of the stick-slip loop explodes). Surrogate for the gradient: the
encoder and motor-encoder quantisation are switched off in training (rounding is piecewise
constant: its derivative is zero and would cut every path from the action to the measured error;
the resolutions are 3.6e-9 rad and 2^-20 turn, far below the 0.01 arcsec sensor noise that stays).
Evaluation (`derot compensators`) runs the unmodified plant. Adam with the global gradient norm
clipped to 1; every iteration a fresh batch of training scenarios (seed `scenario_seed`, default 1)
drawn with the training seed.
"""

from __future__ import annotations

import csv
import time
from functools import cache, partial
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from . import core
from .episode import DIFFSIM_BATCH, DIFFSIM_LEARNING_RATE
from .policies import Policy, apply_policy, init_mlp
from .scenarios import TRAIN_SCENARIOS, TRAIN_SEED, ScenarioSet, training_spec

WINDOW = 40  # decisions (0.2 s) per truncated-backpropagation window: the gradient through the stick-slip
# closed loop grows without bound over whole episodes (measured: global norm 1e74 after 5 Adam steps at 1000)
VALIDATION = 64  # fixed training-set scenarios of the early stopping (their median return)
VALIDATION_SEED = 12345  # generator choosing them
LOSSES = ("reward", "log")
LOG_FLOOR = (0.05 / 2.0) ** 2  # the "log" loss's floor of f: 0.05 arcsec rms (5x the encoder noise) in 2-arcsec units
ACTIVATION = "tanh"
OUTPUT = "tanh"


def without_quantisation(params: dict) -> dict:
    sensors = dict(params["sensors"])
    sensors["encoder_resolution"] = jnp.zeros_like(sensors["encoder_resolution"])
    sensors["motor_encoder_counts"] = jnp.zeros_like(sensors["motor_encoder_counts"])
    return {**params, "sensors": sensors}


def masked(layers, mask):
    """The layers with the first layer's rows of unused observation columns zeroed."""
    (w0, b0), *rest = layers
    return ((w0 * mask[:, None].astype(w0.dtype), b0), *rest)


def episode_loss(spec, scales, const, layers, scenario, state, n_steps: int, window_steps: int, loss: str = "reward"):
    """The loss of one scenario over `n_steps` decisions from `state`, the policy acting: "reward", -(mean reward);
    "log", log(LOG_FLOOR + f_T) - log(LOG_FLOOR) + action_penalty mean(a^2), f_T the episode's requirement
    objective (jaxsim.rl.core.objective), each window contributing its change of log(LOG_FLOOR + f)."""
    loop = core.scenario_loop(spec, const, scenario)

    @jax.checkpoint
    def body(st, _):
        a = apply_policy(layers, ACTIVATION, OUTPUT, core.observe(scales, loop.ratio, st.row))
        carry, row, _, judge = core.advance(loop, scenario.key, st.carry, st.tick, a * scales.action_torque,
                                            spec.ticks_per_step, judge=st.judge)
        r = core.reward(scales, st.judge, judge, a)
        return core.EnvState(carry, st.tick + spec.ticks_per_step, st.step + 1, row, judge), (r, a * a)

    def window(st, _):  # truncated backpropagation: no gradient flows into a window's start state
        start = jax.lax.stop_gradient(st)
        end, (r, a2) = jax.lax.scan(body, start, None, length=window_steps)
        if loss == "log":
            out = (jnp.log(LOG_FLOOR + core.objective(scales, end.judge))
                   - jnp.log(LOG_FLOOR + core.objective(scales, start.judge))
                   + scales.action_penalty * jnp.sum(a2) / n_steps)
        else:
            out = -jnp.sum(r) / n_steps
        return end, out

    if n_steps % window_steps:
        raise ValueError(f"the episode's {n_steps} steps are not a whole number of {window_steps}-step windows")
    _, parts = jax.lax.scan(window, state, None, length=n_steps // window_steps)
    return jnp.sum(parts)


@partial(jax.jit, static_argnames=("spec", "n_steps", "window_steps", "loss"))
def batch_loss(spec, scales, const, layers, scenarios, states, n_steps, window_steps, loss="reward"):
    return jnp.mean(jax.vmap(lambda s, st: episode_loss(spec, scales, const, layers, s, st, n_steps, window_steps,
                                                        loss))(scenarios, states))


@partial(jax.jit, static_argnames=("spec", "n_steps", "window_steps", "optimizer", "loss_kind"))
def _update(spec, scales, const, layers, opt_state, scenarios, states, mask, n_steps, window_steps, optimizer,
            loss_kind):
    import optax

    loss, grads = jax.value_and_grad(lambda p: batch_loss(spec, scales, const, masked(p, mask), scenarios, states,
                                                          n_steps, window_steps, loss_kind))(layers)
    updates, opt_state = optimizer.update(grads, opt_state, layers)
    return optax.apply_updates(layers, updates), opt_state, loss, optax.tree.norm(grads)


@cache
def _optimizer(learning_rate: float, iterations: int):
    """Adam, cosine-decayed learning rate, global norm clipped to 1. One object per (rate, length): the jitted
    update is keyed on it (a new chain would recompile)."""
    import optax

    schedule = optax.cosine_decay_schedule(learning_rate, max(1, iterations), alpha=0.05)
    return optax.chain(optax.clip_by_global_norm(1.0), optax.adam(schedule))


def train_diffsim(iterations: int, seed: int = 0, batch: int = DIFFSIM_BATCH,
                  learning_rate: float = DIFFSIM_LEARNING_RATE,
                  hidden: tuple[int, ...] = (32, 32), window: int = WINDOW, inputs: tuple[str, ...] | None = None,
                  env_kwargs: dict | None = None, log_csv=None, validate_every: int = 0, validation: int = VALIDATION,
                  progress: bool = True, command: str = "", loss: str = "reward") -> Policy:
    """Train for `iterations` Adam steps; returns the Policy (its meta records the environment and the run).

    With `validate_every` > 0 the policy's environment return (the real plant, quantisation on) is
    measured every that many iterations (and at the start and the end) on `validation` fixed
    training-set scenarios, and the best policy is returned (early stopping on that set). `loss`: "reward" (the
    environment's mean reward) or "log" (`episode_loss`: every scenario counts by its relative change, so that
    dithering on the easy sky weighs as much as a gain where the classical loop fails)."""
    if loss not in LOSSES:
        raise ValueError(f"loss must be one of {LOSSES}, got {loss!r}")
    from tqdm import tqdm

    from .evaluate import episode_returns

    env = {"ticks_per_step": core.TICKS_PER_STEP, "pre_roll": core.PRE_ROLL, "exposure": core.EXPOSURE,
           "error_scale_arcsec": core.ERROR_SCALE_ARCSEC, "action_penalty": core.ACTION_PENALTY,
           "compensation": "none", "scenario_seed": TRAIN_SEED, "n_scenarios": TRAIN_SCENARIOS, "campaign": None}
    env.update(env_kwargs or {})
    ss = ScenarioSet(training_spec(env["campaign"], env["scenario_seed"], env["n_scenarios"], env["compensation"],
                                   env["pre_roll"], env["exposure"]))
    spec = core.make_env_spec(ss.model, env["ticks_per_step"], env["pre_roll"], env["exposure"])
    scales = core.make_scales(spec, ss.constants.params, env["error_scale_arcsec"], env["action_penalty"])
    const = core.Constants(without_quantisation(ss.constants.params), ss.constants.profile)
    names = [o[0] for o in core.OBSERVATION]
    inputs = tuple(inputs) if inputs is not None else tuple(names)
    bad = sorted(set(inputs) - set(names))
    if bad:
        raise ValueError(f"unknown observation column '{bad[0]}' (columns: {', '.join(names)})")
    mask = jnp.asarray([n in inputs for n in names], jnp.float64)
    layers = masked(init_mlp(jax.random.PRNGKey(seed), (len(names), *hidden, 1)), mask)
    optimizer = _optimizer(float(learning_rate), int(iterations))
    opt_state = optimizer.init(layers)
    rng = np.random.default_rng(seed)
    writer = None
    if log_csv is not None:
        Path(log_csv).parent.mkdir(parents=True, exist_ok=True)
        fh = open(log_csv, "w", newline="")  # noqa: SIM115 (closed below)
        writer = csv.writer(fh)
        writer.writerow(["iteration", "loss", "grad_norm", "wall_s", "validation_return"])
    t0 = time.perf_counter()
    history = []
    val_ids = np.random.default_rng(VALIDATION_SEED).choice(ss.ids, min(validation, len(ss.ids)), replace=False)
    best = (-np.inf, layers, 0)
    val_history = []

    def validate(it):
        nonlocal best
        pol = Policy(masked(layers, mask), ACTIVATION, OUTPUT, {"env": env})
        # The median: the mean is the few scenarios far outside the requirement (a saturated motor, hundreds of
        # arcsec), which no compensator brings in and whose returns swing with any change of the loop.
        r = float(np.median(episode_returns(pol, ss, val_ids)))
        val_history.append([it, r])
        if r > best[0]:
            best = (r, layers, it)
        return r

    bar = tqdm(range(iterations), desc="diffsim", unit="it", disable=not progress)
    try:
        if validate_every:
            validate(0)
        for it in bar:
            scen = ss.inputs(rng.choice(ss.ids, batch))
            states, _ = core.batched_reset(spec, scales, const, scen)
            layers, opt_state, value, gnorm = _update(spec, scales, const, layers, opt_state, scen, states, mask,
                                                      spec.episode_steps, window, optimizer, loss)
            value, gnorm = float(value), float(gnorm)
            history.append(value)
            bar.set_postfix(loss=f"{value:.4g}", grad=f"{gnorm:.3g}")
            val = ""
            if validate_every and ((it + 1) % validate_every == 0 or it + 1 == iterations):
                val = validate(it + 1)
                bar.set_postfix(loss=f"{value:.4g}", grad=f"{gnorm:.3g}", val=f"{val:.4g}")
            if writer:
                writer.writerow([it, value, gnorm, round(time.perf_counter() - t0, 3), val])
                fh.flush()
    finally:
        bar.close()
        if writer:
            fh.close()
    if validate_every:
        layers = best[1]
    meta = {"algo": "diffsim", "env": env, "command": command,
            "training": {"iterations": iterations, "seed": seed, "batch": batch, "learning_rate": learning_rate,
                         "hidden": list(hidden), "window": window, "inputs": list(inputs), "loss": loss,
                         "final_loss": history[-1] if history else None,
                         "first_loss": history[0] if history else None,
                         "wall_s": round(time.perf_counter() - t0, 1),
                         "validation": {"scenarios": len(val_ids), "seed": VALIDATION_SEED, "every": validate_every,
                                        "returns": val_history, "best_iteration": best[2]} if validate_every else None}}
    return Policy(jax.tree_util.tree_map(lambda x: np.asarray(x), masked(layers, mask)), ACTIVATION, OUTPUT, meta)
