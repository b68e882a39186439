"""jaxsim.fastmath.sincos against numpy's sin/cos (the C library's, correctly rounded to ~0.5 ulp)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxsim.fastmath import sincos


@pytest.mark.parametrize("span", [1.0, 10.0, 1e3, 6e6])
def test_sincos_matches_numpy(span):
    x = np.random.default_rng(0).uniform(-span, span, 200_000)
    # Around the quadrant boundaries too, where the reduction switches polynomial and sign.
    k = np.arange(-40, 41)
    x = np.concatenate([x, k * np.pi / 2, k * np.pi / 2 + 1e-9, k * np.pi / 4, [0.0, -0.0]])
    s, c = jax.jit(sincos)(jnp.asarray(x))
    assert np.max(np.abs(np.asarray(s) - np.sin(x))) <= 2.3e-16
    assert np.max(np.abs(np.asarray(c) - np.cos(x))) <= 2.3e-16


def test_sincos_large_arguments_within_their_own_rounding():
    x = np.random.default_rng(1).uniform(-1e10, 1e10, 100_000)
    s, c = sincos(jnp.asarray(x))
    ulp = np.spacing(np.abs(x))  # the argument's own rounding: sin/cos are uncertain by as much
    assert np.all(np.abs(np.asarray(s) - np.sin(x)) <= 2 * ulp + 2.3e-16)
    assert np.all(np.abs(np.asarray(c) - np.cos(x)) <= 2 * ulp + 2.3e-16)


def test_sincos_float32_and_gradient():
    x = np.linspace(-7.0, 7.0, 1001)
    s, c = sincos(jnp.asarray(x, jnp.float32))
    assert s.dtype == jnp.float32 and np.max(np.abs(np.asarray(s) - np.sin(x))) < 1e-6
    assert np.max(np.abs(np.asarray(c) - np.cos(x))) < 1e-6
    # d sin/dx = cos, d cos/dx = -sin (forward and reverse mode through the polynomial).
    ds = jax.vmap(jax.grad(lambda u: sincos(u)[0]))(jnp.asarray(x))
    dc = jax.vmap(jax.grad(lambda u: sincos(u)[1]))(jnp.asarray(x))
    assert np.max(np.abs(np.asarray(ds) - np.cos(x))) < 1e-14
    assert np.max(np.abs(np.asarray(dc) + np.sin(x))) < 1e-14
