"""The `derot` command: one console entry point, one module per subcommand.

Each module in `jaxsim.commands` (the subcommand's name, '-' read as '_') has `NAME`, `HELP`,
`add_arguments(parser)` and `run(args) -> int`, and may have `host_devices(args) -> int | None`:
the host (CPU) devices the command wants JAX to start with (None or no such function: XLA_FLAGS
left alone). User errors (bad files, bad values) raise `UserError` or a `ValueError` subclass
and are printed as one line on stderr, exit status 2.

Building the parser imports the command modules only, and those import no JAX at module level;
a command's options are added when the command is parsed or its help shown (some defaults live
in modules that import JAX). `main` then applies the process policy once (jaxsim.runtime.apply:
XLA_FLAGS for the command's host devices, float64), before the command's code starts JAX, so no
command has to restart itself. Called in-process after JAX has started (tests, scripts), `main`
leaves XLA_FLAGS and the devices as they are: the command runs on the devices there are.
"""

from __future__ import annotations

import argparse
import importlib
import sys

COMMANDS = ["campaign", "simulate", "trajectory", "reproduce", "config", "effects", "bench", "rl", "compensators", "compare",
            "diagnose", "fit", "demo-data"]


class UserError(Exception):
    """A problem with the user's input: printed without a traceback."""


class CommandParser(argparse.ArgumentParser):
    """A subcommand's parser whose arguments (its module's `add_arguments`) are added when first
    needed: parsing, usage or help; `complete()` adds them now."""

    def __init__(self, *args, add_arguments=None, **kwargs):
        super().__init__(*args, **kwargs)
        self._pending = add_arguments

    def complete(self) -> CommandParser:
        if self._pending is not None:
            add, self._pending = self._pending, None
            add(self)
        return self

    def parse_known_args(self, args=None, namespace=None):
        self.complete()
        return super().parse_known_args(args, namespace)

    def format_usage(self):
        self.complete()
        return super().format_usage()

    def format_help(self):
        self.complete()
        return super().format_help()


def build_parser(complete: bool = False) -> argparse.ArgumentParser:
    """derot's parser; `complete`: every subcommand's options added now (else as each is used)."""
    from jaxsim import __version__

    parser = argparse.ArgumentParser(
        prog="derot",
        description="Simulate, evaluate and diagnose telescope instrument derotators (JAX).",
    )
    parser.add_argument("--version", action="version", version=f"derot {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True, parser_class=CommandParser)
    for name in COMMANDS:
        module = importlib.import_module(f"jaxsim.commands.{name.replace('-', '_')}")
        p = sub.add_parser(module.NAME, help=module.HELP, description=module.__doc__,
                           formatter_class=argparse.RawDescriptionHelpFormatter, add_arguments=module.add_arguments)
        p.set_defaults(_run=module.run, _host_devices=getattr(module, "host_devices", None))
        if complete:
            p.complete()
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    from jaxsim import runtime

    applied, message = runtime.apply(args._host_devices(args) if args._host_devices else None)
    if not applied:
        print(f"derot {args.command}: warning: {message}", file=sys.stderr)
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
    except BrokenPipeError:
        # The reader went away (`derot effects | head`): no traceback; Python would report the pipe
        # again when flushing stdout at exit, so stdout is pointed at /dev/null first.
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141


if __name__ == "__main__":
    # `python -m jaxsim.cli`: run the imported module's main, so that the UserError the commands
    # raise (jaxsim.cli.UserError) is the one caught, not this __main__ copy's.
    from jaxsim.cli import main as _main

    sys.exit(_main())
