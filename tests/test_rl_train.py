"""Training: `derot rl train` (SB3 and diffsim) runs, the SB3 actors convert to JAX exactly, and
diffsim's gradient is the derivative of its loss (finite differences) and its training step descends along it."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxsim.cli import main
from jaxsim.rl import core
from jaxsim.rl.diffsim import WINDOW, _optimizer, _update, batch_loss, without_quantisation
from jaxsim.rl.episode import DIFFSIM_LEARNING_RATE
from jaxsim.rl.policies import apply_policy, init_mlp, load_policy
from jaxsim.rl.scenarios import ScenarioSet, training_spec


@pytest.mark.parametrize("algo", ["ppo", "sac", "td3"])
def test_sb3_training_command_writes_model_log_checkpoints(tmp_path, algo):
    out = tmp_path / f"{algo}.zip"
    assert main(["rl", "train", "--algo", algo, "--steps", "64", "--envs", "2", "--seed", "0", "--out", str(out),
                 "--exposure", "0.1", "--quiet"]) == 0
    assert out.exists() and (tmp_path / f"{algo}.csv").exists()
    assert list((tmp_path / f"{algo}_ckpt").glob("*.zip"))
    meta = json.loads((tmp_path / f"{algo}.json").read_text())
    assert meta["algo"] == algo and meta["env"]["scenario_seed"] == 1 and meta["env"]["exposure"] == 0.1
    # the JAX actor used by `derot compensators` is the SB3 model's deterministic action
    from stable_baselines3 import PPO, SAC, TD3

    model = {"ppo": PPO, "sac": SAC, "td3": TD3}[algo].load(str(out), device="cpu")
    policy = load_policy(out)
    obs = np.random.default_rng(0).uniform(-3, 3, (64, 9)).astype(np.float32)
    obs[:, 4:6] = np.clip(obs[:, 4:6], -1, 1)
    expected, _ = model.predict(obs, deterministic=True)
    got = np.asarray(apply_policy(policy.layers, policy.activation, policy.output, obs.astype(np.float64)))
    np.testing.assert_allclose(got, expected[:, 0], atol=2e-6)


def test_training_refuses_the_held_out_seed(capsys):
    assert main(["rl", "train", "--algo", "diffsim", "--steps", "1", "--out", "x.npz", "--scenario-seed", "0"]) == 2
    assert "held-out" in capsys.readouterr().err


# One 40-step window (0.2 s) after the classical pre-roll: the truncated backpropagation is then the exact gradient.
# The environment, batch, optimizer and loss are the training command's below (--envs 2 --exposure 0.2 --steps 2
# --loss log), so that the command finds the training step compiled here (each compilation of the gradient through
# the closed loop costs ~1.5 min on 2 cores).
SHORT = {"pre_roll": core.PRE_ROLL, "exposure": 0.2}
ITERATIONS, BATCH = 2, 2


@pytest.fixture(scope="module")
def short_batch():
    ss = ScenarioSet(training_spec(pre_roll=SHORT["pre_roll"], exposure=SHORT["exposure"]))
    spec = core.make_env_spec(ss.model, core.TICKS_PER_STEP, SHORT["pre_roll"], SHORT["exposure"])
    scales = core.make_scales(spec, ss.constants.params, core.ERROR_SCALE_ARCSEC, core.ACTION_PENALTY)
    const = core.Constants(without_quantisation(ss.constants.params), ss.constants.profile)
    scen = ss.inputs(np.random.default_rng(7).choice(ss.ids, BATCH, replace=False))
    states, _ = core.batched_reset(spec, scales, const, scen)
    return spec, scales, const, scen, states


@pytest.mark.parametrize("loss", ["log"])  # the command's below (the reward: jaxsim.rl.core, tests/test_env.py)
def test_diffsim_gradient_is_the_derivative_of_its_loss_and_training_steps_down_it(short_batch, loss):
    """Oracle: central finite differences of the same loss along a random direction of the weights (float64; one
    window, so no truncation); a sign error or a gradient lost in the closed loop would fail it. The gradient is
    the one the training step (`_update`: masked layers, clipped Adam) computes: after a first step from zero,
    Adam's first moment is (1 - b1) x the clipped gradient."""
    import optax

    spec, scales, const, scen, states = short_batch
    n = spec.episode_steps
    assert n == WINDOW

    def f(p):
        return batch_loss(spec, scales, const, p, scen, states, n, WINDOW, loss)

    layers = init_mlp(jax.random.PRNGKey(0), (len(core.OBSERVATION), 32, 32, 1))
    layers = jax.tree_util.tree_map(lambda x: x * 30.0 if x.shape[-1] == 1 else x, layers)  # acts: not ~0
    b1, lr = 0.9, DIFFSIM_LEARNING_RATE  # optax.adam's default b1; the cosine schedule's first rate
    optimizer = _optimizer(DIFFSIM_LEARNING_RATE, ITERATIONS)  # the training command's
    mask = jnp.ones(len(core.OBSERVATION))
    stepped, opt_state, value, norm = _update(spec, scales, const, layers, optimizer.init(layers), scen, states, mask,
                                              n, WINDOW, optimizer, loss)
    adam = next(s for s in jax.tree_util.tree_leaves(opt_state, is_leaf=lambda x: isinstance(x, optax.ScaleByAdamState))
                if isinstance(s, optax.ScaleByAdamState))
    clipped = jax.tree_util.tree_map(lambda m: m / (1.0 - b1), adam.mu)  # Adam's mean undone
    assert float(value) == pytest.approx(float(f(layers)), rel=1e-12)  # the step evaluates the same loss
    # the clip: to unit norm above it (`norm` is the step's unclipped norm; the finite differences below check it)
    assert float(optax.tree.norm(clipped)) == pytest.approx(min(float(norm), 1.0), rel=1e-9)
    g = jax.tree_util.tree_map(lambda c: c * max(float(norm), 1.0), clipped)
    flat_g = jnp.concatenate([x.ravel() for x in jax.tree_util.tree_leaves(g)])

    leaves, tree = jax.tree_util.tree_flatten(layers)
    keys = jax.random.split(jax.random.PRNGKey(1), len(leaves))
    v = jax.tree_util.tree_unflatten(tree, [jax.random.normal(k, x.shape) for k, x in zip(keys, leaves, strict=True)])
    directional = sum(float(jnp.vdot(a, b))
                      for a, b in zip(jax.tree_util.tree_leaves(g), jax.tree_util.tree_leaves(v), strict=True))

    def central(eps):
        shifted = [f(jax.tree_util.tree_map(lambda x, d, s=s: x + s * eps * d, layers, v)) for s in (1, -1)]
        return float(shifted[0] - shifted[1]) / (2 * eps)

    # The stick-slip transitions are steep: the difference quotient converges only below eps ~1e-8 (measured on a
    # reward-loss batch: 15 % off at 1e-7, 0.2 % at 1e-8, 2e-5 at 1e-9); float64 round-off stays below 1e-5 there.
    coarse, fine = central(1e-7), central(1e-9)
    assert abs(fine - directional) < abs(coarse - directional)
    assert directional == pytest.approx(fine, rel=2e-4), (directional, fine, coarse)

    # The step's first move is a descent direction: Adam's first step is -lr sign(g) elementwise, so its inner
    # product with g is -lr |g|_1.
    move = jnp.concatenate([(b - a).ravel() for a, b in zip(jax.tree_util.tree_leaves(layers),
                                                             jax.tree_util.tree_leaves(stepped), strict=True)])
    assert float(jnp.vdot(move, flat_g)) == pytest.approx(-lr * float(jnp.sum(jnp.abs(flat_g))), rel=1e-3)


def test_diffsim_training_runs_and_records_its_run(tmp_path):
    """The command end to end on a short episode: the checkpoint loads, its meta names the loss and the environment,
    and the log has one row per iteration."""
    out = tmp_path / "d.npz"
    assert main(["rl", "train", "--algo", "diffsim", "--steps", str(ITERATIONS), "--envs", str(BATCH), "--exposure",
                 str(SHORT["exposure"]), "--loss", "log", "--validate-every", "0", "--out", str(out), "--quiet"]) == 0
    policy = load_policy(out)
    assert policy.meta["training"]["loss"] == "log" and policy.meta["env"]["exposure"] == 0.2
    assert policy.layers[0][0].shape == (len(core.OBSERVATION), 32)
    rows = (tmp_path / "d.csv").read_text().splitlines()
    assert rows[0].startswith("iteration") and len(rows) == 3
