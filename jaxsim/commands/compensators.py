"""Compare friction compensators on the same held-out scenarios, per regime (docs/rl.md).

Runs (a) the classical controller without compensation, (b) with the model-based LuGre
compensation, its friction model the configuration's nominal one, (c) the oracle bound
lugre_exact (the LuGre compensation with each scenario's own LuGre levels: labelled so, not a
compensator a derotator could have) and (d) each learned compensator (--models; default: the
checkpoints shipped in jaxsim/rl/data) on --n simulated scenarios per regime of the environment's
scenario space (jaxsim.rl.scenarios.REGIMES: stick_slip, near_zenith, rate_reversal,
friction_change, easy_sky) with seed --scenario-seed (default 0, disjoint from the training seed 1).
Each scenario runs as a campaign runs it: --pre-roll s from rest (not counted, default 10), then the
--exposure (default 120 s), batched JAX (vmap over scenarios). Judged as the campaign judges: the
cryostat error (preset track minus the cryostat's angle, support twist included), its rms about
the exposure mean and its PtV (pass: rms <= 2 arcsec, PtV <= 6 arcsec, never at the torque limit).
Prints, overall and per regime, the rms and PtV quantiles and pass fractions, and the paired
statistics of every compensator against the classical controller and the nominal LuGre one:
Wilcoxon signed-rank p, the median rms difference with its bootstrap 95 % interval and the
matched-pairs rank-biserial effect size. --out DIR writes results.json, scenarios.csv, cdf.png and
paired_differences.png; --json prints the JSON result alone on stdout.

Examples:
  derot compensators                                   # 200 per regime x 130 s, 4 compensators (10-18 min, 2 cores)
  derot compensators --n 16 --exposure 10 --out out/comp
  derot compensators --models out/residual.npz out/sac.zip --json
"""

from __future__ import annotations

import json
import math
import os
import sys

from . import nonnegative_int, positive_int

NAME = "compensators"
HELP = "classical vs LuGre vs learned friction compensators on held-out scenarios, with paired statistics"


def host_devices(args) -> int:
    return args.devices


def _seconds(text: str) -> float:
    import argparse

    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of seconds, got '{text}'") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"expected a positive number of seconds, got '{text}'")
    return value


def add_arguments(parser) -> None:
    parser.add_argument("--models", nargs="*", default=None, metavar="M",
                        help="learned compensators: checkpoints (.npz, derot rl train --algo diffsim) or SB3 "
                             "models (.zip with their .json); default: the shipped ones; none given: only "
                             "classical and lugre")
    parser.add_argument("--n", type=positive_int, default=200,
                        help="held-out scenarios per regime (default 200; 5 regimes)")
    parser.add_argument("--scenario-seed", type=nonnegative_int, default=0,
                        help="campaign seed of the held-out scenarios (default 0; must differ from the models' "
                             "training seed)")
    from ..campaign.spec import CampaignSpec

    pre_roll, exposure = CampaignSpec.pre_roll, CampaignSpec.exposure  # the campaign's defaults, s
    parser.add_argument("--pre-roll", type=_seconds, default=pre_roll,
                        help=f"s tracked from rest before the exposure, not counted (default {pre_roll:g}, the campaign's)")
    parser.add_argument("--exposure", type=_seconds, default=exposure,
                        help=f"s of exposure over which rms and PtV are taken (default {exposure:g}, the campaign's)")
    parser.add_argument("--lanes", type=positive_int, default=1024, help="scenarios per compiled call (default 1024)")
    parser.add_argument("--out", default=None, metavar="DIR",
                        help="write results.json, scenarios.csv, cdf.png, paired_differences.png here")
    parser.add_argument("--json", action="store_true", help="print the JSON result alone on stdout")
    parser.add_argument("--devices", type=positive_int, default=os.cpu_count() or 1,
                        help="host (CPU) devices the scenarios are sharded over (default: the CPU count, as derot "
                             "campaign; XLA_FLAGS set before JAX starts)")
    parser.add_argument("--quiet", action="store_true", help="no progress bars")


def _table(title: str, compensators: dict, pairs: list) -> None:
    print(f"\n{title}")
    heads = ("rms p50", "rms p90", "rms max", "PtV p50", "PtV max")
    print(f"  {'compensator':<20}" + "".join(f"{h + ' [arcsec]':>17}" for h in heads) + f"{'pass [%]':>10}")
    for name, c in compensators.items():
        r, p = c["rms_arcsec"], c["ptv_arcsec"]
        cells = "".join(f"{v:>17.4g}" if v is not None else f"{'-':>17}"
                        for v in (r["p50"], r["p90"], r["max"], p["p50"], p["max"]))
        print(f"  {name:<20}" + cells + f"{100 * (c['pass_fraction'] or 0):>10.1f}")
    print("  pairs (a - b): median rms difference [arcsec] [bootstrap 95 % interval], Wilcoxon signed-rank p, "
          "matched-pairs rank-biserial (-1..1; < 0: a better); PtV's median difference [arcsec]:")
    for q in pairs:
        print(f"    {q['a']} - {q['b']}: {q['median_diff_arcsec']:+.3g} [{q['ci95'][0]:+.3g}, {q['ci95'][1]:+.3g}], "
              f"p = {q['wilcoxon_p']:.3g}, r = {q['effect_size']:+.3f}; PtV {q['ptv']['median_diff_arcsec']:+.3g}")


def run(args) -> int:
    from ..cli import UserError, check_output_dir
    from ..rl.compare import ALPHA, BASELINES, EASY, public, run_comparison, shipped_models, write_outputs

    if args.out is not None:
        check_output_dir(args.out, "--out")  # before the simulations, not after them
    models = [str(m) for m in shipped_models()] if args.models is None else args.models
    try:
        result = run_comparison(models, args.n, args.pre_roll, args.exposure, args.scenario_seed, args.lanes,
                                progress=not (args.quiet or args.json))
    except (ValueError, OSError) as exc:
        raise UserError(str(exc)) from None
    files = write_outputs(result, args.out) if args.out else []
    if args.json:
        print(json.dumps(public(result), indent=2))
        return 0
    print(f"{result['scenarios']} held-out scenarios (seed {result['held_out_seed']}, {args.n} per regime), "
          f"{args.pre_roll:g} s pre-roll + {args.exposure:g} s exposure; judged on the cryostat error (support twist "
          f"included): rms about the exposure mean and PtV [arcsec]; pass: rms <= {result['requirement']['rms_arcsec']:g} "
          f"arcsec, PtV <= {result['requirement']['ptv_arcsec']:g} arcsec, never at the torque limit; lugre_exact is an "
          "oracle bound (each scenario's own LuGre levels), not a compensator")
    _table("overall", result["compensators"], result["pairs"])
    for name, reg in result["regimes"].items():
        _table(f"{name} ({reg['n']} scenarios: {reg['description']})", reg["compensators"], reg["pairs"])
    if result["verdict"]:
        print(f"\ntarget: lower cryostat rms than {' and '.join(BASELINES)} on every hard regime (Wilcoxon p < {ALPHA:g}, "
              f"median difference < 0), not worse than either on {EASY} (p < {ALPHA:g}):")
    for name, v in result["verdict"].items():
        print(f"  {name}: {'MEETS the target' if v['meets_target'] else 'does not meet the target'}; hard regimes won: "
              f"{', '.join(v['hard_regimes_won']) or 'none'}; lost: {', '.join(v['hard_regimes_lost']) or 'none'}; "
              f"easy_sky lost to: {', '.join(v['easy_sky_lost_to']) or 'neither'}")
    for f in files:
        print(f"wrote {f}", file=sys.stderr)
    return 0
