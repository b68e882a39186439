"""Fit the base parameters and added effects to runs; write the fitted configuration.

The friction (Fc, Fv; Fs, vs with a Stribeck dip) and load inertia are refitted,
then each --add EFFECT joins and base + effects are fitted together (Levenberg-
Marquardt through the JAX replay: linear least squares where the effect is linear
in its parameters). --add EFFECT:key,key fits only those parameters (e.g.
friction_asymmetry:coulomb, a force offset while moving). The configuration
written is usable wherever one is (derot compare --config FITTED.toml, derot
simulate --config FITTED.toml): fitted values with their source, the effects as
[effects.NAME] tables, and the effect files of the user's effects among them (--effect-file)
as effect_files with their sha256, so that the configuration loads them again.

Without a torque channel (no tau_motor column) the base refit is skipped, with the
reason, and the --add effects are fitted on the tracking channel (closed-loop replays:
minutes); without --add there is then nothing to fit (exit status 2). Channels a run's
columns do not allow are reported as skipped. Runs that allow no channel (t and theta
only): exit status 2, one line saying what to add, nothing written.

Where the runs have both a torque and a tracking channel, the load inertia is refitted last on
the tracking channel with the other parameters held (the torque channel's is biased by the band
encoder's noise in its acceleration); it is taken only where the tracking cost falls, the value
stays within 5 % and no channel loses more than 10 in BIC units, and both values are printed.
--no-tracking turns this step off.

JSON: before (the configuration as given) and after (fitted), each channel's rms and
relative error; noise_floor; units; params {NAME: {value, std, unit[, fitted_on]}}; skipped
{channel: reason}; fitted_on; inertia_on_tracking {value, std, before, before_std, accepted,
refused, loss, tracking_rms_before, tracking_rms_after}; steps of the loop.

Progress on stderr (--quiet: none); stdout holds the tables or the JSON only.

Examples:
  derot fit runs/*.csv --config test_stand --add backlash --out out/fitted.toml --plot out/steps.png
  derot fit ../shared/data/emps/emps_estimation.csv --config emps --add friction_asymmetry --out out/emps_fit.toml --json
"""

from __future__ import annotations

NAME = "fit"
HELP = "fit friction and added effects to runs, write the fitted configuration"


def add_arguments(p):
    from .diagnosis_common import add_run_arguments

    add_run_arguments(p)
    p.add_argument("--add", action="append", default=[], metavar="EFFECT[:key,...]",
                   help="an effect to add and fit (repeatable; derot effects lists them); :key,... fits only those "
                        "parameters")
    p.add_argument("--out", required=True, metavar="FITTED.toml", help="where to write the fitted configuration")
    p.add_argument("--name", help="name of the fitted configuration (default: the output file's stem)")
    p.add_argument("--plot", metavar="FIGURE.png",
                   help="figure of each channel's residual at each step (nominal, refit, + effect ...) and its rms "
                        "against the noise floor")


def run(args) -> int:
    import json
    from pathlib import Path

    from jaxsim.cli import UserError

    from .diagnosis_common import channel_plan, load, table, value_with_error

    config, runs, names = load(args)
    add, only = [], {}
    for spec in args.add:
        name, _, keys = spec.partition(":")
        if name in add:
            raise UserError(f"--add {name} given twice")
        add.append(name)
        if keys.strip():
            only[name] = tuple(k.strip() for k in keys.split(",") if k.strip())
    plan = channel_plan(args, config, runs, names)
    if not plan.formed():
        raise UserError(plan.missing())

    from jaxsim.diagnosis import Analysis
    from jaxsim.diagnosis.configio import fitted_config_text, write_fitted_config
    from jaxsim.diagnosis.plots import plot_steps
    from jaxsim.progress import stages

    analysis = Analysis(config, runs, names, tracking=not args.no_tracking)
    analysis.check_fit(add, only)  # refused before the progress bar starts: one line on stderr
    out = Path(args.out)
    with stages("fit", total=1, quiet=args.quiet) as progress:
        result, steps, state = analysis.fit(add, only=only, progress=progress)
        progress.expect(1 + bool(args.plot))
        progress(f"write {out.name}")
        sources = {}
        where = ", ".join(Path(n).name for n in names)
        for label, v in result["params"].items():
            std = v["std"] if not isinstance(v["std"], list) else max(v["std"])
            held = ", on the tracking channel, the other parameters held" if "fitted_on" in v else ""
            sources[label] = f"derot fit on {where} (std {std:.3g} {v['unit']}{held})".replace(" )", ")")
        text = fitted_config_text(config, state.params, sources, list(config.effects) + add,
                                  args.name or out.stem, f"{config.name} fitted by derot fit to {where}"
                                  + (f" with {', '.join(add)}" if add else ""), directory=out.parent)
        write_fitted_config(out, text)
        if args.plot:
            progress(f"plot {Path(args.plot).name}")
            plot_steps(steps, Path(args.plot), title=f"derot fit: {config.name} on {where}")
    if args.json:
        print(json.dumps(result, indent=1))
        return 0
    if "base_fit_skipped" in result:
        print(f"base refit: skipped, {result['base_fit_skipped']}")
    for st in steps:
        print(f"-- {st.label}")
        print(table({ch: s.as_dict() for ch, s in st.stats.items()}, result["skipped"] if st is steps[0] else None))
    print(f"\nfitted parameters (on the {' and '.join(result['fitted_on'])} channel"
          f"{'s' if len(result['fitted_on']) > 1 else ''}):")
    for k, v in result["params"].items():
        where_fitted = f"  (on the {v['fitted_on']} channel)" if "fitted_on" in v else ""
        print(f"  {k:<32} {value_with_error(v['value'], v['std'], v['unit'])}{where_fitted}")
    if "inertia_on_tracking" in result:
        it = result["inertia_on_tracking"]
        unit = result["params"]["load.inertia"]["unit"]
        print(f"  load inertia on the torque channel {value_with_error(it['before'], it['before_std'], unit)}; "
              f"on the tracking channel {value_with_error(it['value'], it['std'], unit)} "
              + ("(taken; its error with the other parameters held)" if it["accepted"]
                 else "(not taken: " + "; ".join(it["refused"]) + ")"))
    print(f"\nwrote {out}" + (f" and {args.plot}" if args.plot else ""))
    return 0
