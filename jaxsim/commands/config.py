"""List the shipped configurations, or show one parameter by parameter.

A configuration is a TOML file in which every number has a value, a unit and a
source (a seed table or section, a catalogue, a data set, or "estimate: why");
see jaxsim/config.py for the schema and docs/configurations.md for the shipped
ones. Wherever a configuration name is accepted, the path of your own TOML file
is accepted too.

Examples:
  derot config list
  derot config show micado
  derot config show ./my_stand.toml --json
"""

from __future__ import annotations

import json
import sys

NAME = "config"
HELP = "list the shipped configurations or show one (value, unit, source of every parameter)"


def add_arguments(p):
    sub = p.add_subparsers(dest="config_command", metavar="ACTION", required=True,
                           help="list: the shipped configurations; show: one configuration, parameter by parameter")
    sub.add_parser("list", help="names of the shipped configurations with a one-line description",
                   description="Names of the shipped configurations with a one-line description.")
    show = sub.add_parser("show", help="every parameter of a configuration: section.key, value, unit, source",
                          description="Every parameter of a configuration as a table: section.key, value, "
                                      "unit (SI) and source.")
    show.add_argument("config", metavar="NAME|FILE.toml",
                      help="a shipped configuration name (see 'derot config list') or the path of a TOML file")
    show.add_argument("--json", action="store_true",
                      help="print the configuration as JSON (also each parameter's meaning) instead of a table")


def _structure(config) -> str:
    bodies = (["motor + Harmonic Drive (E1)"] if config.has("transmission") else ["motor (direct drive)"])
    bodies.append("load (GC)")
    if config.has("support"):
        bodies.append("support (BF)")
    if config.has("cold_structure"):
        bodies.append("cold structure (I)")
    n_dof = 1 + sum(config.has(s) for s in ("transmission", "support", "cold_structure"))
    return f"{n_dof} DOF {config.axis}: " + ", ".join(bodies)


def format_value(value) -> str:
    """Up to 10 significant digits; whole numbers without a decimal point; a list as [a, b, ...]."""
    if isinstance(value, (tuple, list)):
        return "[" + ", ".join(f"{v:.10g}" for v in value) + "]"
    return f"{value:.10g}"


def _list(out) -> int:
    from jaxsim.config import list_configs, load_config

    names = list_configs()
    width = max((len(n) for n in names), default=4)
    for name in names:
        config = load_config(name)
        out.write(f"{name:<{width}}  {config.description}\n")
    return 0


def _show(args, out) -> int:
    from jaxsim.config import load_config

    config = load_config(args.config)
    rows = list(config.rows()) + list(config.effect_rows())
    if args.json:
        doc = {
            "name": config.name,
            "description": config.description,
            "axis": config.axis,
            "torque_signal": config.torque_signal,
            "structure": _structure(config),
            "path": config.path,
            "parameters": [
                {"section": s, "key": k, "value": list(v) if isinstance(v, tuple) else v, "unit": u, "source": src,
                 "meaning": meaning}
                for s, k, v, u, src, meaning in rows
            ],
        }
        out.write(json.dumps(doc, indent=1) + "\n")
        return 0
    out.write(f"{config.name}: {config.description}\n")
    out.write(f"{_structure(config)}\n")
    out.write(f"tau_motor of its runs: the {config.torque_signal} torque\n")
    out.write(f"from {config.path}\n\n")
    table = [("parameter", "value", "unit", "source")]
    table += [(f"{s}.{k}", format_value(v), u, src) for s, k, v, u, src, _ in rows]
    w0 = max(len(r[0]) for r in table)
    w1 = max(len(r[1]) for r in table)
    w2 = max(len(r[2]) for r in table)
    for i, (a, b, c, d) in enumerate(table):
        out.write(f"{a:<{w0}}  {b:>{w1}}  {c:<{w2}}  {d}\n")
        if i == 0:
            out.write(f"{'-' * w0}  {'-' * w1}  {'-' * w2}  {'-' * 6}\n")
    return 0


def run(args) -> int:
    if args.config_command == "list":
        return _list(sys.stdout)
    return _show(args, sys.stdout)
