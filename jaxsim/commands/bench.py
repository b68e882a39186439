"""Scenario-steps per second of the closed-loop simulation: JAX against plain numpy.

One scenario-step is one scenario advanced by one controller period (sensors,
controller and the plant substeps). The test stand runs the sine-velocity profile
(noise on) at each batch size, in float64 and float32, three ways in the same run:
`jax` (jaxsim.simulate, vmap + lax.scan, jit; the batch split over one worker
process per CPU core, each pinned to its core: see jaxsim/bench_workers.py for why
not host devices), `numpy-vectorised` and `numpy-loop` (jaxsim.numpy_reference, the same
step in plain numpy: batch axis first, or one scenario at a time in Python
floats). JAX compile time is measured apart and printed; the rates are
steady-state, the best of --repeat timed runs, the implementations of a batch size
timed in turns (jax, numpy, jax, numpy, ...) so that a shared machine's changing load
affects their ratio less. Then the same scenarios run in
float32 and float64 (noise off) and the largest difference of the rms encoder
error is printed in arcsec.

Worker processes start with this process's XLA_FLAGS less the host device count, plus
--xla_cpu_prefer_vector_width=512 --xla_cpu_experimental_ynn_fusion_type= where not set
(AVX-512 code, and Eigen rather than YNNPACK for the small dots of the substep; see
jaxsim/runtime.py). The points run in this process (small batches, --workers 1, the float32
error) use --devices host devices: derot sets
XLA_FLAGS=--xla_force_host_platform_device_count=2 --xla_cpu_prefer_vector_width=512
--xla_cpu_experimental_ynn_fusion_type= before JAX starts (flags already in XLA_FLAGS win;
--devices 1: XLA_FLAGS left alone). Run from Python after JAX has started (e.g. cli.main in
a test), XLA_FLAGS cannot change: it runs on the devices there are and says so. The machine
may be shared: the load average is printed with the results.

Examples:
  derot bench
  derot bench --batches 1,1000 --ticks 200 --repeat 2
  derot bench --json > bench.json
"""

from __future__ import annotations

import json
import math
import sys

from jaxsim.commands import positive_int

NAME = "bench"
HELP = "scenario-steps/s of the closed-loop simulation: JAX (float64, float32) vs plain numpy"


def _batches(text: str) -> list[int]:
    import argparse

    try:
        values = [int(x.replace("_", "")) for x in text.split(",") if x.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated integers, got '{text}'") from None
    if not values or any(v < 1 for v in values):
        raise argparse.ArgumentTypeError(f"batch sizes must be positive integers, got '{text}'")
    return values


def host_devices(args) -> int | None:
    """--devices; 1: XLA_FLAGS left alone (the workers add the code-generation flags themselves)."""
    return args.devices if args.devices > 1 else None


def add_arguments(p):
    p.add_argument("--batches", type=_batches, default=[1, 100, 1000, 10_000], metavar="B1,B2,...",
                   help="comma-separated batch sizes (scenarios run together); default 1,100,1000,10000")
    p.add_argument("--ticks", type=positive_int, default=500,
                   help="controller ticks per timed JAX run (numpy runs at most this many, fewer if one run "
                        "would take longer than --seconds); default 500")
    p.add_argument("--repeat", type=positive_int, default=5,
                   help="timed runs per point after the warm-up, interleaved with the other implementations' "
                        "runs at the same batch size and dtype; the best is reported; default 5")
    p.add_argument("--seconds", type=float, default=1.0,
                   help="target duration of one timed numpy run, s (sets its tick count); default 1")
    p.add_argument("--dtypes", default="float64,float32", metavar="D1,D2",
                   help="comma-separated float dtypes among float64, float32; default both")
    p.add_argument("--impls", default="jax,jax-specialised,numpy-vectorised,numpy-loop", metavar="I1,I2",
                   help="comma-separated implementations among jax (the general tick: every parameter a run-time "
                        "argument), jax-specialised (the batch's shared parameters compiled in as constants, "
                        "jaxsim.specialise), numpy-vectorised, numpy-loop; default all")
    p.add_argument("--no-noise", action="store_true",
                   help="benchmark the model without sensor noise (default: noise on, as shipped)")
    p.add_argument("--error-batch", type=int, default=1000,
                   help="scenarios of the float32-vs-float64 error run (0: skip it); default 1000")
    p.add_argument("--error-ticks", type=positive_int, default=2000,
                   help="ticks of the float32-vs-float64 error run; default 2000 (2 s)")
    p.add_argument("--devices", type=positive_int, default=2,
                   help="host devices of this process (XLA_FLAGS, see above; 1: leave XLA_FLAGS alone), over "
                        "which the JAX batch is sharded where it runs in this process (no --workers, small "
                        "batches, the float32 error run); default 2")
    p.add_argument("--workers", type=positive_int, default=None,
                   help="JAX in up to this many worker processes (at most one per CPU core this process may use), "
                        "each pinned to its core with one host device; used on the CPU where every worker gets "
                        ">= 256 scenarios, smaller batches run in this process; default: the usable cores on "
                        "Linux, 1 elsewhere (1: no workers, the batch sharded over --devices host devices)")
    p.add_argument("--json", action="store_true",
                   help='print {"results": [{"impl", "dtype", "batch", "scenario_steps_per_s", ...}], '
                        '"machine": {...}, "float32_error": {...}, "targets": {...}} instead of the table')


def _choices(text: str, allowed, what: str) -> list[str]:
    from jaxsim.cli import UserError

    values = [x.strip() for x in text.split(",") if x.strip()]
    bad = [v for v in values if v not in allowed]
    if bad or not values:
        raise UserError(f"--{what}: unknown {', '.join(bad) or '(none)'} (choose among {', '.join(allowed)})")
    return values


def run(args) -> int:
    from jaxsim import runtime
    from jaxsim.bench import DTYPES, IMPLS
    from jaxsim.cli import UserError

    dtypes = _choices(args.dtypes, DTYPES, "dtypes")
    impls = _choices(args.impls, IMPLS, "impls")
    if not (math.isfinite(args.seconds) and args.seconds > 0):
        raise UserError(f"--seconds must be a number of seconds > 0, got {args.seconds:g}")
    if args.error_batch < 0:
        raise UserError(f"--error-batch must be >= 0 (0: skip the float32 error run), got {args.error_batch}")
    # derot's main applied the flags already (and warned if it could not); again, for the message
    _, message = runtime.apply(host_devices(args))
    from jaxsim.bench import format_report, run_bench
    from jaxsim.bench_workers import default_workers

    print(f"derot bench: {message}", file=sys.stderr)
    report = run_bench(batches=args.batches, ticks=args.ticks, repeat=args.repeat, dtypes=dtypes, impls=impls,
                       seconds=args.seconds, noise=not args.no_noise, error_batch=args.error_batch,
                       error_ticks=args.error_ticks, workers=args.workers or default_workers())
    if args.json:
        json.dump(report, sys.stdout, indent=1)
        sys.stdout.write("\n")
    else:
        print(format_report(report))
    return 0
