"""derot's process policy for JAX: float64, and the XLA flags of the CPU backend.

The one place that decides them. Importing jaxsim changes nothing in the process; what
changes it is, explicitly:

- `enable_x64()`: JAX's float64 (`jax_enable_x64`). The simulation needs it (arcsec-level
  errors on angles of order pi: float32 carries ~2e-7 rad of rounding at pi).
  `jaxsim.model.make_model` calls it, so building a model switches float64 on; code that
  computes with jaxsim before building a model (the trajectory and profile functions, say)
  calls `jaxsim.enable_x64()` first, or gets float32 arrays from float64 inputs.
- `apply(n_devices)`: what the `derot` command does once, after parsing its arguments and
  before any command code runs: float64 on (JAX_ENABLE_X64=1 when JAX is not imported yet, so
  that a command which refuses its input never pays for JAX's import), and XLA_FLAGS set to
  `xla_flags(n_devices)`.

XLA reads XLA_FLAGS once, when JAX starts its backend (the first computation or device
query), so `apply` must run before that. Called later (cli.main from a test or a script
that has computed already), it leaves XLA_FLAGS and the devices as they are and says so.

Nothing here imports JAX at module level: importing this module starts nothing.
"""

from __future__ import annotations

import os
import sys

DEVICE_COUNT_FLAG = "--xla_force_host_platform_device_count"
# 512-bit vectors (AVX-512: the vectorised exp and log at full width); Eigen rather than
# YNNPACK for the small (B, 3) x (3, 3) dots of the plant substep (YNNPACK's per-call cost
# outweighs dots that small, float32 ones above all). Neither changes the results; a GPU backend
# ignores both. Figures: docs/model.md, "Figures behind the hot path's comments".
CPU_CODEGEN_FLAGS = ("--xla_cpu_prefer_vector_width=512", "--xla_cpu_experimental_ynn_fusion_type=")


def enable_x64() -> None:
    """Switch JAX's float64 on (`jax_enable_x64`) for this process.

    Call it before computing with jaxsim arrays; `jaxsim.model.make_model` calls it. Arrays
    created before it keep their dtype."""
    import jax

    jax.config.update("jax_enable_x64", True)


def _names(flags: list[str]) -> set[str]:
    return {f.split("=", 1)[0] for f in flags}


def without_device_count(flags: str) -> str:
    """`flags` without a host device count: for a worker process that is one device."""
    return " ".join(f for f in flags.split() if not f.startswith(DEVICE_COUNT_FLAG))


# XLA's own CPU thread pools down to one thread (a Dask worker is one core's worth of work); neither
# flag changes the compiled arithmetic (the Dask tests compare with an in-process run without them).
WORKER_XLA_THREAD_FLAGS = ("--xla_cpu_multi_thread_eigen=false", "intra_op_parallelism_threads=1")


def worker_xla_flags(client_flags: str | None = None) -> str:
    """XLA_FLAGS for a campaign's Dask worker: the client's (default: this process's) without its host
    device count, with XLA's CPU threads limited to one (unless the client's flags say otherwise)."""
    flags = os.environ.get("XLA_FLAGS", "") if client_flags is None else client_flags
    kept = without_device_count(flags).split()
    have = _names(kept)
    return " ".join(kept + [f for f in WORKER_XLA_THREAD_FLAGS if f.split("=", 1)[0] not in have])


def xla_flags(n_devices: int = 1, base: str | None = None) -> str:
    """XLA_FLAGS for a process with `n_devices` host (CPU) devices: `base` (default: this
    process's XLA_FLAGS) plus CPU_CODEGEN_FLAGS and, for n_devices > 1, the host device
    count, each where `base` does not set that flag already (the user's flags win)."""
    current = (os.environ.get("XLA_FLAGS", "") if base is None else base).split()
    wanted = ([f"{DEVICE_COUNT_FLAG}={n_devices}"] if n_devices > 1 else []) + list(CPU_CODEGEN_FLAGS)
    have = _names(current)
    return " ".join(current + [f for f in wanted if f.split("=", 1)[0] not in have])


def backend_started() -> bool:
    """Whether JAX has started a backend in this process (then XLA_FLAGS are fixed). False
    if JAX is not even imported; JAX is not imported to find out."""
    if "jax" not in sys.modules:
        return False
    from jax._src import xla_bridge  # backends_are_initialized: no public equivalent

    return xla_bridge.backends_are_initialized()


def apply(n_devices: int | None = None) -> tuple[bool, str]:
    """The `derot` command's policy for this process: XLA_FLAGS = `xla_flags(n_devices)`
    (None: XLA_FLAGS left alone), then float64 on.

    Valid before JAX starts its backend; after that, XLA_FLAGS are left as they are (the run
    uses the devices there are) and the message says how to get `n_devices`. Calling it again
    with the same `n_devices` changes nothing. Returns (whether the flags are in effect, a
    one-line message)."""
    current = os.environ.get("XLA_FLAGS", "")
    if n_devices is None:
        applied, message = True, f"XLA_FLAGS left as they are ({current or 'unset'})"
    else:
        wanted = xla_flags(n_devices)
        if wanted == current:
            applied, message = True, f"XLA_FLAGS={current}"
        elif backend_started():
            applied, message = False, (f"JAX already started its backend, XLA_FLAGS cannot change now; for "
                                       f"{n_devices} host device(s) start Python with XLA_FLAGS='{wanted}'")
        else:
            os.environ["XLA_FLAGS"] = wanted
            applied, message = True, f"set XLA_FLAGS={wanted}"
    if "jax" in sys.modules:
        enable_x64()
    else:  # JAX reads JAX_ENABLE_X64 when imported: a command that refuses its input first never imports it
        os.environ["JAX_ENABLE_X64"] = "1"
    return applied, message
