"""Subcommands of `derot` (see jaxsim.cli), and the argument types they share."""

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


def host_xla_flags(n_devices: int) -> str:
    """XLA_FLAGS for `n_devices` host devices plus derot bench's CPU code generation (jaxsim.bench.
    XLA_HOST_FLAGS: 512-bit vectors, no YNNPACK for the substep's small dots; results bit-identical);
    one device: the code-generation flags only. Flags already in XLA_FLAGS win; a GPU backend ignores them."""
    import os

    from jaxsim.bench import XLA_HOST_FLAGS

    current = os.environ.get("XLA_FLAGS", "")
    wanted = [f.format(n=n_devices) for f in XLA_HOST_FLAGS if n_devices > 1 or "device_count" not in f]
    missing = [f for f in wanted if f.split("=")[0] not in current]
    return " ".join([current, *missing]).strip()


def restart_with_host_devices(command: str, n_devices: int) -> None:
    """Make JAX start with `host_xla_flags(n_devices)`: set them if its backend has not started yet,
    else (XLA reads XLA_FLAGS once) re-execute `derot COMMAND ...` once with them. Called from Python
    (tests, scripts) after JAX started, it leaves things as they are: the run uses the devices there are."""
    import os
    import sys

    from jax._src import xla_bridge  # backends_are_initialized: no public equivalent

    wanted = host_xla_flags(n_devices)
    if wanted == os.environ.get("XLA_FLAGS", ""):
        return
    if not xla_bridge.backends_are_initialized():
        os.environ["XLA_FLAGS"] = wanted
        return
    guard = f"DEROT_{command.upper().replace('-', '_')}_REEXEC"
    if (os.environ.get(guard) or os.path.basename(sys.argv[0]) not in ("derot", "cli.py")
            or command not in sys.argv[1:]):
        return
    sys.stdout.flush()
    sys.stderr.flush()
    os.execve(sys.executable, [sys.executable, "-m", "jaxsim.cli", *sys.argv[1:]],
              dict(os.environ, XLA_FLAGS=wanted, **{guard: "1"}))
