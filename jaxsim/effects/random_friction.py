"""Random friction along the raceway: a seeded, spatially correlated field of the friction level.

    Fc(theta) = Fc (1 + f(theta)),   Fs(theta) = Fs (1 + f(theta))      (floored at 0)
    f(theta)  = A sum_k sqrt(w_k) (xi_k cos k theta + eta_k sin k theta),   k = 1 .. TABLE_POINTS/2 - 1
    w_k       = exp(-(k l)^2 / 2) / sum_j exp(-(j l)^2 / 2)

a stationary Gaussian field on the circle with rms A and, for l << 2 pi, the correlation
exp(-d^2 / (2 l^2)) at an angular distance d (l: correlation length, rad). The deviates xi, eta
are standard normals drawn from `seed` (or given: `deviates_cos`, `deviates_sin`, the harmonics
k = 1..K of a known realisation, the form the diagnosis fits). The mean over a turn is zero: the
configured Stribeck curve stays the average one.

The seed's finding (6.3.1, 6.4): one Stribeck curve "can only be used for a small section of the
bearing", and stick-slip is "completely random and can appear any time" (App. C). The 4 harmonics of
`position_friction` describe the bearing's load pattern; this field describes the fine scale.

Cost: the field is evaluated as a table of TABLE_POINTS values around the circle (one inverse FFT per
scenario, before the time loop: `prepare`), linearly interpolated once per controller period.
"""

import math

import jax
import jax.numpy as jnp

from .base import Effect, Param, periodic_interp

TABLE_POINTS = 8192  # 0.77 mrad (0.044 deg) spacing
MIN_CORRELATION = 4 * 2 * math.pi / TABLE_POINTS  # rad: a correlation length the table resolves (4 points)
DIAGNOSIS_HARMONICS = 16  # harmonics of the realisation the diagnosis fits
DIAGNOSIS_CORRELATION = 0.15  # rad: their spectral weights (w_16 / w_1 = exp(-2.9)), covering l >~ 0.15 rad
DIAGNOSIS_AMPLITUDE = 0.05  # the rms the fitted deviates are scaled by (any; they absorb it)


def spectral_weights(correlation_length, dtype=float):
    """w_k, k = 1 .. TABLE_POINTS/2 - 1, summing to 1 (the field's variance per harmonic over A^2)."""
    k = jnp.arange(1, TABLE_POINTS // 2, dtype=dtype)
    log_w = -0.5 * jnp.square(k * correlation_length)
    return jnp.exp(log_w - jax.scipy.special.logsumexp(log_w))


class RandomFriction(Effect):
    name = "random_friction"
    summary = "seeded random field of the friction level along the raceway (amplitude, correlation length)"
    levels_per_tick = True  # angle only: once per controller period (Effect.levels_per_tick)
    parameters = {
        "amplitude": Param(0.0, "1", "rms A of the relative level variation of Fc and Fs", (0.0, math.inf)),
        "correlation_length": Param(0.05, "rad", "correlation length l along the raceway angle",
                                    (MIN_CORRELATION, math.inf)),
        "seed": Param(0.0, "1", "which realisation: its whole part (a campaign may sweep it as a range); "
                                "ignored when deviates are given", (0.0, 2.0**31 - 1)),
        "deviates_cos": Param((), "1", "standard normal deviates xi_k, k = 1..K, of a given realisation "
                                       "(empty: drawn from seed)"),
        "deviates_sin": Param((), "1", "the same for eta_k (as many as deviates_cos)"),
    }
    fit_free = ("deviates_cos", "deviates_sin")  # the realisation, at the shape of diagnosis_overrides
    fit_polar = ()

    def check(self, p):
        if p["deviates_cos"].shape != p["deviates_sin"].shape:
            return "deviates_cos and deviates_sin must have the same length"
        if p["deviates_cos"].shape[-1] >= TABLE_POINTS // 2:
            return f"at most {TABLE_POINTS // 2 - 1} deviates"
        return None

    def implausible(self, p):
        # A field of relative rms 1 or more would make the level vanish over much of the raceway.
        if p["deviates_cos"].shape[-1]:
            rms = float(jnp.sqrt(jnp.mean(self.table(p) ** 2)))
            if rms >= 1.0:
                return f"the fitted field's relative rms is {rms:.3g} >= 1: the friction level would vanish"
        return super().implausible(p)

    def diagnosis_overrides(self, t_max):
        zeros = [0.0] * DIAGNOSIS_HARMONICS
        return {"amplitude": DIAGNOSIS_AMPLITUDE, "correlation_length": DIAGNOSIS_CORRELATION,
                "deviates_cos": zeros, "deviates_sin": zeros}

    def table(self, p):
        """f at theta_j = 2 pi j / TABLE_POINTS, j = 0 .. TABLE_POINTS - 1."""
        amplitude = jnp.asarray(p["amplitude"])
        dtype = jnp.result_type(amplitude, float)
        n_k = TABLE_POINTS // 2 - 1
        given = p["deviates_cos"].shape[-1]
        if given:
            pad = jnp.zeros(n_k - given, dtype)
            xi = jnp.concatenate([p["deviates_cos"].astype(dtype), pad])
            eta = jnp.concatenate([p["deviates_sin"].astype(dtype), pad])
        else:
            key = jax.random.PRNGKey(jnp.asarray(p["seed"]).astype(jnp.uint32))  # the whole part (seed >= 0)
            xi, eta = jax.random.normal(key, (2, n_k), dtype)
        scale = amplitude * jnp.sqrt(spectral_weights(p["correlation_length"], dtype))
        # irfft: x_j = (1/S) [X_0 + 2 sum_k Re(X_k e^{2 pi i k j / S}) + X_{S/2} (-1)^j]; X_k = (S/2) c (xi - i eta)
        spectrum = jnp.concatenate([jnp.zeros(1, dtype), scale * xi, jnp.zeros(1, dtype)]) \
            - 1j * jnp.concatenate([jnp.zeros(1, dtype), scale * eta, jnp.zeros(1, dtype)])
        return jnp.fft.irfft(spectrum * (TABLE_POINTS / 2), n=TABLE_POINTS).astype(dtype)

    def prepare(self, p):
        return {**p, "table": self.table(p)}

    def field(self, p, theta):
        """f(theta): the relative level variation at the bearing angle theta (rad)."""
        table = p["table"] if "table" in p else self.table(p)
        return periodic_interp(theta, table)

    def friction_levels(self, p, ctx, levels):
        factor = jnp.maximum(1.0 + self.field(p, ctx.theta), 0.0)
        return {**levels, "coulomb": levels["coulomb"] * factor, "stiction": levels["stiction"] * factor}
