"""N derotator scenarios stepped in one jitted, vmapped call: a gymnasium `VectorEnv` and an SB3 `VecEnv`.

    vec = DerotatorVectorEnv(1024)                  # same keyword arguments as DerotatorEnv
    obs, info = vec.reset(seed=0)                   # lane i draws like DerotatorEnv.reset(seed=0 + i)
    obs, rew, term, trunc, info = vec.step(actions) # actions (N, 1) in [-1, 1]

Lane i is the single environment of envs/derotator.py: the same scenario draw (its own generator,
seeded with seed + i), the same pure core (jaxsim.rl.core.batched_step, vmapped over the lanes).
Autoreset is same-step (`AutoresetMode.SAME_STEP`): a lane whose episode ends returns the first
observation of its next episode, the last one in `info["final_obs"]` (mask `info["_final_obs"]`).
With more than one JAX device (XLA_FLAGS=--xla_force_host_platform_device_count=2 on a 2-core CPU)
the lanes are sharded over them when N divides evenly.

`SB3VecEnv(vec)` presents it to stable-baselines3 (reset() -> obs; step -> obs, rewards, dones,
infos with "terminal_observation" and "TimeLimit.truncated").
"""

from __future__ import annotations

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from jaxsim import ARCSEC
from jaxsim.rl import core
from jaxsim.rl.scenarios import TRAIN_SCENARIOS, TRAIN_SEED

from .derotator import build_env_parts, draw_scenario


def _stack(scenarios):
    import jax

    return jax.tree_util.tree_map(lambda *xs: np.concatenate(xs, axis=0), *scenarios)


class DerotatorVectorEnv(VectorEnv):
    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.SAME_STEP}

    def __init__(self, num_envs: int, campaign=None, scenario_seed: int = TRAIN_SEED,
                 n_scenarios: int = TRAIN_SCENARIOS, ticks_per_step: int = core.TICKS_PER_STEP,
                 pre_roll: float = core.PRE_ROLL, exposure: float = core.EXPOSURE,
                 error_scale_arcsec: float = core.ERROR_SCALE_ARCSEC, action_penalty: float = core.ACTION_PENALTY,
                 compensation: str = "none", render_mode: str | None = None, shard: bool = True):
        if render_mode is not None:
            raise ValueError("the vector env does not render (render a single DerotatorEnv)")
        if int(num_envs) < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs}")
        self.num_envs = int(num_envs)
        self.render_mode = None
        (self.scenarios, self.env_spec, self.scales, self.single_action_space,
         self.single_observation_space) = build_env_parts(campaign, scenario_seed, n_scenarios, ticks_per_step,
                                                          pre_roll, exposure, error_scale_arcsec, action_penalty,
                                                          compensation)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self._sharding = _lane_sharding(self.num_envs) if shard else None
        self._rngs = [None] * self.num_envs
        self._states = self._scen = self._obs = None
        self._index = np.zeros(self.num_envs, np.int64)
        self._constants = self.scenarios.constants

    def _put(self, x):
        import jax

        return jax.device_put(x, self._sharding) if self._sharding is not None else x

    def _draw(self, lanes, options=None):
        out = []
        for i in lanes:
            index, scen, _ = draw_scenario(self.scenarios, self._rngs[i], options)
            self._index[i] = index
            out.append(scen)
        return out

    def reset(self, *, seed: int | list[int] | None = None, options: dict | None = None):
        from gymnasium.utils import seeding

        if seed is None:
            seeds = [None] * self.num_envs
        elif isinstance(seed, int):
            seeds = [seed + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"{len(seeds)} seeds for {self.num_envs} envs")
        for i, s in enumerate(seeds):
            if s is not None or self._rngs[i] is None:
                self._rngs[i], _ = seeding.np_random(s)
        scen = _stack(self._draw(range(self.num_envs), options))
        self._scen = self._put(scen)
        self._states, obs = core.batched_reset(self.env_spec, self.scales, self._constants, self._scen)
        self._obs = np.asarray(obs, np.float32)
        return self._obs.copy(), {"scenario": self._index.copy()}

    def step(self, actions):
        import jax

        if self._states is None:
            raise RuntimeError("reset() before step()")
        a = np.asarray(actions, np.float64).reshape(self.num_envs)
        self._states, obs, reward, term, e2 = core.batched_step(self.env_spec, self.scales, self._constants,
                                                                self._scen, self._states, self._put(a))
        obs, reward, term, e2, steps = jax.device_get((obs, reward, term, e2, self._states.step))
        obs = np.asarray(obs, np.float32)
        term = np.asarray(term, bool)
        trunc = (np.asarray(steps) >= self.env_spec.episode_steps) & ~term
        infos = {"error_rms_arcsec": np.sqrt(np.asarray(e2)) / ARCSEC, "scenario": self._index.copy()}
        done = term | trunc
        if done.any():
            infos["final_obs"] = np.where(done[:, None], obs, np.zeros_like(obs))
            infos["_final_obs"] = done.copy()
            lanes = np.nonzero(done)[0]
            fresh = self._draw(lanes)
            scen = jax.device_get(self._scen)
            scen = jax.tree_util.tree_map(lambda x: np.array(x), scen)
            leaves, treedef = jax.tree_util.tree_flatten(scen)
            for lane, s in zip(lanes, fresh, strict=True):
                for dst, src in zip(leaves, jax.tree_util.tree_leaves(s), strict=True):
                    dst[lane] = src[0]
            scen = jax.tree_util.tree_unflatten(treedef, leaves)
            self._scen = self._put(scen)
            self._states, new_obs = core.select_reset(self.env_spec, self.scales, self._constants, self._scen,
                                                      self._states, self._put(done))
            obs = np.where(done[:, None], np.asarray(new_obs, np.float32), obs)
        self._obs = obs
        return obs.copy(), np.asarray(reward, np.float64), term, trunc, infos

    def close_extras(self, **kwargs):
        self._states = self._scen = None


def _lane_sharding(n: int):
    import jax

    devices = jax.local_devices()
    if len(devices) < 2 or n % len(devices):
        return None
    from jax.sharding import Mesh, NamedSharding, PartitionSpec

    return NamedSharding(Mesh(np.array(devices), ("lanes",)), PartitionSpec("lanes"))


class SB3VecEnv:
    """stable-baselines3 `VecEnv` over a DerotatorVectorEnv (built lazily: importing SB3 pulls torch)."""

    def __new__(cls, vec: DerotatorVectorEnv):
        return _sb3_class()(vec)


_SB3 = None


def _sb3_class():
    global _SB3
    if _SB3 is not None:
        return _SB3
    from stable_baselines3.common.vec_env.base_vec_env import VecEnv

    class _Adapter(VecEnv):
        def __init__(self, vec: DerotatorVectorEnv):
            self.vec = vec
            self._actions = None
            self._seed = None
            self.render_mode = None
            super().__init__(vec.num_envs, vec.single_observation_space, vec.single_action_space)

        def reset(self):
            obs, _ = self.vec.reset(seed=self._seed)
            self._seed = None
            return obs

        def seed(self, seed=None):
            self._seed = seed
            return [None if seed is None else seed + i for i in range(self.num_envs)]

        def step_async(self, actions):
            self._actions = actions

        def step_wait(self):
            obs, reward, term, trunc, info = self.vec.step(self._actions)
            done = term | trunc
            infos = [{"error_rms_arcsec": float(info["error_rms_arcsec"][i]), "scenario": int(info["scenario"][i])}
                     for i in range(self.num_envs)]
            for i in np.nonzero(done)[0]:
                infos[i]["terminal_observation"] = info["final_obs"][i]
                infos[i]["TimeLimit.truncated"] = bool(trunc[i])
            return obs, reward.astype(np.float32), done, infos

        def close(self):
            self.vec.close()

        def get_attr(self, attr_name, indices=None):
            return [getattr(self.vec, attr_name) for _ in self._indices(indices)]

        def set_attr(self, attr_name, value, indices=None):
            setattr(self.vec, attr_name, value)

        def env_method(self, method_name, *args, indices=None, **kwargs):
            raise NotImplementedError("the lanes of a DerotatorVectorEnv have no separate env objects")

        def env_is_wrapped(self, wrapper_class, indices=None):
            return [False for _ in self._indices(indices)]

        def _indices(self, indices):
            if indices is None:
                return range(self.num_envs)
            return [indices] if isinstance(indices, int) else indices

    _SB3 = _Adapter
    return _SB3


__all__ = ["DerotatorVectorEnv", "SB3VecEnv"]
