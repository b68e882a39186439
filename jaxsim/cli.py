"""The `derot` command: one console entry point, one module per subcommand.

Each module in `jaxsim.commands` (the subcommand's name, '-' read as '_') has `NAME`, `HELP`,
`add_arguments(parser)` and `run(args) -> int`, and may have `host_devices(args) -> int | None`:
the host (CPU) devices the command wants JAX to start with (None or no such function: XLA_FLAGS
left alone). User errors (bad files, bad values) raise `UserError`, `ConfigError`,
`MeasurementError` or `EffectError` and are printed as one line on stderr, exit status 2, as are
argparse's usage errors and an OSError about a path the user gave; a command checks its options
and output paths (`check_output_file`, `check_output_dir`) before it starts JAX or writes anything.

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


class Interrupted(KeyboardInterrupt):
    """Ctrl-C, with what the command kept and how to go on ("finished chunks are kept: ..."): main prints
    it on the one 'interrupted' line."""


def _blocking_file(path):
    """The first existing ancestor of `path` that is not a directory (a file in the way), or None."""
    for parent in path.parents:
        if parent.exists():
            return None if parent.is_dir() else parent
    return None


def check_output_file(path, option: str = "--out", suffix: str | None = None, example: str | None = None):
    """`path` as a Path, or a UserError naming `option` if a file cannot be written there: a wrong
    suffix (where the command needs one), an existing directory, a file where a parent directory
    should be. Missing parent directories are fine (they are created on writing). Commands call it
    before any work, so that nothing is computed, or written, for an output that must fail."""
    from pathlib import Path

    path = Path(path)
    if path.is_dir():
        raise UserError(f"{option} {path}: is a directory; give a file name, e.g. "
                        f"{path / (example or 'out' + (suffix or ''))}")
    blocker = _blocking_file(path)
    if blocker is not None:
        raise UserError(f"{option} {path}: {blocker} is a file, not a directory; choose another path")
    if suffix is not None and path.suffix.lower() != suffix:
        raise UserError(f"{option} {path}: the file name must end in {suffix} (e.g. {path.stem or 'out'}{suffix})")
    return path


def check_output_dir(path, option: str = "--out"):
    """`path` as a Path, or a UserError naming `option` if it cannot be a directory: an existing
    file, or a file where a parent directory should be. A missing directory is fine (created)."""
    from pathlib import Path

    path = Path(path)
    if path.exists() and not path.is_dir():
        raise UserError(f"{option} {path}: is a file, not a directory; give a directory (new or existing)")
    blocker = _blocking_file(path)
    if blocker is not None:
        raise UserError(f"{option} {path}: {blocker} is a file, not a directory; choose another path")
    return path


class Parser(argparse.ArgumentParser):
    """argparse, with a usage error printed as one line (what, and where to read how to mend it:
    the command's --help) rather than the usage block and the error; exit status 2 as argparse's."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


class CommandParser(Parser):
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

    parser = Parser(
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


# The user errors main reports as one line (exit 2), by module and class. Looked up in sys.modules when
# an exception arrives, so that main imports none of these modules (jaxsim.model imports JAX): an
# exception of a class can only exist once its module is imported.
USER_ERRORS = (("jaxsim.config", "ConfigError"), ("jaxsim.measurement", "MeasurementError"),
               ("jaxsim.effects.parameters", "EffectError"))
# OSErrors about a path the user named (an output under a file, a directory given for a file, no
# permission): one line naming the path, where a command did not refuse it before starting.
PATH_ERRORS = (FileNotFoundError, FileExistsError, IsADirectoryError, NotADirectoryError, PermissionError)


def _is_user_error(exc: BaseException) -> bool:
    if isinstance(exc, UserError):
        return True
    for module, name in USER_ERRORS:
        cls = getattr(sys.modules.get(module), name, None)
        if cls is not None and isinstance(exc, cls):
            return True
    return False


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split("\n")).strip() or type(exc).__name__


def _parse(parser: argparse.ArgumentParser, argv):
    """parse_args, but an unrecognised argument is reported by the subcommand's parser ("derot
    effects: error: unrecognized arguments: x"), not by derot's."""
    args, extra = parser.parse_known_args(argv)
    if extra:
        sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
        sub.choices[args.command].error(f"unrecognized arguments: {' '.join(extra)}")
    return args


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = _parse(parser, argv)
    from jaxsim import runtime

    applied, message = runtime.apply(args._host_devices(args) if args._host_devices else None)
    if not applied:
        print(f"derot {args.command}: warning: {message}", file=sys.stderr)
    try:
        return int(args._run(args) or 0)
    except BrokenPipeError:
        # The reader went away (`derot effects | head`): no traceback; Python would report the pipe
        # again when flushing stdout at exit, so stdout is pointed at /dev/null first.
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141
    except PATH_ERRORS as exc:
        if exc.filename is None:
            raise
        where = f"{exc.filename} -> {exc.filename2}" if exc.filename2 else exc.filename
        mend = {FileExistsError: "a file stands where a directory is needed; choose another path",
                NotADirectoryError: "a file stands where a directory is needed; choose another path",
                IsADirectoryError: "a directory stands where a file is needed; give a file name",
                PermissionError: "choose a path you may write, or change its permissions"}.get(type(exc), "check the path")
        print(f"derot {args.command}: error: {where}: {exc.strerror or exc} ({mend})", file=sys.stderr)
        return 2
    except Exception as exc:
        if not _is_user_error(exc):
            raise
        print(f"derot {args.command}: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:
        # one line: what was kept and how to go on, where the command says (Interrupted), else just that
        detail = f"; {exc}" if isinstance(exc, Interrupted) and str(exc) else ""
        print(f"derot {args.command}: interrupted{detail}", file=sys.stderr)
        return 130


if __name__ == "__main__":
    # `python -m jaxsim.cli`: run the imported module's main, so that the UserError the commands
    # raise (jaxsim.cli.UserError) is the one caught, not this __main__ copy's.
    from jaxsim.cli import main as _main

    sys.exit(_main())
