"""List the registered physical effects and their parameters (with units and meaning).

Effects are added to a simulation with --effect NAME[:key=value,...]; at their
default parameters they leave the plant unchanged. A parameter's range is its physical
bounds (values outside are refused, fitted values kept inside); a campaign sweeps any
parameter as "NAME.PARAM" (or "NAME.PARAM[i]") in [space]. On a linear axis read rad as
m and N m as N.

Examples:
  derot effects
  derot effects backlash
"""

from __future__ import annotations

import math

NAME = "effects"
HELP = "list the registered physical effects and their parameters"


def add_arguments(p):
    p.add_argument("name", nargs="?", help="show only this effect")


def run(args) -> int:
    from jaxsim.cli import UserError
    from jaxsim.effects import REGISTRY

    names = sorted(REGISTRY)
    if args.name:
        if args.name not in REGISTRY:
            import difflib

            close = difflib.get_close_matches(args.name, names, 1)
            raise UserError(f"unknown effect '{args.name}'" + (f"; did you mean '{close[0]}'?" if close else "")
                            + f" (registered: {', '.join(names)}; 'derot effects' lists them all)")
        names = [args.name]
    for name in names:
        effect = REGISTRY[name]
        needs = f"  (needs: {', '.join(effect.requires)})" if effect.requires else ""
        print(f"{name}: {effect.summary}{needs}")
        for key, spec in effect.parameters.items():
            default = list(spec.default) if isinstance(spec.default, tuple) else spec.default
            lo, hi = spec.bounds
            bounds = "" if (lo, hi) == (-math.inf, math.inf) else f"  (range [{lo:g}, {hi:g}] {spec.unit})"
            print(f"    {key:<18} default {str(default):<28} [{spec.unit}]  {spec.meaning}{bounds}")
    return 0
