"""Throughput of the closed-loop simulation: JAX (float64, float32) against plain numpy.

One *scenario-step* is one scenario advanced by one controller period (1 ms on the
test stand: sensors, controller and `substeps` plant substeps). `run_bench` times

- ``jax``:              `jaxsim.simulate.simulate(record=False)`, `jax.vmap` over the
                        scenarios, jitted; with `workers` > 1 the batch split over that many
                        worker processes, one pinned to each core (`jaxsim.bench_workers`,
                        where each share has >= MIN_PER_DEVICE scenarios), else in this process,
                        sharded over its host devices (XLA_FLAGS from jaxsim.runtime, set
                        before JAX starts its backend: `derot bench --devices`);
- ``jax-specialised``:  the same with the shared parameters that pay compiled in (`jaxsim.specialise`'s
                        default, PAYING: the Stribeck exponents; only the profiles differ);
- ``numpy-vectorised``: `jaxsim.numpy_reference.run_vectorised` (batch axis first);
- ``numpy-loop``:       `jaxsim.numpy_reference.run_loop`, one scenario after the other
                        in Python floats (float64 only),

on the same scenarios (the test stand, noise on unless `noise=False`, the
sine-velocity profile with the peak velocity spread over the batch, one PRNG key
per scenario; numpy draws its own normals). JAX compile time is measured apart
(`jit(...).lower(...).compile()`), then one warm-up call. Then each implementation of a
(dtype, batch) runs `repeat` times, the implementations in turns (jax, numpy, jax, numpy,
...), so that on a shared machine whose speed drifts they see the same spells of load; the
reported rate is the best of the repeats (the median is kept too). numpy runs as many ticks
as fit in about `seconds` (at most `ticks`).

`float32_error` runs the same scenarios in float32 and float64 (noise off, so both
see the same inputs) and compares the rms encoder error of each scenario.
"""

from __future__ import annotations

import os
import platform
import statistics
import sys
import time

import numpy as np

from . import ARCSEC
from .bench_jax import MIN_PER_DEVICE, PROFILE, JaxRunner, bench_model, scenario_profiles

BATCHES = (1, 100, 1000, 10_000)
DTYPES = ("float64", "float32")
IMPLS = ("jax", "jax-specialised", "numpy-vectorised", "numpy-loop")
JAX_IMPLS = ("jax", "jax-specialised")
# The specialised tick's target (issue 18): ns per scenario-step and core at batch 10 000, float64, on one Zen 3
# core (AVX2, FMA); the general tick measured 244 there, a hand-compiled kernel of the same arithmetic 198 (strict)
# and 145 (with FMA), the floor of that arithmetic ~75-100 (docs/model.md, "Performance").
TARGET_NS_PER_STEP = 150.0
TARGET_SPEEDUP = 10.0  # JAX over the vectorised numpy step, same run
# XLA_FLAGS (host devices, CPU code generation): jaxsim.runtime.xla_flags.


class Timed:
    """One implementation at one (dtype, batch), ready to run: `run()` advances its scenarios by
    `ticks` controller periods and returns whether every one stayed finite; `info` goes into its
    result. run_bench times the implementations of a (dtype, batch) in turns (interleaved repeats)."""

    def __init__(self, impl, dtype, batch, ticks, run, close=None, **info):
        self.impl, self.dtype, self.batch, self.ticks, self.run, self.info = impl, dtype, batch, ticks, run, info
        self.close = close or (lambda: None)  # releases what `run` holds (worker processes)


def prepare_jax(model, params, batch: int, n_ticks: int, dtype: str, workers: int = 1,
                specialised: bool = False) -> Timed:
    """On the CPU, in up to `workers` pinned processes, one per core (bench_workers; they build the
    same `bench_model(model.noise)`), when each gets at least MIN_PER_DEVICE scenarios; else in this
    process (sharded over its host devices). `specialised`: the tick with the shared parameters compiled in."""
    impl = "jax-specialised" if specialised else "jax"
    import jax

    from .bench_workers import WorkerPool, available_cores

    cores = available_cores()[:workers] if jax.default_backend() == "cpu" else []
    if len(cores) > 1 and batch // len(cores) >= MIN_PER_DEVICE:
        pool = WorkerPool(batch, n_ticks, dtype, cores, noise=model.noise, specialised=specialised)
        return Timed(impl, dtype, batch, n_ticks, pool.run, devices=1, workers=len(cores),
                     compile_s=pool.compile_s, first_call_s=pool.first_call_s, close=pool.close)
    runner = JaxRunner(model, params, batch, n_ticks, dtype, specialised=specialised)
    t0 = time.perf_counter()
    runner()  # warm-up: first execution allocates
    first = time.perf_counter() - t0
    return Timed(impl, dtype, batch, n_ticks, lambda: bool(np.all(np.asarray(runner().finite))),
                 devices=runner.devices, workers=1, compile_s=runner.compile_s, first_call_s=first)


# ---------------------------------------------------------------------------------------------- numpy

def _ticks_for(seconds: float, per_tick_s: float, max_ticks: int, min_ticks: int = 2) -> int:
    return int(max(min_ticks, min(max_ticks, seconds / max(per_tick_s, 1e-9))))


def prepare_numpy_vectorised(model, params, batch: int, max_ticks: int, dtype: str, seconds: float) -> Timed:
    """As many ticks as fit in about `seconds` (a 3-tick probe), at most `max_ticks`."""
    from . import numpy_reference as nr

    consts = nr.prepare(model, params, np.dtype(dtype))
    pp = {k: v.astype(dtype) for k, v in scenario_profiles(batch).items()}
    rng = np.random.default_rng(0)

    def run(n):
        out = nr.run_vectorised(model, params, PROFILE, pp, n, batch=batch, rng=rng, dtype=dtype, consts=consts)
        return bool(np.all(out["finite"]))

    t0 = time.perf_counter()
    run(3)
    n = _ticks_for(seconds, (time.perf_counter() - t0) / 3, max_ticks)
    return Timed("numpy-vectorised", dtype, batch, n, lambda: run(n))


def prepare_numpy_loop(model, params, batch: int, max_ticks: int, seconds: float) -> Timed:
    from . import numpy_reference as nr

    consts = nr.prepare(model, params, np.float64)
    pp = scenario_profiles(batch)
    scen = [{k: float(v[i]) for k, v in pp.items()} for i in range(batch)]
    rng = np.random.default_rng(0)

    def run(n, scenarios):
        return all(nr.run_loop(model, params, PROFILE, p, n, rng=rng, consts=consts)["finite"] for p in scenarios)

    t0 = time.perf_counter()
    run(3, scen[:1])
    n = _ticks_for(seconds, (time.perf_counter() - t0) / 3 * batch, max_ticks, min_ticks=1)
    return Timed("numpy-loop", "float64", batch, n, lambda: run(n, scen))


def time_interleaved(timed: list[Timed], repeat: int) -> list[dict]:
    """`repeat` timed runs of each, in turns (a, b, c, a, b, c, ...): on a shared machine whose
    speed drifts, every implementation sees the same spells of load, so their ratio is fairer
    than from runs one after the other. Returns their results (best and median of the repeats)."""
    times = [[] for _ in timed]
    finite = [True for _ in timed]
    for _ in range(repeat):
        for i, t in enumerate(timed):
            t0 = time.perf_counter()
            finite[i] = t.run() and finite[i]
            times[i].append(time.perf_counter() - t0)
    return [_result(t.impl, t.dtype, t.batch, t.ticks, ts, finite=f, **t.info)
            for t, ts, f in zip(timed, times, finite, strict=True)]


def _result(impl, dtype, batch, n_ticks, times, **extra) -> dict:
    steps = batch * n_ticks
    return {"impl": impl, "dtype": dtype, "batch": batch,
            "scenario_steps_per_s": steps / min(times),
            "median_scenario_steps_per_s": steps / statistics.median(times),
            "ticks": n_ticks, "repeats": len(times), "best_s": min(times), **extra}


# ------------------------------------------------------------------------------------- float32 error

def float32_error(batch: int, n_ticks: int) -> dict:
    """rms encoder error per scenario in float32 and float64 (noise off), and their difference."""
    model, params = bench_model(noise=False)
    rms = {}
    for dtype in ("float64", "float32"):
        s = JaxRunner(model, params, batch, n_ticks, dtype)()
        rms[dtype] = np.sqrt(np.asarray(s.sum_error2, np.float64) / np.asarray(s.n, np.float64))
    diff = np.abs(rms["float32"] - rms["float64"])
    i = int(np.argmax(diff))
    return {"batch": batch, "ticks": n_ticks, "noise": False,
            "max_abs_rms_difference_arcsec": float(diff[i] / ARCSEC),
            "rms_float64_arcsec_at_max": float(rms["float64"][i] / ARCSEC),
            "max_relative_rms_difference": float(np.max(diff / np.maximum(rms["float64"], 1e-300))),
            "rms_float64_arcsec_range": [float(rms["float64"].min() / ARCSEC), float(rms["float64"].max() / ARCSEC)]}


# ----------------------------------------------------------------------------------------------- all

# Vector extensions that decide how fast a tick's lanes run, in the order printed: x86 (the "flags" line of
# /proc/cpuinfo) and Arm (its "Features" line). FMA matters beside the width: XLA contracts a*b+c only
# where the target has it.
VECTOR_EXTENSIONS = {"sse4_2": "SSE4.2", "avx": "AVX", "avx2": "AVX2", "fma": "FMA", "avx512f": "AVX-512F",
                     "avx512dq": "AVX-512DQ", "avx512vl": "AVX-512VL", "avx512_bf16": "AVX-512-BF16",
                     "amx_tile": "AMX", "asimd": "NEON", "sve": "SVE", "sve2": "SVE2"}


def cpu_description(cpuinfo: str) -> dict:
    """{"cpu": model name, "vector_extensions": [...]} from the text of /proc/cpuinfo (its first
    processor's entries; "cpu" is None where the text names no model)."""
    model, flags = None, set()
    for line in cpuinfo.splitlines():
        key, _, value = line.partition(":")
        key = key.strip().lower()
        if key in ("model name", "cpu model") and model is None:
            model = value.strip()
        elif key in ("flags", "features") and not flags:
            flags = set(value.split())
    return {"cpu": model, "vector_extensions": [name for flag, name in VECTOR_EXTENSIONS.items() if flag in flags]}


def machine_info() -> dict:
    import jax

    cpu, extensions = platform.processor() or platform.machine(), None
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            described = cpu_description(f.read())
        cpu, extensions = described["cpu"] or cpu, described["vector_extensions"]
    except OSError:  # not Linux: the model as the platform names it, the extensions unknown
        pass
    load = os.getloadavg() if hasattr(os, "getloadavg") else None
    return {"cpu": cpu, "vector_extensions": extensions, "cores": os.cpu_count(), "platform": platform.platform(),
            "python": platform.python_version(), "jax": jax.__version__, "numpy": np.__version__,
            "jax_devices": len(jax.devices()), "jax_backend": jax.default_backend(),
            "xla_flags": os.environ.get("XLA_FLAGS", ""), "load_average_start": list(load) if load else None}


def cpu_line(machine: dict) -> str:
    """'AMD EPYC 7B13 (SSE4.2 AVX AVX2 FMA, no AVX-512)': the CPU and the vector extensions its figures
    come from."""
    ext = machine.get("vector_extensions")
    if ext is None:
        return f"{machine['cpu']} (vector extensions unknown)"
    x86 = any(e.startswith(("SSE", "AVX")) for e in ext)
    wide = "" if not x86 or any(e.startswith("AVX-512") for e in ext) else ", no AVX-512"
    return f"{machine['cpu']} ({' '.join(ext) or 'no vector extensions listed'}{wide})"


def run_bench(batches=BATCHES, ticks: int = 500, repeat: int = 5, dtypes=DTYPES, impls=IMPLS,
              seconds: float = 1.0, noise: bool = True, error_batch: int = 1000, error_ticks: int = 2000,
              workers: int = 1, log=None) -> dict:
    """Time every (impl, dtype, batch); returns {"results": [...], "machine": ..., "float32_error": ..., ...}.

    `workers` > 1: JAX runs in that many pinned worker processes, one per core (bench_workers),
    where the batch splits into shares of at least MIN_PER_DEVICE scenarios."""
    log = log or (lambda msg: print(msg, file=sys.stderr, flush=True))
    machine = machine_info()
    model, params = bench_model(noise=noise)
    results = []
    for dtype in dtypes:
        for batch in batches:
            timed = []
            try:
                for impl in impls:
                    if impl == "numpy-loop" and dtype != "float64":
                        continue  # Python floats are float64
                    if impl in JAX_IMPLS:
                        timed.append(prepare_jax(model, params, batch, ticks, dtype, workers,
                                                 specialised=impl == "jax-specialised"))
                    elif impl == "numpy-vectorised":
                        timed.append(prepare_numpy_vectorised(model, params, batch, ticks, dtype, seconds))
                    else:
                        timed.append(prepare_numpy_loop(model, params, batch, ticks, seconds))
                t0 = time.perf_counter()
                rows = time_interleaved(timed, repeat)
            finally:
                for t in timed:
                    t.close()
            for r in rows:
                results.append(r)
                extra = (f", compile {r['compile_s']:.2f} s, {_parallel(r, short=False)}, "
                         f"{ns_per_step_and_core(r):.0f} ns per step and core" if r["impl"] in JAX_IMPLS else "")
                log(f"  {r['impl']:17s} {dtype}  batch {batch:6d}: {r['scenario_steps_per_s']:.3g} steps/s "
                    f"({r['ticks']} ticks{extra})")
            log(f"  ({len(timed)} implementation(s) x {repeat} interleaved repeats: {time.perf_counter() - t0:.1f} s)")
    err = None
    if "float32" in dtypes and "float64" in dtypes and error_batch > 0:
        log(f"  float32 vs float64: {error_batch} scenarios x {error_ticks} ticks, noise off")
        err = float32_error(error_batch, error_ticks)
    load = os.getloadavg() if hasattr(os, "getloadavg") else None
    machine["load_average_end"] = list(load) if load else None
    report = {"results": results, "machine": machine, "float32_error": err,
              "settings": {"profile": PROFILE, "config": "test_stand", "noise": noise, "ticks": ticks,
                           "repeat": repeat, "numpy_seconds": seconds,
                           "step": "one scenario advanced by one controller period (measure, controller, "
                                   f"{model.substeps} plant substeps)"}}
    report["targets"] = targets(results)
    return report


def _parallel(r: dict, short: bool = True) -> str:
    """Where a JAX result ran: N pinned worker processes ("Np") or N host devices of this process ("Nd")."""
    if r.get("workers", 1) > 1:
        return f"{r['workers']}p" if short else f"{r['workers']} pinned processes"
    return f"{r['devices']}d" if short else f"{r['devices']} device(s)"


def ns_per_step_and_core(r: dict) -> float:
    """A JAX result's time per scenario-step on one core, ns: its rate shared over the cores it ran on (its
    pinned worker processes, or its host devices)."""
    return 1e9 * max(r.get("workers", 1), r.get("devices", 1)) / r["scenario_steps_per_s"]


def _row(results, impl, dtype, batch):
    return next((r for r in results if (r["impl"], r["dtype"], r["batch"]) == (impl, dtype, batch)), None)


def _rate(results, impl, dtype, batch):
    r = _row(results, impl, dtype, batch)
    return None if r is None else r["scenario_steps_per_s"]


def targets(results) -> dict:
    """The issue's targets at batch 10 000, float64: the specialised tick's ns per scenario-step and core
    (TARGET_NS_PER_STEP, for a Zen 3 core: judge it on one), and JAX over the vectorised numpy step."""
    jax64 = _rate(results, "jax", "float64", 10_000)
    spec = _row(results, "jax-specialised", "float64", 10_000)
    np64 = _rate(results, "numpy-vectorised", "float64", 10_000)
    ns = None if spec is None else ns_per_step_and_core(spec)
    general = _row(results, "jax", "float64", 10_000)
    out = {"ns_per_step_target": TARGET_NS_PER_STEP, "speedup_target": TARGET_SPEEDUP,
           "jax_float64_batch_10000": jax64,
           "specialised_ns_per_step_and_core": ns,
           "general_ns_per_step_and_core": None if general is None else ns_per_step_and_core(general),
           "speedup_vs_numpy_vectorised": jax64 / np64 if jax64 and np64 else None}
    out["ns_per_step_met"] = None if ns is None else ns <= TARGET_NS_PER_STEP
    out["speedup_met"] = None if out["speedup_vs_numpy_vectorised"] is None else \
        out["speedup_vs_numpy_vectorised"] >= TARGET_SPEEDUP
    return out


def format_report(report: dict) -> str:
    """The results as a table (rates side by side per dtype and batch), then the float32 error."""
    res = report["results"]
    m = report["machine"]
    lines = [f"derot bench: {report['settings']['config']}, {report['settings']['profile']}, "
             f"noise {'on' if report['settings']['noise'] else 'off'}; {report['settings']['step']}",
             f"machine: {cpu_line(m)}, {m['cores']} cores, JAX {m['jax']} on {m['jax_devices']} host device(s), "
             f"numpy {m['numpy']}; load average {_load(m.get('load_average_start'))} -> "
             f"{_load(m.get('load_average_end'))} (shared machine: rates are noisy)",
             "",
             f"{'dtype':8s} {'batch':>6s}  {'jax':>10s} {'jax-spec':>10s} {'numpy-vec':>10s} {'numpy-loop':>10s}  "
             f"{'jax/vec':>8s} {'spec/jax':>8s}  {'compile':>8s} {'par':>3s}",
             ]
    dtypes = list(dict.fromkeys(r["dtype"] for r in res))
    batches = list(dict.fromkeys(r["batch"] for r in res))
    for dtype in dtypes:
        for batch in batches:
            j, js, v, lp = (_rate(res, i, dtype, batch) for i in IMPLS)
            jr = _row(res, "jax", dtype, batch) or _row(res, "jax-specialised", dtype, batch)
            if j is None and js is None and v is None and lp is None:
                continue
            ratio = f"{j / v:.1f}x" if j and v else "-"
            gain = f"{js / j:.2f}x" if j and js else "-"
            compile_s = f"{jr['compile_s']:.2f} s" if jr else "-"
            devices = _parallel(jr) if jr else "-"
            lines.append(f"{dtype:8s} {batch:6d}  {_f(j):>10s} {_f(js):>10s} {_f(v):>10s} {_f(lp):>10s}  "
                         f"{ratio:>8s} {gain:>8s}  {compile_s:>8s} {devices:>3s}")
    lines.append("(scenario-steps per second, best of the interleaved repeats; jax-spec: the tick with the shared "
                 "parameters compiled in, spec/jax its gain; compile: JAX jit compile time; "
                 "par: JAX in N pinned worker processes (Np) or on N host devices of one process (Nd))")
    t = report["targets"]
    if t["specialised_ns_per_step_and_core"] is not None:
        general = t["general_ns_per_step_and_core"]
        lines.append(f"target: specialised tick <= {TARGET_NS_PER_STEP:.0f} ns per scenario-step and core at batch "
                     f"10000 float64 (on a Zen 3 core; this CPU: {m['cpu']}): "
                     f"{t['specialised_ns_per_step_and_core']:.0f} ns"
                     + (f" (general tick {general:.0f} ns)" if general else "")
                     + f" -> {'met' if t['ns_per_step_met'] else 'MISSED'}")
    if t["speedup_vs_numpy_vectorised"] is not None:
        lines.append(f"target: >= {TARGET_SPEEDUP:.0f}x the vectorised numpy step (same run): "
                     f"{t['speedup_vs_numpy_vectorised']:.1f}x -> {'met' if t['speedup_met'] else 'MISSED'}")
    e = report.get("float32_error")
    if e:
        lines.append(f"float32 vs float64 ({e['batch']} scenarios x {e['ticks']} ticks, noise off): max |rms error "
                     f"difference| = {e['max_abs_rms_difference_arcsec']:.3g} arcsec (rms there "
                     f"{e['rms_float64_arcsec_at_max']:.3g} arcsec; max relative {e['max_relative_rms_difference']:.2g})")
    return "\n".join(lines)


def _f(x):
    return "-" if x is None else f"{x:.3g}"


def _load(load):
    return "?" if not load else f"{load[0]:.1f}"
