"""The JAX side of `derot bench`: the benchmarked model, its scenarios and the jitted batch runner,
shared by the bench (jaxsim.bench) and its worker processes (jaxsim.bench_workers)."""

from __future__ import annotations

import time

import numpy as np

PROFILE = "sine-velocity"
MIN_PER_DEVICE = 256  # smaller batches run on one device (sharding costs more than it gives)


def bench_model(noise: bool = True):
    """The benchmarked model: the test stand as shipped (noise on), no effects."""
    from .config import load_config
    from .model import make_model

    return make_model(load_config("test_stand"), noise=noise)


def scenario_profiles(batch: int) -> dict:
    """Profile parameters (numpy, float64) of `batch` scenarios: peak velocity 20..100 % of the default."""
    from .profiles import profile_params

    base = {k: float(v) for k, v in profile_params(PROFILE).items()}
    out = {k: np.full(batch, v) for k, v in base.items()}
    out["velocity"] = base["velocity"] * np.linspace(0.2, 1.0, batch) if batch > 1 else np.full(1, base["velocity"])
    return out


class JaxRunner:
    """`simulate(record=False)` for a batch, vmapped, jitted and sharded over the host devices; `specialised`:
    the tick with the batch's shared parameters compiled in (jaxsim.specialise)."""

    def __init__(self, model, params, batch: int, n_ticks: int, dtype: str, seed: int = 0,
                 part: tuple[int, int] | None = None, specialised: bool = False):
        import jax
        import jax.numpy as jnp
        from jax.sharding import Mesh, NamedSharding, PartitionSpec

        from .model import cast_params
        from .simulate import simulate

        self.batch, self.n_ticks, self.dtype = batch, n_ticks, dtype
        jdt = jnp.dtype(dtype)
        self.params = cast_params(params, jdt)
        if specialised:  # only the profiles differ: the shared leaves that pay (specialise's PAYING) compiled in
            from .specialise import specialise

            model = specialise(model, self.params)
        # `part` = (start, stop): only these scenarios of the batch (a worker's share, bench_workers),
        # with the profiles and keys they have in the whole batch.
        lo, hi = part if part is not None else (0, batch)
        pp = {k: jnp.asarray(v[lo:hi], jdt) for k, v in scenario_profiles(batch).items()}
        keys = jax.random.split(jax.random.PRNGKey(seed), batch)[lo:hi]
        batch = self.batch = hi - lo
        devices = jax.devices()
        n_dev = len(devices) if batch % len(devices) == 0 and batch // len(devices) >= MIN_PER_DEVICE else 1
        self.devices = n_dev
        if n_dev > 1:
            sharding = NamedSharding(Mesh(np.array(devices[:n_dev]), ("batch",)), PartitionSpec("batch"))
            pp = jax.device_put(pp, sharding)
            keys = jax.device_put(keys, sharding)
        self.args = (self.params, pp, keys)

        def run(params, pp, keys):
            return jax.vmap(lambda p, k: simulate(model, params, PROFILE, p, k, n_ticks, record=False))(pp, keys)

        t0 = time.perf_counter()
        self.compiled = jax.jit(run).lower(*self.args).compile()
        self.compile_s = time.perf_counter() - t0

    def __call__(self):
        import jax

        out = self.compiled(*self.args)
        jax.block_until_ready(out)
        return out
