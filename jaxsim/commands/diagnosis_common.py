"""Shared arguments and loading for compare, diagnose and fit (not a subcommand)."""

from __future__ import annotations


def add_run_arguments(p):
    p.add_argument("runs", nargs="+", metavar="RUN.csv",
                   help="measured or simulated runs in the measurement format (shared/spec/measurement-format.md)")
    p.add_argument("--config", metavar="NAME|FILE.toml",
                   help="model configuration (derot config list) or a TOML file; default: the runs' sidecar 'config'")
    p.add_argument("--json", action="store_true", help="print the result as JSON on stdout instead of a table")
    p.add_argument("--no-tracking", action="store_true",
                   help="skip the tracking channel (the closed-loop replay of theta_ref)")


def load(args):
    """(config, runs, names) from the arguments; every run is read (and refused) before anything is done."""
    from jaxsim.cli import UserError
    from jaxsim.config import load_config
    from jaxsim.measurement import read_run

    runs = [read_run(path) for path in args.runs]
    name = args.config
    if name is None:
        named = {r.sidecar.get("config") for r in runs}
        if len(named) != 1 or None in named:
            raise UserError("give --config: the runs' sidecars do not name one configuration")
        name = named.pop()
    config = load_config(name)
    for r in runs:
        axis = r.sidecar.get("axis")
        if axis is not None and axis != config.axis:
            raise UserError(f"{r.path}: a {axis} run, but configuration {config.name} is {config.axis}")
    return config, runs, [str(p) for p in args.runs]


def table(channels: dict) -> str:
    lines = [f"{'channel':<10} {'rms':>12} {'unit':<5} {'relative':>9} {'noise floor':>12}"]
    for ch, s in channels.items():
        lines.append(f"{ch:<10} {s['rms']:>12.4g} {s['unit']:<5} {100 * s['relative_error']:>8.2f}% "
                     f"{s['noise_floor']:>12.4g}")
    return "\n".join(lines)
