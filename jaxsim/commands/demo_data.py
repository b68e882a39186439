"""Simulated test-stand runs with hidden effects, to rehearse the diagnosis loop on.

Each scenario is a directory of runs (constant +-0.3 rad/s over a full revolution,
constant +-0.01 rad/s, reversals, the sine-velocity profile; 1 kHz, sensor noise as
configured, the friction 5-10 % off the configuration) with one or two effects hidden
in the plant; the truth goes to truth.json, apart from the runs. Scenarios: none,
one per registered effect, pair (position_friction + backlash), cable_wrap and
thermal_drift (effects the library does not define: diagnose should report them
unexplained, docs/diagnosis.md), or custom effects with --effect.

Examples:
  derot demo-data out/demo                      # every scenario
  derot demo-data out/demo --scenario backlash
  derot demo-data out/demo --effect "mesh_ripple:amplitude=[10 0],phase=[0 0]"
"""

from __future__ import annotations

NAME = "demo-data"
HELP = "simulate test-stand runs with hidden effects (truth written separately)"


def add_arguments(p):
    p.add_argument("outdir", metavar="OUTDIR", help="directory for the scenarios (one subdirectory each)")
    p.add_argument("--scenario", action="append", default=[], metavar="NAME",
                   help="scenario to write (repeatable): none, pair, an effect name, or cable_wrap / thermal_drift "
                        "(outside the library); default: all")
    p.add_argument("--effect", action="append", default=[], metavar="NAME[:key=value,...]",
                   help="hide these effects instead (repeatable), written as scenario 'custom'")
    from .simulate import seed

    p.add_argument("--seed", type=seed, default=0, help="seed of the sensor noise (default 0)")


def run(args) -> int:
    from jaxsim.cli import UserError, check_output_dir

    outdir = check_output_dir(args.outdir, "OUTDIR")
    if args.effect and args.scenario:
        raise UserError("--scenario and --effect exclude each other: --effect writes its own scenario 'custom'")
    from jaxsim.config import load_config
    from jaxsim.diagnosis.demo import scenarios, write_scenario
    from jaxsim.mechanics import Structure

    from .simulate import parse_effect_options

    available = scenarios()
    if args.effect:
        config = load_config("test_stand")  # the configuration write_scenario simulates
        structure = Structure(config.has("transmission"), config.has("support"), config.has("cold_structure"))
        todo = {"custom": parse_effect_options(args.effect, structure)}
    else:
        names = args.scenario or list(available)
        unknown = [n for n in names if n not in available]
        if unknown:
            import difflib

            close = difflib.get_close_matches(unknown[0], available, 1)
            raise UserError(f"--scenario {unknown[0]}: unknown scenario"
                            + (f"; did you mean '{close[0]}'?" if close else "")
                            + f" (known: {', '.join(available)})")
        todo = {n: available[n] for n in names}
    for name in todo:
        check_output_dir(outdir / name, "OUTDIR")
    import sys

    from jaxsim.progress import progress_bar

    with progress_bar(len(todo), "demo-data", "scenario") as bar:  # ~10 s each, the first with the compilation
        for name, hidden in todo.items():
            bar.set_postfix_str(name)
            write_scenario(outdir / name, hidden, seed=args.seed)
            bar.write(f"wrote {outdir / name} (hidden: {', '.join(hidden) or 'nothing'})", file=sys.stdout)
            bar.advance(1)
    return 0
