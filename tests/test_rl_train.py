"""Training: `derot rl train` (SB3 and diffsim) runs, the SB3 actors convert to JAX exactly, and a short
gradient-through-the-plant training improves the return on a fixed scenario set."""

import json

import jax
import numpy as np
import pytest
from scipy import stats

from jaxsim.cli import main
from jaxsim.rl.diffsim import train_diffsim
from jaxsim.rl.evaluate import episode_returns
from jaxsim.rl.policies import Policy, apply_policy, init_mlp, load_policy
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
    obs = np.random.default_rng(0).uniform(-3, 3, (64, 8)).astype(np.float32)
    obs[:, 4:6] = np.clip(obs[:, 4:6], -1, 1)
    expected, _ = model.predict(obs, deterministic=True)
    got = np.asarray(apply_policy(policy.layers, policy.activation, policy.output, obs.astype(np.float64)))
    np.testing.assert_allclose(got, expected[:, 0], atol=2e-6)


def test_training_refuses_the_held_out_seed(capsys):
    assert main(["rl", "train", "--algo", "diffsim", "--steps", "1", "--out", "x.npz", "--scenario-seed", "0"]) == 2
    assert "held-out" in capsys.readouterr().err


ITERATIONS, BATCH, EXPOSURE = 24, 8, 1.0  # Adam steps, scenarios per step, s of episode (200 steps)


def test_diffsim_training_improves_the_return_on_a_fixed_scenario_set():
    """Paired one-sided Wilcoxon signed-rank test on 24 fixed training-space scenarios (not the batches'
    draws): trained return > untrained return at p < 0.01. Training and evaluation are deterministic (seeded),
    so for this seed the outcome is reproducible and the false-failure rate is 0. Over training seeds 0..4
    (measured, docs/rl.md) every run passed with p = 1.2e-7 (23 of 24 scenarios better, mean return -1.4e6 ->
    -1.8e5 to -2.3e5): a seed change fails with an estimated rate below 1/5 (0 of 5 observed)."""
    env = {"exposure": EXPOSURE}
    policy = train_diffsim(ITERATIONS, seed=0, batch=BATCH, env_kwargs=env, progress=False)
    untrained = Policy(init_mlp(jax.random.PRNGKey(0), (8, 32, 32, 1)), "tanh", "tanh", {"env": env})
    ss = ScenarioSet(training_spec())
    ids = np.random.default_rng(2024).choice(ss.ids, 24, replace=False)
    before = episode_returns(untrained, ss, ids)
    after = episode_returns(policy, ss, ids)
    p = stats.wilcoxon(after, before, alternative="greater").pvalue
    assert p < 0.01, (p, before.mean(), after.mean())
