"""The `derot` command: one console entry point, one module per subcommand.

Each module in `jaxsim.commands` (the subcommand's name, '-' read as '_') has `NAME`, `HELP`, `add_arguments(parser)` and
`run(args) -> int`. User errors (bad files, bad values) raise `UserError` or a
`ValueError` subclass and are printed as one line on stderr, exit status 2.
"""

from __future__ import annotations

import argparse
import importlib
import sys

COMMANDS = ["campaign", "simulate", "trajectory", "reproduce", "config", "effects", "bench", "rl", "compensators", "compare",
            "diagnose", "fit", "demo-data"]


class UserError(Exception):
    """A problem with the user's input: printed without a traceback."""


def build_parser() -> argparse.ArgumentParser:
    from jaxsim import __version__

    parser = argparse.ArgumentParser(
        prog="derot",
        description="Simulate, evaluate and diagnose telescope instrument derotators (JAX).",
    )
    parser.add_argument("--version", action="version", version=f"derot {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in COMMANDS:
        module = importlib.import_module(f"jaxsim.commands.{name.replace('-', '_')}")
        p = sub.add_parser(module.NAME, help=module.HELP, description=module.__doc__,
                           formatter_class=argparse.RawDescriptionHelpFormatter)
        module.add_arguments(p)
        p.set_defaults(_run=module.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    from jaxsim.config import ConfigError
    from jaxsim.measurement import MeasurementError
    from jaxsim.model import EffectError

    try:
        return int(args._run(args) or 0)
    except (UserError, ConfigError, EffectError, MeasurementError) as exc:
        print(f"derot {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"derot {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
