"""Subcommands of `derot` (see jaxsim.cli), and the argument types they share.

A command module imports no JAX at module level (nor jaxsim modules that do): `derot` imports
every command to build its parser, and applies the process policy (jaxsim.runtime: XLA_FLAGS,
float64) only after parsing, before the chosen command's `run` imports JAX.
"""

import argparse


def _int_at_least(text: str, low: int, what: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected {what}, got '{text}'") from None
    if value < low:
        raise argparse.ArgumentTypeError(f"expected {what}, got '{text}'")
    return value


def positive_int(text: str) -> int:
    return _int_at_least(text, 1, "a positive integer")


def nonnegative_int(text: str) -> int:
    return _int_at_least(text, 0, "a whole number >= 0")

