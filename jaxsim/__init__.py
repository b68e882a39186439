"""derot's JAX core: derotator plant, friction, effects, controller and simulation.

Importing jaxsim (or any of its modules) computes nothing and changes nothing in the
process: no JAX backend starts, XLA_FLAGS and JAX's settings stay the user's. The
simulation needs float64 (arcsec-level errors on angles of order pi: float32 carries
~2e-7 rad of rounding at pi): `jaxsim.model.make_model` switches JAX's float64 on when it
builds a model; code that computes with jaxsim functions before that (trajectories,
profiles) calls `jaxsim.enable_x64()` first. The `derot` command does both for its commands
(jaxsim.runtime). See docs/model.md.
"""

__version__ = "0.1.0"

ARCSEC = 3.141592653589793 / 648000.0  # rad per arcsec


def enable_x64() -> None:
    """Switch JAX's float64 on for this process (jaxsim.runtime.enable_x64)."""
    from .runtime import enable_x64 as _enable_x64

    _enable_x64()
