"""Position-dependent bearing friction (seed 6.3.1, 6.4, ch. 7).

The seed's central open finding: the Stribeck curve measured at different bearing
angles differs, so one curve cannot describe 360 deg. Two descriptions, combined:

    Fc(theta) = Fc * (1 + fourier_c(theta)) * sector_c(theta)
    Fs(theta) = Fs * (1 + fourier_s(theta)) * sector_s(theta)

fourier_* are relative harmonics k = 1..K of the bearing angle (load distribution,
support pads: a 4-point interface shows as k = 4); sector_* are tables of relative
levels for S equal sectors, linearly interpolated around the circle (a Stribeck
curve per sector, as the seed recommends).
"""

import math

import jax.numpy as jnp

from .base import Effect, Param, fourier, harmonics, periodic_interp, same_length

_K = 4  # harmonics carried by default
_S = 8  # sectors carried by default


class PositionFriction(Effect):
    name = "position_friction"
    summary = "Coulomb and Stribeck levels periodic in bearing angle (Fourier + sector table)"
    levels_per_tick = True  # angle / time only: once per controller period (Effect.levels_per_tick)
    parameters = {
        "coulomb_cos": Param((0.0,) * _K, "1", "relative cos harmonics k=1..K of Fc", (-1.0, 1.0)),
        "coulomb_sin": Param((0.0,) * _K, "1", "relative sin harmonics k=1..K of Fc", (-1.0, 1.0)),
        "stiction_cos": Param((0.0,) * _K, "1", "relative cos harmonics k=1..K of Fs", (-1.0, 1.0)),
        "stiction_sin": Param((0.0,) * _K, "1", "relative sin harmonics k=1..K of Fs", (-1.0, 1.0)),
        "sector_coulomb": Param((1.0,) * _S, "1", "Fc factor per equal sector, from 0 rad", (0.0, math.inf)),
        "sector_stiction": Param((1.0,) * _S, "1", "Fs factor per equal sector, from 0 rad", (0.0, math.inf)),
    }
    # The sector tables duplicate the Fourier terms for a fit: they stay at their defaults.
    fit_free = ("coulomb_cos", "coulomb_sin", "stiction_cos", "stiction_sin")
    fit_polar = ()

    def check(self, p):
        if (p["sector_coulomb"] < 0).any() or (p["sector_stiction"] < 0).any():
            return "sector factors must be >= 0"
        return (same_length(p, "coulomb_cos", "coulomb_sin") or same_length(p, "stiction_cos", "stiction_sin"))

    def implausible(self, p):
        # A level that vanishes somewhere on the circle is not friction: the harmonics' amplitudes must sum below 1
        # (then 1 + fourier > 0 at every angle).
        for level in ("coulomb", "stiction"):
            total = float(jnp.sum(jnp.hypot(p[f"{level}_cos"], p[f"{level}_sin"])))
            if total >= 1.0:
                return f"{level} harmonics' amplitudes sum to {total:.3g} >= 1: the level would vanish at some angle"
        return super().implausible(p)

    def friction_levels(self, p, ctx, levels):
        basis = harmonics(ctx.theta, max(p["coulomb_cos"].shape[-1], p["stiction_cos"].shape[-1]))
        theta = ctx.theta
        fc = (1 + fourier(theta, p["coulomb_cos"], p["coulomb_sin"], basis)) * periodic_interp(theta, p["sector_coulomb"])
        fs = (1 + fourier(theta, p["stiction_cos"], p["stiction_sin"], basis)) * periodic_interp(theta, p["sector_stiction"])
        return {**levels, "coulomb": levels["coulomb"] * fc, "stiction": levels["stiction"] * fs}
