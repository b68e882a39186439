"""Campaign benchmark (issue 4, item 7): the default sky sweep at full size, timed end to end.

    python benchmarks/campaign_bench.py                     # 10 000 scenarios x (10 s pre-roll + 120 s)
    python benchmarks/campaign_bench.py --n 1024 --exposure 20
    python benchmarks/campaign_bench.py --json bench.json   # the figures as JSON too
    python benchmarks/campaign_bench.py --ticks specialised # the specialised tick alone

What it runs: `jaxsim.campaign.run_campaign` on the default sky sweep (micado; dec x ha x
friction draws, Sobol; position-dependent friction and backlash compiled in) with `--n`
scenarios of `--pre-roll` + `--exposure` seconds, in this fresh process, into a temporary
directory (or `--out`): wall time from the start of the campaign to summary.json,
compilation included (the first chunk holds it; the script prints the first chunk's
time apart), and scenario-steps/s (simulated scenarios x ticks / wall; one step = one
scenario advanced one 1 ms controller period). It runs the campaign twice in the same process, with
the general tick (every parameter a run-time argument: spec tick = "general") and with the
specialised one (the parameters the scenarios share compiled in, jaxsim.specialise: the default),
and prints both side by side; the target is judged on the specialised one.

The vectorised numpy step, in the same run, for the ratio: `jaxsim.numpy_reference.
run_vectorised` on the same micado configuration and tick (sensors, controller, 4 plant
substeps; noise drawn by numpy), `--numpy-batch` scenarios x `--numpy-ticks` ticks (a small
run: the full campaign would take hours), and its rate scaled to the campaign's steps.
The numpy reference implements the base model only (no effects) and closed-form profiles,
so it runs the sine-velocity profile without position friction or backlash: a cheaper tick
than the campaign's, so the ratio is a lower bound of JAX's advantage.

XLA: the script asks for `--devices` host devices (default: the CPU count) and the code
generation flags of `derot bench` (jaxsim.runtime.xla_flags) through XLA_FLAGS before JAX
starts; flags already in XLA_FLAGS win. Called after JAX started (a test), it runs on the
devices there are and says so. The machine may be shared: the load average before and
after is printed.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time

TARGET_WALL_S = 150.0  # issue 18: 10 000 scenarios x 120 s in <= 150 s on 2 cores, the specialised tick (was 300)
TICKS = ("general", "specialised")  # jaxsim.campaign.spec.TICKS, in timing order: the baseline first
FULL_STEPS = 10_000 * 130_000  # scenario-steps of the full campaign (10 s pre-roll + 120 s, 1 ms ticks)
NUMPY_PROFILE = "sine-velocity"


def _load() -> str:
    try:
        return " ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:
        return "unknown"


def configure_xla(devices: int) -> str:
    """derot's process policy (jaxsim.runtime.apply): XLA_FLAGS for `devices` host devices and the CPU
    code generation, before JAX starts, and float64."""
    from jaxsim import runtime

    return runtime.apply(devices)[1]


def campaign_spec(n: int, exposure: float, pre_roll: float, lanes: int | None, seed: int, tick: str = "specialised"):
    import dataclasses

    from jaxsim.campaign import load_spec
    from jaxsim.campaign.spec import check_spec

    base = load_spec()  # the default sky sweep; lanes None: its lanes (automatic: from n and the devices)
    spec = dataclasses.replace(base, name="campaign-bench", n=n, seed=seed, exposure=exposure, pre_roll=pre_roll, tick=tick,
                               lanes=min(lanes, n) if lanes else base.lanes, source="benchmarks/campaign_bench.py")
    return check_spec(spec, "benchmarks/campaign_bench.py")


def time_campaign(spec, out, quiet: bool) -> dict:
    """Run the campaign; wall time (compilation included) and the steady rate without compilation:
    from the later chunks, or (one chunk only) from running chunk 0 again, warm."""
    import dataclasses

    import xarray as xr

    from jaxsim.campaign import run_campaign, run_chunk
    from jaxsim.campaign.layout import chunk_ids, chunk_path, n_chunks

    t0 = time.perf_counter()
    result = run_campaign(spec, out, quiet=quiet)
    wall = time.perf_counter() - t0
    s = result.summary
    laid = dataclasses.replace(spec, lanes=s["chunks"]["lanes"], chunk_size=s["chunks"]["size"])
    chunk_wall = []
    for i in range(n_chunks(laid)):
        with xr.open_dataset(chunk_path(out, i), engine="netcdf4") as ds:
            chunk_wall.append(float(ds.attrs["wall_s"]))
    simulated = result.dataset["simulated"].values
    per_chunk_sim = [int(simulated[chunk_ids(laid, i)].sum()) for i in range(len(chunk_wall))]
    ticks = s["scenario_steps"] / max(s["n_simulated"], 1)
    if len(chunk_wall) > 1 and sum(per_chunk_sim[1:]):
        steady = sum(per_chunk_sim[1:]) * ticks / sum(chunk_wall[1:])
        warm_first = per_chunk_sim[0] * ticks / steady
        how = f"chunks 2..{len(chunk_wall)}"
    else:
        t1 = time.perf_counter()
        run_chunk(laid, 0)
        warm_first = time.perf_counter() - t1
        steady = per_chunk_sim[0] * ticks / warm_first
        how = "chunk 1 run again, warm"
    steps = int(s["scenario_steps"])
    return {"wall_s": wall, "scenario_steps": steps, "scenario_steps_per_s": steps / wall,
            "steady_steps_per_s": steady, "steady_from": how,
            "compile_s": max(chunk_wall[0] - warm_first, 0.0), "first_chunk_s": chunk_wall[0],
            "n_scenarios": s["n_scenarios"], "n_simulated": s["n_simulated"], "n_flagged": s["n_flagged"],
            "pass_fraction": s["pass_fraction"], "pass_probability_sky": s["pass_probability_sky"],
            "cryostat_rms_arcsec": s["cryostat_rms_arcsec"], "chunks": s["chunks"],
            "devices": s["devices"]}


def time_numpy(batch: int, ticks: int, repeat: int = 2) -> dict:
    import numpy as np

    from jaxsim import numpy_reference as nr
    from jaxsim.config import load_config
    from jaxsim.model import make_model
    from jaxsim.profiles import profile_params

    model, params = make_model(load_config("micado"))
    consts = nr.prepare(model, params, np.float64)
    base = {k: float(v) for k, v in profile_params(NUMPY_PROFILE).items()}
    pp = {k: np.full(batch, v) for k, v in base.items()}
    pp["velocity"] = base["velocity"] * np.linspace(0.2, 1.0, batch)
    rng = np.random.default_rng(0)
    best = float("inf")
    finite = True
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = nr.run_vectorised(model, params, NUMPY_PROFILE, pp, ticks, batch=batch, rng=rng, consts=consts)
        best = min(best, time.perf_counter() - t0)
        finite &= bool(np.all(out["finite"]))
    return {"batch": batch, "ticks": ticks, "best_s": best, "scenario_steps_per_s": batch * ticks / best,
            "finite": finite, "profile": NUMPY_PROFILE, "model": "micado, no effects", "substeps": model.substeps}


def gpu_notes() -> list[str]:
    return [
        "The hot path (jaxsim.simulate.run_ticks: plant, friction, effects, controller, field profile) is pure "
        "jax.numpy under jit/vmap/lax.scan: no host callbacks, no numpy, no CPU-only primitives; it runs on a GPU "
        "unchanged (float64).",
        "Per block the host does set-up in numpy (design rows, noise keys) and reads the statistics back once; "
        "progress syncs once per segment (10 s of simulated time): negligible next to the scan.",
        "CPU-specific, outside the hot path: --xla_force_host_platform_device_count and XLA's CPU codegen flags "
        "(ignored on a GPU; there the GPUs are the devices), and the automatic chunk size reads host memory "
        "(layout.available_memory), not the GPU's.",
        "What a GPU run needs: far more lanes per compiled call (lanes is part of the spec and of the results' "
        "bits): a scan of 130 000 ticks costs kernel launches per tick whatever the width, so 512 lanes would "
        "leave an H100 idle; lanes = 4096..10 000 (one block: the whole campaign) makes it one scan.",
        "float64 stays (angles of order pi at arcsec accuracy): fine on H100/H200-class GPUs (full-rate FP64), "
        "slow on consumer GPUs (FP64 at 1/32..1/64 rate).",
    ]


def _campaign_lines(c: dict, tick: str) -> list[str]:
    return [
        f"  {tick} tick: wall {c['wall_s']:.1f} s, compilation included ("
        + (f"about {c['compile_s']:.1f} s of it: the first chunk's {c['first_chunk_s']:.1f} s less its share at the "
           "steady rate)" if c["compile_s"] >= 1.0 else
           f"the first chunk took {c['first_chunk_s']:.1f} s, no longer than the others: the load changed during the "
           "run, compilation (~10 s) is not separable)"),
        f"    {c['scenario_steps']:.4g} scenario-steps / wall -> {c['scenario_steps_per_s']:.3g} scenario-steps/s; "
        f"steady (no compilation, {c['steady_from']}): {c['steady_steps_per_s']:.3g} scenario-steps/s",
    ]


def format_report(r: dict) -> str:
    c, npy = r["campaign"], r["numpy"]
    runs = r["runs"]
    lines = [
        f"campaign-bench: {c['n_scenarios']} scenarios x ({r['pre_roll_s']:g} s pre-roll + {r['exposure_s']:g} s "
        f"exposure) on micado, default sky sweep, {r['lanes']} lanes, chunks of {c['chunks']['size']}",
        f"  {r['xla']}",
        f"  machine: {r['cpu']}; devices: {', '.join(c['devices'])}",
        f"  simulated {c['n_simulated']} (flagged {c['n_flagged']}); pass fraction {100 * (c['pass_fraction'] or 0):.1f} % "
        f"of the scenarios, {100 * (c['pass_probability_sky'] or 0):.1f} % over the sky (strata weighted)",
    ]
    for tick, run in runs.items():
        lines += _campaign_lines(run, tick)
    if set(runs) == set(TICKS):
        g, sp = runs["general"], runs["specialised"]
        lines.append(f"  specialised / general: {g['wall_s'] / sp['wall_s']:.2f}x faster (wall), "
                     f"{sp['steady_steps_per_s'] / g['steady_steps_per_s']:.2f}x (steady)")
    lines += [
        f"numpy vectorised step (same run): {npy['scenario_steps_per_s']:.3g} scenario-steps/s "
        f"({npy['batch']} scenarios x {npy['ticks']} ticks in {npy['best_s']:.2f} s, best of 2; {npy['model']}, "
        f"{npy['profile']} profile: a cheaper tick than the campaign's)",
        f"  scaled to this campaign: {r['numpy_projected_s']:.4g} s ({r['numpy_projected_s'] / 3600:.2f} h); "
        f"JAX ({r['ticks'][-1]}) / numpy = {r['ratio']:.1f}x (wall, compilation included), {r['ratio_steady']:.1f}x (steady)",
        f"load average: {r['load_before']} before, {r['load_after']} after ({os.cpu_count()} CPUs; shared machine)",
    ]
    if r["full_size"]:
        verdict = "MET" if c["wall_s"] <= TARGET_WALL_S else "MISSED"
        lines.append(f"target: 10 000 scenarios x 120 s in <= {TARGET_WALL_S:.0f} s wall ({r['ticks'][-1]} tick): "
                     f"{c['wall_s']:.0f} s -> {verdict}")
    else:
        lines.append(f"target (10 000 x 130 s in <= {TARGET_WALL_S:.0f} s, {r['ticks'][-1]} tick): not run at full "
                     f"size; compilation + the full campaign's steps at the steady rate: ~{r['projected_full_s']:.0f} s")
    lines.append("GPU:")
    lines += [f"  - {g}" for g in gpu_notes()]
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="campaign_bench", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--n", type=int, default=10_000, help="scenarios (default 10000)")
    p.add_argument("--exposure", type=float, default=120.0, help="exposure, s (default 120)")
    p.add_argument("--pre-roll", type=float, default=10.0, help="pre-roll, s (default 10, the campaign's)")
    p.add_argument("--lanes", type=int, default=None,
                   help="lanes per compiled call (default: the default sky sweep's, automatic: 512 for 10 000 "
                        "scenarios on 2 devices; at most n)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--devices", type=int, default=os.cpu_count() or 1, help="CPU host devices (default: CPU count)")
    p.add_argument("--numpy-batch", type=int, default=256, help="scenarios of the numpy run (default 256)")
    p.add_argument("--numpy-ticks", type=int, default=300, help="ticks of the numpy run (default 300)")
    p.add_argument("--ticks", default=",".join(TICKS), metavar="T1,T2",
                   help="the ticks to time, in this order, among general (every parameter a run-time argument) and "
                        "specialised (the shared parameters compiled in, the campaign's default); default both; "
                        "the last one is judged against the target")
    p.add_argument("--out", help="campaign directory (default: a temporary one, removed; with two ticks, one "
                                 "subdirectory each)")
    p.add_argument("--json", metavar="PATH", help="also write the figures as JSON")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    args = p.parse_args(argv)
    if args.n < 1 or args.exposure <= 0 or args.pre_roll < 0 or args.numpy_batch < 1 or args.numpy_ticks < 1:
        p.error("--n, --exposure, --numpy-batch and --numpy-ticks must be positive, --pre-roll >= 0")
    ticks = [t.strip() for t in args.ticks.split(",") if t.strip()]
    if not ticks or set(ticks) - set(TICKS) or len(set(ticks)) != len(ticks):
        p.error(f"--ticks: give one or both of {', '.join(TICKS)}, each once (got {args.ticks!r})")

    load_before = _load()
    xla = configure_xla(args.devices)
    from jaxsim.bench import cpu_line, machine_info

    runs = {}
    with tempfile.TemporaryDirectory(prefix="campaign-bench-") as tmp:
        for tick in ticks:
            spec = campaign_spec(args.n, args.exposure, args.pre_roll, args.lanes, args.seed, tick)
            out = os.path.join(args.out or tmp, tick) if len(ticks) > 1 or not args.out else args.out
            runs[tick] = time_campaign(spec, out, args.quiet)
    campaign = runs[ticks[-1]]
    numpy = time_numpy(args.numpy_batch, args.numpy_ticks)
    report = {
        "n": args.n, "exposure_s": args.exposure, "pre_roll_s": args.pre_roll, "lanes": campaign["chunks"]["lanes"], "xla": xla,
        "cpu": cpu_line(machine_info()), "ticks": ticks,
        "campaign": campaign, "runs": runs, "numpy": numpy,
        "numpy_projected_s": campaign["scenario_steps"] / numpy["scenario_steps_per_s"],
        "ratio": campaign["scenario_steps_per_s"] / numpy["scenario_steps_per_s"],
        "ratio_steady": campaign["steady_steps_per_s"] / numpy["scenario_steps_per_s"],
        "projected_full_s": campaign["compile_s"] + FULL_STEPS * campaign["n_simulated"] / campaign["n_scenarios"]
        / campaign["steady_steps_per_s"],
        "full_size": args.n >= 10_000 and args.exposure >= 120.0,
        "target_wall_s": TARGET_WALL_S, "load_before": load_before, "load_after": _load(), "cpus": os.cpu_count(),
    }
    print(format_report(report))
    if args.json:
        with open(args.json, "w", encoding="utf-8") as f:
            json.dump(report, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
