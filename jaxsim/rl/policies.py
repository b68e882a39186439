"""Learned compensators as pure JAX functions of the environment's observation.

A compensator checkpoint is one `.npz` file (numpy.savez, no pickles):

- `W0, b0, W1, b1, ...`: the layers of an MLP, `W_i` of shape (in, out), float32 or float64;
- `meta`: a 0-d string array holding JSON: `{"format": "derot-compensator-1", "kind": "mlp",
  "activation": "tanh" | "relu", "output": "tanh" | "clip", "algo": ..., "env": {the
  environment keyword arguments it was trained on: ticks_per_step, pre_roll, exposure,
  error_scale_arcsec, action_penalty, compensation, scenario_seed, n_scenarios, campaign},
  "command": the command that trained it, "training": {...}}`.

action = out(W_L^T act(... act(W_0^T obs + b_0) ...) + b_L), out = tanh (squashed: diffsim, SAC,
TD3) or clip to [-1, 1] (PPO's Gaussian mean); obs is the scaled observation of jaxsim.rl.core.
A stable-baselines3 model (SAC, TD3, PPO) becomes the same thing from its actor's weights
(`from_sb3`): its deterministic action, evaluated in JAX inside the vmapped plant.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

FORMAT = "derot-compensator-1"
ACTIVATIONS = {"tanh": jnp.tanh, "relu": jax.nn.relu}


class Policy(NamedTuple):
    layers: tuple  # ((W, b), ...) arrays
    activation: str  # static
    output: str  # static
    meta: dict  # static-ish: not used in the computation


def apply_policy(layers, activation: str, output: str, obs):
    """The action in [-1, 1] for one observation (vector) or a batch (leading axes)."""
    x = obs
    act = ACTIVATIONS[activation]
    for i, (w, b) in enumerate(layers):
        x = x @ w.astype(x.dtype) + b.astype(x.dtype)
        if i < len(layers) - 1:
            x = act(x)
    x = x[..., 0]
    return jnp.tanh(x) if output == "tanh" else jnp.clip(x, -1.0, 1.0)


def init_mlp(key, sizes=(8, 32, 32, 1), last_scale: float = 0.01, dtype=jnp.float64):
    """Glorot-uniform hidden layers; the last layer scaled by `last_scale` (the untrained action ~ 0)."""
    layers = []
    keys = jax.random.split(key, len(sizes) - 1)
    for i, (a, b) in enumerate(zip(sizes[:-1], sizes[1:], strict=True)):
        lim = np.sqrt(6.0 / (a + b))
        w = jax.random.uniform(keys[i], (a, b), dtype, -lim, lim)
        if i == len(sizes) - 2:
            w = w * last_scale
        layers.append((w, jnp.zeros(b, dtype)))
    return tuple(layers)


def save_policy(path, policy: Policy) -> None:
    arrays = {}
    for i, (w, b) in enumerate(policy.layers):
        arrays[f"W{i}"] = np.asarray(w)
        arrays[f"b{i}"] = np.asarray(b)
    meta = {"format": FORMAT, "kind": "mlp", "activation": policy.activation, "output": policy.output,
            **policy.meta}
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp.npz")
    np.savez(tmp, meta=np.array(json.dumps(meta, sort_keys=True)), **arrays)
    tmp.replace(path)


def load_policy(path) -> Policy:
    """A compensator checkpoint (.npz, above; numpy only) or a stable-baselines3 model (.zip; the `rl` extra)."""
    path = Path(path)
    if path.suffix == ".zip":
        return load_sb3(path)
    with np.load(path, allow_pickle=False) as data:
        meta = json.loads(str(data["meta"]))
        if meta.get("format") != FORMAT:
            raise ValueError(f"{path}: not a {FORMAT} checkpoint (format {meta.get('format')!r})")
        n = sum(1 for k in data.files if k.startswith("W"))
        layers = tuple((jnp.asarray(data[f"W{i}"]), jnp.asarray(data[f"b{i}"])) for i in range(n))
    extra = {k: v for k, v in meta.items() if k not in ("format", "kind", "activation", "output")}
    return Policy(layers, meta["activation"], meta["output"], extra)


def load_sb3(path) -> Policy:
    """The deterministic actor of a stable-baselines3 SAC / TD3 / PPO model saved by `derot rl train`.

    Needs the `rl` extra (stable-baselines3, torch): without it a jaxsim.cli.UserError of one line."""
    from . import require_sb3

    path = Path(path)
    require_sb3(f"loading {path} (a stable-baselines3 model)")
    from stable_baselines3 import PPO, SAC, TD3

    meta_path = path.with_suffix(".json")
    meta = json.loads(meta_path.read_text()) if meta_path.exists() else {}
    algo = meta.get("algo")
    classes = {"sac": SAC, "td3": TD3, "ppo": PPO}
    if algo not in classes:
        raise ValueError(f"{path}: needs its {meta_path.name} (written by derot rl train) naming the algorithm")
    model = classes[algo].load(str(path), device="cpu")
    return from_sb3(model, algo, meta)


def _linears(module):
    import torch

    return [m for m in module.modules() if isinstance(m, torch.nn.Linear)]


def from_sb3(model, algo: str, meta: dict | None = None) -> Policy:
    """SAC: latent_pi (ReLU) + mu, tanh-squashed; TD3: actor.mu (ReLU ... Tanh); PPO: policy_net (Tanh) +
    action_net, the Gaussian mean clipped to the box. Observations are not normalised (none is used)."""
    import torch

    pol = model.policy
    if algo == "sac":
        linears = _linears(pol.actor.latent_pi) + [pol.actor.mu]
        act, out = _activation(pol.actor.latent_pi), "tanh"
    elif algo == "td3":
        linears = _linears(pol.actor.mu)
        act, out = _activation(pol.actor.mu), "tanh"
    elif algo == "ppo":
        linears = _linears(pol.mlp_extractor.policy_net) + [pol.action_net]
        act, out = _activation(pol.mlp_extractor.policy_net), "clip"
    else:
        raise ValueError(f"unknown algorithm {algo!r}")
    with torch.no_grad():
        layers = tuple((jnp.asarray(m.weight.detach().cpu().numpy().T), jnp.asarray(m.bias.detach().cpu().numpy()))
                       for m in linears)
    return Policy(layers, act, out, dict(meta or {}, algo=algo))


def _activation(module) -> str:
    import torch

    for m in module.modules():
        if isinstance(m, torch.nn.ReLU):
            return "relu"
        if isinstance(m, torch.nn.Tanh):
            return "tanh"
    raise ValueError("unsupported activation in the SB3 network (ReLU or Tanh expected)")
