"""sin and cos together, as arithmetic that XLA vectorises on CPU.

XLA on CPU evaluates float64 sin and cos as scalar library calls: 11 ns per element for the
pair on this machine (2-core AMD EPYC, AVX-512, in a lax.scan), against 1.4 ns for `sincos`.
The hot path needs them for the harmonics of the bearing angle (position-dependent friction,
encoder error), once per controller period and scenario.

Method (Cody & Waite 1980): x = k pi/2 + r with k = round(2x/pi) and pi/2 split in three parts
(k times each part exact for |k| < 2^22); Taylor polynomials of sin and cos on |r| <= pi/4
(degrees 15 and 18: truncation < 1e-17); the quadrant from k mod 4. Absolute error <= 2.3e-16
against numpy for |x| <= 6e6 rad (tests/test_fastmath.py), far past any bearing angle; beyond
(a motor angle times a harmonic order) it grows like the rounding of x itself, ~|x| 1e-16.
"""

from __future__ import annotations

import math

import jax.numpy as jnp

# pi/2 = _P1 + _P2 + _P3 to 1.2e-36 (Cody-Waite; _P1 and _P2 have 31 significant bits, so k _P1 and k _P2 are exact).
_P1 = 1.5707963267341256e+00
_P2 = 6.077100509014471e-11
_P3 = -2.508278806334166e-20
_SIN = [(-1) ** i / math.factorial(2 * i + 1) for i in range(1, 8)]  # r^3 ... r^15
_COS = [(-1) ** i / math.factorial(2 * i) for i in range(1, 10)]  # r^2 ... r^18


def _poly(r2, coefficients):
    acc = coefficients[-1]
    for c in reversed(coefficients[:-1]):
        acc = c + r2 * acc
    return acc


def sincos(x):
    """(sin x, cos x), elementwise, float64 or float32 (differentiable: where-free arithmetic)."""
    x = jnp.asarray(x)
    k = jnp.round(x * (2 / math.pi))
    r = ((x - k * _P1) - k * _P2) - k * _P3
    r2 = r * r
    s = r + r * r2 * _poly(r2, _SIN)
    c = 1.0 + r2 * _poly(r2, _COS)
    q = k - 4.0 * jnp.floor(k * 0.25)  # k mod 4 in {0, 1, 2, 3}, without a scalar fmod call
    odd = (q == 1.0) | (q == 3.0)
    sin = jnp.where(odd, c, s) * jnp.where(q >= 2.0, -1.0, 1.0)
    cos = jnp.where(odd, s, c) * jnp.where((q == 1.0) | (q == 2.0), -1.0, 1.0)
    return sin, cos
