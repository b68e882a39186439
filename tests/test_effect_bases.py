"""The periodic bases effects are built from, against numpy's direct formulas.

`harmonics` uses an angle-addition recurrence and `periodic_interp` hat functions (both
for speed, jaxsim.effects.base); the oracles here are np.cos(k theta) / np.sin(k theta)
and np.interp on the periodically extended table."""

import jax.numpy as jnp
import numpy as np
import pytest

from jaxsim.effects.base import fourier, harmonics, periodic_interp

THETA = np.concatenate([np.linspace(-20.0, 20.0, 4001), [0.0, np.pi, 2 * np.pi, -np.pi / 2, 1e3]])


@pytest.mark.parametrize("k_max", [1, 4, 12])
def test_harmonics_match_direct_cos_sin(k_max):
    cos_k, sin_k = harmonics(jnp.asarray(THETA), k_max)
    for k in range(1, k_max + 1):
        np.testing.assert_allclose(np.asarray(cos_k[k - 1]), np.cos(k * THETA), rtol=0, atol=1e-13)
        np.testing.assert_allclose(np.asarray(sin_k[k - 1]), np.sin(k * THETA), rtol=0, atol=1e-13)


def test_fourier_series_matches_direct_sum():
    rng = np.random.default_rng(1)
    a, b = rng.normal(size=5), rng.normal(size=5)
    expected = sum(a[k] * np.cos((k + 1) * THETA) + b[k] * np.sin((k + 1) * THETA) for k in range(5))
    np.testing.assert_allclose(np.asarray(fourier(jnp.asarray(THETA), jnp.asarray(a), jnp.asarray(b))), expected,
                               rtol=0, atol=1e-12)


@pytest.mark.parametrize("sectors", [1, 2, 8, 32, 33, 100])  # both sides of the hat/gather switch
def test_periodic_interp_matches_numpy_interp(sectors):
    rng = np.random.default_rng(sectors)
    table = rng.uniform(0.5, 1.5, size=sectors)
    nodes = np.arange(sectors + 1) * 2 * np.pi / sectors
    expected = np.interp(np.mod(THETA, 2 * np.pi), nodes, np.append(table, table[0]))
    got = np.asarray(periodic_interp(jnp.asarray(THETA), jnp.asarray(table)))
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12)
