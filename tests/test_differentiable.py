"""The closed loop is differentiable: jax.grad agrees with central finite differences."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxsim.config import load_config
from jaxsim.model import make_model
from jaxsim.profiles import profile_params
from jaxsim.simulate import simulate

PARAMS = [("friction", "coulomb"), ("friction", "stribeck_velocity"), ("load", "inertia")]


@pytest.fixture(scope="module")
def closed_loop():
    """The loss over the three parameters at once: one compilation of its gradient and one of the loss,
    shared by the parameters' finite differences."""
    model, params = make_model(load_config("test_stand"), noise=False)
    # No quantisation: rounding is piecewise constant and has no useful derivative.
    params = {**params, "sensors": {**params["sensors"], "encoder_resolution": jnp.asarray(0.0),
                                    "motor_encoder_counts": jnp.asarray(0.0)}}
    prof = profile_params("constant", velocity=0.03, ramp=0.5)

    def loss(x):
        p = dict(params)
        for (section, key), v in zip(PARAMS, x, strict=True):
            p[section] = {**p[section], key: v}
        tr = simulate(model, p, "constant", prof, jax.random.PRNGKey(0), 1500)
        return jnp.mean(tr.encoder_error**2) * 1e12  # (urad)^2

    x0 = [jnp.asarray(params[section][key]) for section, key in PARAMS]
    return x0, jax.jit(jax.grad(loss))(x0), jax.jit(loss)


@pytest.mark.parametrize("index", range(len(PARAMS)), ids=[f"{s}-{k}" for s, k in PARAMS])
def test_grad_matches_finite_differences(index, closed_loop):
    x0, grads, f = closed_loop
    rel_step = 1e-4
    g = grads[index]
    h = rel_step * x0[index]

    def at(dx):
        return [x + (dx if j == index else 0.0) for j, x in enumerate(x0)]

    fd = (f(at(h)) - f(at(-h))) / (2 * h)
    assert np.isfinite(g)
    assert g == pytest.approx(float(fd), rel=2e-3, abs=1e-9 * abs(float(f(x0)) / float(x0[index])))
    assert abs(float(g)) > 0
