"""Learned friction compensators (issue 6): the environment's pure core, training, evaluation, statistics.

- `core`: observation, reward, reset and step of one scenario (pure; vmapped and jitted batches);
- `scenarios`: training / held-out scenario sets drawn from the campaign scenario space;
- `policies`: compensators as pure JAX functions of the observation (MLP; SB3 models converted);
- `diffsim`: a compensator trained by gradient descent through the differentiable plant (optax);
- `sb3`: stable-baselines3 training (SAC, TD3, PPO) on the vectorised environment;
- `evaluate`, `stats`, `plots`: the held-out comparison behind `derot compensators`.

docs/rl.md describes the environment, the training and the comparison.
"""
