"""Which physical effect is the model missing?

First the configuration's nominal friction (Fc, Fv; Fs and vs where it has a
Stribeck dip) and the load inertia are refitted to the torque channel, so a merely
mis-identified Stribeck curve is not blamed on a missing effect. Then every
registered effect (derot effects) is fitted to the residuals of the torque and
kinematic channels (Levenberg-Marquardt through the JAX replay) and scored by BIC
with effective sample counts: score = -(delta BIC), significant above 10. Effects are named by
forward selection: the best significant one joins the model, the rest are scored
again. `missing` is empty when nothing is.

A candidate is named only if its fit is physical (inside the bounds its effect declares) and
identified (its parameters stand out of their standard errors), and only if it explains its channel
significantly better than the best generic term (a trend or harmonics in angle, velocity terms,
acceleration, time trends and spectral lines: 'vs generic' is its score less the generic term's, and
it must exceed 6, strong evidence in BIC units), and only if its fit leaves no other channel worse
((rms/floor)^2 up by more than 0.1: it would be fitting a distortion of the base) and it takes a tenth
of the excess over all channels together. A channel left above
1.2x its noise floor is reported as unexplained, with the shares of its excess each generic term
explains and a one-sentence hint: what an effect outside the library would have to look like
(--effect-file FILE.py adds one you write; docs/diagnosis.md).

Without a torque channel (no tau_motor column) the base refit is skipped, with the
reason, and the effects are scored on the channels that remain: the tracking channel,
closed-loop replays, batched (minutes: on EMPS 3 min against 33 s with the torque).
Channels a run's columns do not allow are reported as skipped, with the reason. Runs
that allow no channel (t and theta only): exit status 2, one line saying what to add.

Progress on stderr (--quiet: none); stdout holds the table or the JSON only.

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

    from jaxsim.cli import UserError

    from .diagnosis_common import channel_plan, load, table, value_with_error

    config, runs, names = load(args)
    plan = channel_plan(args, config, runs, names)
    if not plan.formed():
        raise UserError(plan.missing())

    from jaxsim.diagnosis import Analysis
    from jaxsim.progress import stages

    with stages("diagnose", total=1, quiet=args.quiet) as progress:
        progress("prepare (filters, model)")
        analysis = Analysis(config, runs, names, tracking=not args.no_tracking)
        result = analysis.diagnose(progress=progress)
    if args.json:
        print(json.dumps(result, indent=1))
        return 0
    print(f"configuration {config.name}, {len(runs)} run(s)")
    base = result["base_fit"]
    if "skipped" in base:
        print(f"base refit: skipped, {base['skipped']}")
    else:
        print("base refit (torque channel):")
        for k, v in base["params"].items():
            print(f"  {k:<28} {value_with_error(v['value'], v['std'], v['unit'])}")
    print(table(result["channels"], result["skipped"]))
    print(f"\ncandidates scored on the {' and '.join(result['scored_on'])} channel"
          f"{'s' if len(result['scored_on']) > 1 else ''} (score = -delta BIC, significant above 10):")
    width = max([20] + [len(c["effect"]) for c in result["candidates"]])
    print(f"{'effect':<{width}} {'channel':<10} {'explained':>9} {'score':>10} {'vs generic':>10}  significant")
    for c in result["candidates"]:
        # Why it is not named: the score and the margin over the generic terms stand in their own columns; the
        # shares of the excess are told where those pass (the core's `refused`, test by test).
        told = ("implausible", "worsens") if {"score", "generic"} & set(c["refused"]) else \
            ("implausible", "worsens", "excess", "total_excess")
        why = "".join(f" ({r})" for test, r in c["refused"].items() if test in told)
        print(f"{c['effect']:<{width}} {c['channel']:<10} {100 * c['explained_fraction']:>8.1f}% {c['score']:>10.1f} "
              f"{c['over_generic']:>10.1f}  {'yes' if c['significant'] else 'no'}{why}")
    print("\nmissing: " + (", ".join(result["missing"]) if result["missing"] else "nothing"))
    for u in result["unexplained"]:
        shares = u["signature"]["shares"]
        top = sorted((g for g in shares if shares[g] is not None), key=lambda g: -shares[g])[:3]
        print(f"unexplained: {u['channel']} at {u['rms_over_floor']:.2f}x its noise floor "
              f"({100 * u['excess_fraction']:.0f} % of its energy above the floor); "
              + ", ".join(f"{g} {100 * shares[g]:.0f} %" for g in top) + " of the excess")
        print(f"  {u['hint']}")
    return 0
