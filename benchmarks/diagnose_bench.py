"""Diagnosis benchmark (issue 16, item 7): `diagnose` on long runs, one candidate fit at a time
against FIT_THREADS at a time, in the same process.

    python benchmarks/diagnose_bench.py                    # 8 runs x 375 s at 200 Hz (50 minutes)
    python benchmarks/diagnose_bench.py --seconds 60       # shorter runs

The runs: the test stand in closed loop with position-dependent friction hidden (the demo's
magnitude) and the friction 5-10 % off (jaxsim.diagnosis.demo), simulated at 1 kHz and kept
at 200 Hz, as a bench's data logger would: constant +-0.02 and +-0.1 rad/s, two reversal
profiles and two sine-velocity profiles. What is timed: `Analysis(...)` and `diagnose()` on
the torque and kinematic channels (no tracking replay), compilation included (the caches are
cleared before each), first with one candidate fitted at a time (the baseline), then with
`workflow.FIT_THREADS`. The machine may
be shared: the load average before and after is printed.
"""

from __future__ import annotations

import argparse
import os
import time


def simulate(seconds: float):
    import numpy as np

    import jaxsim.diagnosis.demo as demo
    from jaxsim.measurement import Run

    plan = {  # name -> (profile, its parameters: rad/s, rad, s, rad; duration s), as jaxsim.diagnosis.demo.RUN_PLAN
        "c_pos": ("constant", {"velocity": 0.02, "ramp": 1.0}, seconds),
        "c_neg": ("constant", {"velocity": -0.02, "ramp": 1.0}, seconds),
        "f_pos": ("constant", {"velocity": 0.1, "ramp": 1.0}, seconds),
        "f_neg": ("constant", {"velocity": -0.1, "ramp": 1.0}, seconds),
        "rev1": ("reversal", {"amplitude": 0.05, "period": 6.0, "phase": -np.pi / 2}, seconds),
        "rev2": ("reversal", {"amplitude": 0.2, "period": 30.0, "phase": -np.pi / 2}, seconds),
        "sine1": ("sine-velocity", {"velocity": 2.5e-3, "period": 12.0}, seconds),
        "sine2": ("sine-velocity", {"velocity": 1e-2, "period": 60.0}, seconds),
    }
    runs, _ = demo.simulate_scenario({"position_friction": demo.HIDDEN["position_friction"]}, seed=2, plan=plan)
    from pathlib import Path

    return [Run(Path(f"{name}.csv"), {k: np.asarray(v)[::5] for k, v in cols.items()}, {"axis": "rotary"}, 1)
            for name, cols in runs.items()]


def timed(runs, threads: int) -> tuple[float, dict]:
    import jax

    from jaxsim.config import load_config
    from jaxsim.diagnosis import Analysis, workflow

    saved, workflow.FIT_THREADS = workflow.FIT_THREADS, threads
    jax.clear_caches()  # each variant compiles its own functions, as a fresh `derot diagnose` would
    try:
        t0 = time.perf_counter()
        result = Analysis(load_config("test_stand"), runs, tracking=False).diagnose()
        return time.perf_counter() - t0, result
    finally:
        workflow.FIT_THREADS = saved


def segment_seconds(n: int = 300_000, dt: float = 0.01) -> float:
    """Wall time of `jaxsim.diagnosis.segments.segment` on white noise (floor 1) with a 50 ms pulse, a 0.2 s
    burst and a 600 s step in it: 8 runs x ~6 minutes at the decimated 100 Hz."""
    import numpy as np

    from jaxsim.diagnosis.segments import segment

    rng = np.random.default_rng(5)
    t = np.arange(n) * dt

    def window(a, b):
        return ((t >= a) & (t < b)).astype(float)

    r = rng.normal(0.0, 1.0, n) + 6 * window(1000.0, 1000.05) + 2 * window(2000.0, 2600.0) \
        + rng.normal(0.0, 5.0, n) * window(500.0, 500.2)
    t0 = time.perf_counter()
    segment(r, dt)
    return time.perf_counter() - t0


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--seconds", type=float, default=375.0, help="length of each of the 8 runs, s (default 375)")
    args = p.parse_args()
    from jaxsim import runtime

    runtime.apply(None)
    from jaxsim.diagnosis import workflow

    print(f"load average before: {os.getloadavg()[0]:.2f}")
    t0 = time.perf_counter()
    runs = simulate(args.seconds)
    total = sum(r["t"][-1] - r["t"][0] for r in runs)
    print(f"simulated 8 runs, {total / 60:.1f} min of data at 200 Hz, in {time.perf_counter() - t0:.0f} s")
    rows = []
    for threads in dict.fromkeys((1, workflow.FIT_THREADS)):
        wall, result = timed(runs, threads)
        rows.append((threads, wall, result["missing"]))
    print(f"{'candidates at once':>18}  {'diagnose wall [s]':>17}  missing")
    for threads, wall, missing in rows:
        print(f"{threads:>18}  {wall:>17.1f}  {', '.join(missing) or 'nothing'}")
    print(f"segmentation of one 300 000-sample residual (compare's worst segments): {segment_seconds():.2f} s")
    print(f"load average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
