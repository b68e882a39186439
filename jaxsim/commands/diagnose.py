"""Which physical effect is the model missing?

First the configuration's nominal friction (Fc, Fv; Fs and vs where it has a
Stribeck dip) and the load inertia are refitted to the torque channel, so a merely
mis-identified Stribeck curve is not blamed on a missing effect. Then every
registered effect (derot effects) is fitted to the residuals of all channels
(Levenberg-Marquardt through the JAX replay) and scored by BIC with effective
sample counts: score = -(delta BIC), significant above 10. Effects are named by
forward selection: the best significant one joins the model, the rest are scored
again. `missing` is empty when nothing is.

Examples:
  derot diagnose runs/*.csv --config test_stand
  derot diagnose ../shared/data/emps/emps_estimation.csv --config emps --json
"""

from __future__ import annotations

NAME = "diagnose"
HELP = "refit the friction, score every registered effect as the missing one"


def add_arguments(p):
    from .diagnosis_common import add_run_arguments

    add_run_arguments(p)


def run(args) -> int:
    import json

    from jaxsim.diagnosis import Analysis

    from .diagnosis_common import load, table

    config, runs, names = load(args)
    analysis = Analysis(config, runs, names, tracking=not args.no_tracking)
    result = analysis.diagnose()
    if args.json:
        print(json.dumps(result, indent=1))
        return 0
    print(f"configuration {config.name}, {len(runs)} run(s)")
    print("base refit (torque channel):")
    for k, v in result["base_fit"]["params"].items():
        print(f"  {k:<28} {v['value']:>12.5g} +- {v['std']:.2g}")
    print(table(result["channels"]))
    print(f"\n{'effect':<20} {'channel':<10} {'explained':>9} {'score':>10}  significant")
    for c in result["candidates"]:
        print(f"{c['effect']:<20} {c['channel']:<10} {100 * c['explained_fraction']:>8.1f}% {c['score']:>10.1f}  "
              f"{'yes' if c['significant'] else 'no'}")
    print("\nmissing: " + (", ".join(result["missing"]) if result["missing"] else "nothing"))
    return 0
