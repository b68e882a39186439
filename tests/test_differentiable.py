"""The closed loop is differentiable: jax.grad agrees with central finite differences."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxsim.config import load_config
from jaxsim.model import make_model
from jaxsim.profiles import profile_params
from jaxsim.simulate import simulate


@pytest.mark.parametrize("section,key,rel_step", [
    ("friction", "coulomb", 1e-4),
    ("friction", "stribeck_velocity", 1e-4),
    ("load", "inertia", 1e-4),
])
def test_grad_matches_finite_differences(section, key, rel_step):
    model, params = make_model(load_config("test_stand"), noise=False)
    # No quantisation: rounding is piecewise constant and has no useful derivative.
    params = {**params, "sensors": {**params["sensors"], "encoder_resolution": jnp.asarray(0.0),
                                    "motor_encoder_counts": jnp.asarray(0.0)}}
    prof = profile_params("constant", velocity=0.03, ramp=0.5)

    def loss(x):
        p = {**params, section: {**params[section], key: x}}
        tr = simulate(model, p, "constant", prof, jax.random.PRNGKey(0), 1500)
        return jnp.mean(tr.encoder_error**2) * 1e12  # (urad)^2

    x0 = params[section][key]
    g = jax.jit(jax.grad(loss))(x0)
    f = jax.jit(loss)
    h = rel_step * x0
    fd = (f(x0 + h) - f(x0 - h)) / (2 * h)
    assert np.isfinite(g)
    assert g == pytest.approx(float(fd), rel=2e-3, abs=1e-9 * abs(float(f(x0)) / float(x0)))
    assert abs(float(g)) > 0
