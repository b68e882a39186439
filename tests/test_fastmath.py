"""jaxsim.fastmath (sincos, log_positive) against numpy's sin, cos and log (the C library's, within ~0.5 ulp)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxsim.fastmath import log_positive, sincos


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
    # d sin/dx = cos, d cos/dx = -sin (reverse mode through the polynomial and the reduction).
    ds = jax.vmap(jax.grad(lambda u: sincos(u)[0]))(jnp.asarray(x))
    dc = jax.vmap(jax.grad(lambda u: sincos(u)[1]))(jnp.asarray(x))
    assert np.max(np.abs(np.asarray(ds) - np.cos(x))) < 1e-14
    assert np.max(np.abs(np.asarray(dc) + np.sin(x))) < 1e-14


def test_log_positive_matches_numpy():
    rng = np.random.default_rng(2)
    x = np.concatenate([np.exp(rng.uniform(-700.0, 700.0, 200_000)), rng.uniform(0.5, 2.0, 200_000),
                        [1.0, 2.0, 0.5, np.sqrt(0.5), np.nextafter(1.0, 0.0), np.nextafter(1.0, 2.0), 1e-300, 1e300]])
    got, want = np.asarray(jax.jit(log_positive)(jnp.asarray(x))), np.log(x)
    assert np.all(np.abs(got - want) <= np.maximum(2.3e-16, 4e-16 * np.abs(want)))
    assert got[np.flatnonzero(x == 1.0)[0]] == 0.0
    # Exact derivative 1/x (the custom JVP, here through reverse mode).
    xs = jnp.asarray(rng.uniform(0.01, 100.0, 100))
    np.testing.assert_allclose(jax.vmap(jax.grad(log_positive))(xs), 1.0 / np.asarray(xs), rtol=1e-15)
