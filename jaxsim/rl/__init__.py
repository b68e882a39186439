"""Learned friction compensators (issue 6): the environment's pure core, training, evaluation, statistics.

- `core`: observation, reward, reset and step of one scenario (pure; vmapped and jitted batches);
- `scenarios`: training / held-out scenario sets drawn from the campaign scenario space;
- `policies`: compensators as pure JAX functions of the observation (MLP; SB3 models converted);
- `diffsim`: a compensator trained by gradient descent through the differentiable plant (optax);
- `sb3`: stable-baselines3 training (SAC, TD3, PPO) on the vectorised environment;
- `evaluate`, `stats`, `plots`: the held-out comparison behind `derot compensators`.

stable-baselines3 and torch are the optional extra `rl` (`pip install 'derot[rl]'`): only SB3
training and loading SB3 models (.zip) need them, and no module imports them at import time;
`require_sb3` turns their absence into a one-line user error. docs/rl.md describes the
environment, the training and the comparison.
"""

INSTALL_RL = "pip install 'derot[rl]' (CPU build: see README)"


def require_sb3(what: str) -> None:
    """Raise jaxsim.cli.UserError ("WHAT needs stable-baselines3 and torch: pip install ...": one line,
    exit status 2 from `derot`) unless stable-baselines3 and torch import."""
    try:
        import stable_baselines3  # noqa: F401
        import torch  # noqa: F401
    except ImportError as exc:
        from ..cli import UserError

        raise UserError(f"{what} needs stable-baselines3 and torch: {INSTALL_RL}") from exc
