"""Arithmetic for the hot path that XLA on CPU handles badly on its own.

- `sincos`, `log_positive`: sin and cos together, and log, as arithmetic XLA vectorises. XLA on
  CPU evaluates float64 sin, cos and log as scalar library calls, one element at a time, which
  cost several times this arithmetic over a batch of scenarios (figures: docs/model.md, "Why the
  hot path looks the way it does"). The hot path needs them for the harmonics of the bearing
  angle (position-dependent friction, encoder error) and the Stribeck power.
- `stored`, `runtime_one`: a value computed once and stored, where XLA's fusion would recompute
  it in each of its consumers (see `stored`).

sincos, by the method of Cody & Waite (1980): x = k pi/2 + r with k = round(2x/pi) and pi/2 split in three parts
(k times each part exact for |k| < 2^22); Taylor polynomials of sin and cos on |r| <= pi/4
(degrees 15 and 18: truncation < 1e-17); the quadrant from k mod 4. Absolute error <= 2.3e-16
against numpy for |x| <= 6e6 rad (tests/test_fastmath.py), far past any bearing angle; beyond
(a motor angle times a harmonic order) it grows like the rounding of x itself, ~|x| 1e-16.
"""

from __future__ import annotations

import math

import jax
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


# ln 2 in two parts (fdlibm): e _LN2_HI is exact for the exponents of float64.
_LN2_HI, _LN2_LO = 6.93147180369123816490e-01, 1.90821492927058770002e-10


# Bits of the float nearest 1/sqrt(2) (musl's log): subtracting them from the bits of x splits
# x = m 2^e with m in [1/sqrt 2, sqrt 2) by integer operations (exponent: the high bits).
_SPLIT = {jnp.dtype(jnp.float64): (jnp.int64, 0x3FE6A09E667F3BCD, 52),
          jnp.dtype(jnp.float32): (jnp.int32, 0x3F3504F3, 23)}


@jax.custom_jvp
def log_positive(x):
    """ln x for x > 0 (finite, normal), elementwise, as arithmetic XLA vectorises (its float64 log,
    jnp.log, is a scalar library call per element on CPU; docs/model.md). x = m 2^e with m in
    [1/sqrt 2, sqrt 2) taken from the bits of x (four integer operations, where jnp.frexp handles
    zero, subnormals and infinities in some twenty, which XLA then copies into each consumer of m
    and e), ln m = 2 atanh(s), s = (m - 1)/(m + 1), |s| <= 0.172, by its series to s^21
    (truncation < 1e-18). Error <= 2.3e-16 absolute or 4e-16 relative against numpy
    (tests/test_fastmath.py). For subnormal x it returns about -708 (above the true value; exp of
    it is 0 to float64 anyway); for x <= 0 it is meaningless: callers select those lanes away
    (friction._safe_abs_pow)."""
    x = jnp.asarray(x)
    itype, split, shift = _SPLIT[x.dtype]
    ix = jax.lax.bitcast_convert_type(x, itype) - split
    e = (ix >> shift).astype(x.dtype)
    m = jax.lax.bitcast_convert_type((ix & ((1 << shift) - 1)) + split, x.dtype)
    t = (m - 1.0) / (m + 1.0)
    t2 = t * t
    acc = 1.0 / 21.0
    for k in range(19, 0, -2):
        acc = 1.0 / k + t2 * acc
    return e * _LN2_HI + (2.0 * t * acc + e * _LN2_LO)


@log_positive.defjvp
def _log_positive_jvp(primals, tangents):
    (x,), (dx,) = primals, tangents
    return log_positive(x), dx / x


def runtime_one(t):
    """1.0 (exactly) computed from a value XLA does not know at compile time, such as the time of a
    controller tick in a loop: max(u / u, 1) with u = |t| + 1. For `stored`. The max keeps XLA from
    seeing x / (u / u) in `stored`, which it rewrites as (x u) / u (not exact: 1 ulp in ~10 % of
    values, overflow near the largest floats) when x and t have the same shape; no gradient flows
    through it (it is 1 whatever t)."""
    u = jnp.abs(t) + 1.0
    return jax.lax.stop_gradient(jnp.maximum(u / u, 1.0))


def stored(x, one):
    """x (exactly: x / 1.0), computed once and stored rather than recomputed by each of its consumers.

    XLA on CPU copies cheap elementwise producers (add, multiply, select, sin, cos, ...) into every
    consumer kernel and only stores the results of operations it counts as expensive (division,
    transcendentals), so a value used in many places is recomputed in each of them: in the
    closed-loop tick, the interpolated references of the substeps (copied into every fused kernel
    that reads them; docs/model.md counts the operations), b.dp and the bristle relaxation x. A
    division by `one` (`runtime_one`: a 1.0 XLA cannot fold) is such an operation, and exact.
    This leans on XLA's fusion heuristics and rewrites (checked by tests/test_fastmath.py on the
    compiled tick); jax.lax.optimization_barrier would say it directly but does not survive XLA's
    CPU pipeline. With `one` a compile-time constant XLA folds the division away (x itself,
    nothing stored); on other devices it is a division by 1.0; `one=None` leaves x as it is."""
    return x if one is None else x / one
