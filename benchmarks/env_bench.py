"""Env-steps/s of Derotator-v0: N lanes in one jitted batched call vs N separate envs in SB3's DummyVecEnv.

    python benchmarks/env_bench.py                     # N = 1, 8, 64, 256, 1024
    python benchmarks/env_bench.py --n 1024 --dummy-max 1024 --json

One env step = `ticks_per_step` (5) controller ticks of the micado closed loop with the field
profile and the sky sweep's friction effects, i.e. 5 ms of plant time. Both ways run in this
process, on the same scenarios, with random actions; compilation and the first steps are excluded
(warm-up), the rate is the best of --repeat timed runs of --steps vector steps. The batched env is
`envs.DerotatorVectorEnv` (the lanes sharded over the host devices when there are several: this
script asks XLA for 2 host devices and the CPU code-generation flags of `derot bench` through
jaxsim.runtime.apply; flags already in XLA_FLAGS win); DummyVecEnv steps N `envs.DerotatorEnv`
one after the other (each a jitted call of one lane). The load average is printed: the machine may be shared.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time


def _rate(step, actions, steps: int, repeat: int, n: int) -> float:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        for i in range(steps):
            step(actions[i % len(actions)])
        best = min(best, time.perf_counter() - t0)
    return n * steps / best


def bench_vector(n: int, steps: int, repeat: int, seed: int = 0) -> float:
    import numpy as np

    from envs.vector import DerotatorVectorEnv

    env = DerotatorVectorEnv(n)
    env.reset(seed=seed)
    actions = np.random.default_rng(seed).uniform(-1, 1, (8, n, 1)).astype(np.float32)
    for a in actions[:3]:
        env.step(a)  # compile + warm-up
    return _rate(env.step, actions, steps, repeat, n)


def bench_dummy(n: int, steps: int, repeat: int, seed: int = 0) -> float:
    import numpy as np
    from stable_baselines3.common.vec_env import DummyVecEnv

    from envs.derotator import DerotatorEnv

    env = DummyVecEnv([DerotatorEnv for _ in range(n)])
    env.seed(seed)
    env.reset()
    actions = np.random.default_rng(seed).uniform(-1, 1, (8, n, 1)).astype(np.float32)
    for a in actions[:2]:
        env.step(a)
    return _rate(env.step, actions, steps, repeat, n)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--n", default="1,8,64,256,1024", help="comma-separated numbers of envs (default 1,8,64,256,1024)")
    p.add_argument("--steps", type=int, default=20, help="vector steps per timed run (default 20)")
    p.add_argument("--repeat", type=int, default=3, help="timed runs per case, best kept (default 3)")
    p.add_argument("--dummy-max", type=int, default=1024, help="largest N also run as DummyVecEnv (default 1024)")
    p.add_argument("--json", action="store_true", help="print JSON only")
    args = p.parse_args(argv)
    from jaxsim import runtime

    runtime.apply(2)  # before JAX starts: 2 host devices, derot's CPU code generation, float64
    import jax

    ns = [int(x) for x in args.n.split(",")]
    rows = []
    for n in ns:
        row = {"n": n, "batched": bench_vector(n, args.steps, args.repeat)}
        if n <= args.dummy_max:
            row["dummy_vec_env"] = bench_dummy(n, max(2, args.steps // max(1, n // 64)), args.repeat)
        rows.append(row)
        if not args.json:
            d = row.get("dummy_vec_env")
            print(f"N = {n:5d}: batched {row['batched']:10.4g} env-steps/s" +
                  (f", DummyVecEnv {d:10.4g} ({row['batched'] / d:.1f}x)" if d else ""), flush=True)
    info = {"devices": len(jax.local_devices()), "xla_flags": os.environ.get("XLA_FLAGS", ""),
            "load_average": os.getloadavg(), "ticks_per_env_step": 5, "results": rows}
    if args.json:
        print(json.dumps(info, indent=2))
    else:
        print(f"{info['devices']} JAX device(s); load average {info['load_average']}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
