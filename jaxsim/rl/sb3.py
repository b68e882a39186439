"""stable-baselines3 training (SAC, TD3, PPO) on the vectorised Derotator environment.

The lanes run in one jitted call (envs.vector.DerotatorVectorEnv through envs.vector.SB3VecEnv;
no subprocesses, so nothing forks after JAX has started). Networks: MLP [64, 64] (SAC/TD3 ReLU,
PPO tanh), small enough for the 2-core CPU and for the JAX evaluation (jaxsim.rl.policies.from_sb3).
Writes MODEL.zip, MODEL.json (algorithm, environment, command: what `derot compensators` needs),
MODEL.csv (SB3's logger, CSV) and checkpoints MODEL_ckpt/..._steps.zip.

stable-baselines3 and torch (the `rl` extra) are imported when training starts, not with this module.
"""

from __future__ import annotations

import json
import shutil
import time
from pathlib import Path

from . import core
from .scenarios import TRAIN_SCENARIOS


def train_sb3(algo: str, steps: int, seed: int, out: str, n_envs: int | None = None, learning_rate: float | None = None,
              checkpoint_every: int | None = None, scenario_seed: int = 1, compensation: str = "none",
              exposure: float = core.EXPOSURE, progress: bool = True, command: str = "") -> dict:
    from . import require_sb3

    require_sb3(f"--algo {algo}")
    import torch
    from stable_baselines3 import PPO, SAC, TD3
    from stable_baselines3.common.callbacks import CheckpointCallback
    from stable_baselines3.common.logger import configure
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from envs.vector import DerotatorVectorEnv, SB3VecEnv

    torch.set_num_threads(1)  # XLA has the other core
    n_envs = n_envs or (64 if algo == "ppo" else 16)
    env_kwargs = {"ticks_per_step": core.TICKS_PER_STEP, "pre_roll": core.PRE_ROLL, "exposure": exposure,
                  "error_scale_arcsec": core.ERROR_SCALE_ARCSEC, "action_penalty": core.ACTION_PENALTY,
                  "compensation": compensation, "scenario_seed": scenario_seed, "n_scenarios": TRAIN_SCENARIOS,
                  "campaign": None}
    # Rewards scaled by a running estimate of the return's spread (VecNormalize): a step's reward spans decades over
    # the regimes (1e-6 on the easy sky, 1e2 where the motor saturates), which otherwise swamps SAC's entropy term
    # and the critics. Observations are
    # left as the environment scales them, so the trained actor takes the environment's observation as is.
    vec = VecNormalize(VecMonitor(SB3VecEnv(DerotatorVectorEnv(n_envs, **dict(env_kwargs)))), norm_obs=False,
                       norm_reward=True)
    kw = {"seed": seed, "verbose": 0, "device": "cpu"}
    if learning_rate is not None:
        kw["learning_rate"] = learning_rate
    if algo == "ppo":
        n_steps = max(8, min(2048, steps) // n_envs)
        model = PPO("MlpPolicy", vec, n_steps=n_steps, batch_size=min(256, n_steps * n_envs),
                    policy_kwargs={"net_arch": [64, 64]}, **kw)
    elif algo == "sac":
        model = SAC("MlpPolicy", vec, buffer_size=200_000, learning_starts=min(2000, steps // 4), batch_size=256,
                    train_freq=1, gradient_steps=1, policy_kwargs={"net_arch": [64, 64]}, **kw)
    elif algo == "td3":
        model = TD3("MlpPolicy", vec, buffer_size=200_000, learning_starts=min(2000, steps // 4), batch_size=256,
                    train_freq=1, gradient_steps=1, policy_kwargs={"net_arch": [64, 64]}, **kw)
    else:
        raise ValueError(f"unknown algorithm {algo!r}")
    outp = Path(out)
    outp.parent.mkdir(parents=True, exist_ok=True)
    stem = outp.with_suffix("")
    log_dir = Path(str(stem) + "_log")
    model.set_logger(configure(str(log_dir), ["csv"]))
    every = checkpoint_every or max(1, steps // 4)
    ckpt = CheckpointCallback(save_freq=max(1, every // n_envs), save_path=str(stem) + "_ckpt", name_prefix=algo)
    t0 = time.perf_counter()
    callbacks = [ckpt, _progress_bar(steps)] if progress else [ckpt]
    model.learn(total_timesteps=steps, callback=callbacks)
    wall = round(time.perf_counter() - t0, 1)
    model.save(str(outp))
    log = Path(str(stem) + ".csv")
    if (log_dir / "progress.csv").exists():
        shutil.copyfile(log_dir / "progress.csv", log)
    meta = {"algo": algo, "env": env_kwargs, "command": command,
            "training": {"steps": steps, "seed": seed, "n_envs": n_envs, "wall_s": wall}}
    meta_path = outp.with_suffix(".json")
    meta_path.write_text(json.dumps(meta, indent=2) + "\n")
    return {"wall_s": wall, "log": str(log), "meta": str(meta_path)}


def _progress_bar(total: int):
    """An SB3 callback: a tqdm bar over the environment steps (SB3's progress_bar=True also needs `rich`,
    which is no dependency)."""
    from stable_baselines3.common.callbacks import BaseCallback
    from tqdm import tqdm

    class ProgressBar(BaseCallback):
        def _on_training_start(self) -> None:
            self.bar = tqdm(total=total, desc="steps", unit="step")

        def _on_step(self) -> bool:
            self.bar.update(self.training_env.num_envs)
            return True

        def _on_training_end(self) -> None:
            self.bar.close()

    return ProgressBar()
