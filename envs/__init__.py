"""Gymnasium environments (issue 6): `Derotator-v0`, registered on import.

    import gymnasium, envs
    env = gymnasium.make("Derotator-v0")           # envs/derotator.py: spaces, units, reward
    vec = envs.DerotatorVectorEnv(1024)             # N scenarios in one jitted batched call
    sb3 = envs.SB3VecEnv(vec)                       # the same as a stable-baselines3 VecEnv

docs/rl.md describes the environment, its scenarios and its speed.
"""

import gymnasium

from .derotator import EPISODE_STEPS, DerotatorEnv

if "Derotator-v0" not in gymnasium.registry:
    gymnasium.register(id="Derotator-v0", entry_point="envs.derotator:DerotatorEnv", max_episode_steps=EPISODE_STEPS,
                       vector_entry_point="envs.vector:DerotatorVectorEnv")


def __getattr__(name):  # the vector envs import lazily (stable-baselines3 and torch are heavy)
    if name in ("DerotatorVectorEnv", "SB3VecEnv"):
        from . import vector

        return getattr(vector, name)
    raise AttributeError(name)


__all__ = ["EPISODE_STEPS", "DerotatorEnv", "DerotatorVectorEnv", "SB3VecEnv"]
