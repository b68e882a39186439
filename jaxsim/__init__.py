"""derot's JAX core: derotator plant, friction, effects, controller and simulation.

float64 is switched on at import: arcsec-level errors on angles of order pi need it
(float32 carries ~2e-7 rad of rounding at pi). See docs/model.md.
"""

import jax

jax.config.update("jax_enable_x64", True)

__version__ = "0.1.0"

ARCSEC = 3.141592653589793 / 648000.0  # rad per arcsec
