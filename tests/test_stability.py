"""The stiff bristle dynamics, the support mode and the loop: stable where it matters.

Known pitfall (issue 2): with a constant sigma1 = 2 sqrt(sigma0 J_GC) = 1.6e5 N m s/rad,
steady sliding of the test stand between about 0.002 and 0.03 rad/s is unstable
(the negative Stribeck slope as negative damping of the ~70 Hz support mode) and
the loop chatters at arcsec level. The shipped configuration uses the
velocity-dependent micro-damping of Canudas de Wit et al. (1995) instead.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxsim import ARCSEC
from jaxsim.config import load_config
from jaxsim.model import make_model
from jaxsim.profiles import profile_params
from jaxsim.simulate import simulate

VELOCITIES = jnp.array([0.001, 0.003, 0.005, 0.01, 0.02, 0.05])  # rad/s, field-rotation range


def _settled_rms(model, params, n_ticks=12_000, settle=6_000):
    def one(v):
        tr = simulate(model, params, "constant", profile_params("constant", velocity=v, ramp=1.0),
                      jax.random.PRNGKey(0), n_ticks)
        e = tr.encoder_error[settle:]
        return jnp.sqrt(jnp.mean(e**2)) / ARCSEC

    return np.asarray(jax.vmap(one)(VELOCITIES))


def _with_friction(params, **changes):
    return {**params, "friction": {**params["friction"], **{k: jnp.asarray(v) for k, v in changes.items()}}}


def test_default_microdamping_is_stable_over_field_velocities():
    model, params = make_model(load_config("test_stand"), noise=False)
    rms = _settled_rms(model, params)
    # Without noise only the encoder quantisation (0.005 arcsec) remains.
    assert np.all(rms < 0.02), rms


def test_constant_sigma1_chatters_in_the_stribeck_region():
    model, params = make_model(load_config("test_stand"), noise=False)
    constant = _with_friction(params, microdamping_velocity=1e9)  # sigma1(v) = sigma1 for all v
    rms = _settled_rms(model, constant)
    unstable = (VELOCITIES > 0.002) & (VELOCITIES < 0.03)  # the band the issue names
    assert np.all(rms[unstable] > 1.0), rms  # arcsec-level chatter
    assert np.all(rms[~unstable] < 0.05), rms


@pytest.mark.parametrize("substeps", [1, 2, 8])
def test_stable_across_substeps(substeps):
    model, params = make_model(load_config("test_stand"), noise=False, substeps=substeps)
    rms = _settled_rms(model, params, n_ticks=8_000, settle=4_000)
    assert np.all(np.isfinite(rms)) and np.all(rms < 0.05), rms
