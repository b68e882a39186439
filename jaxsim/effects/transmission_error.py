"""Kinematic (transmission) error of the Harmonic Drive.

    e(theta_m) = sum_k A_k sin(2 k theta_m + phase_k)        (rad at the HD output)

The flexspline's output angle is theta_m / N1 + e: the error repeats twice per wave-generator
(motor) turn, the elliptical wave generator's two lobes, with harmonics (Tuttle 1992, Taghirad 1995,
cited by the seed in 5.2). It enters the drive train as an offset of the HD spring's twist (`mesh_offset`),
    T_mesh = k_HD (theta_E1 + e - N2 theta_GC),
so the generalised force is -k_HD e (e_E1 - N2 e_GC), and a mesh law (backlash's dead zone, in series
with the spring) acts on the spring-side twist theta_E1 + e - N2 theta_GC; the torque from the slope de/dtheta_m times
the mesh torque (the ratio's ripple, < 1e-3 of the mesh torque for A = 3e-4 rad) is left out.

Size: Harmonic Drive catalogues give the transmission accuracy of the size-25 units at ratios >= 50 as
about 1 arcmin (2.9e-4 rad) peak to peak at the output over an output turn; the twice-per-turn term
carries most of it. Through the pinion (N2 = 148 / 12 on the test stand) that is 4.9 arcsec peak to peak,
~2.4 arcsec amplitude, at the bearing (an estimate: no transmission error is measured in the seed).
"""

import jax.numpy as jnp

from ..fastmath import sincos
from .base import Effect, Param, same_length


class TransmissionError(Effect):
    name = "transmission_error"
    summary = "Harmonic Drive kinematic error at 2x the wave-generator (motor) angle, harmonics k=1..K"
    requires = ("transmission",)
    parameters = {
        "amplitude": Param((0.0, 0.0), "rad", "amplitude A_k at the HD output of the k-th harmonic of 2 theta_m"),
        "phase": Param((0.0, 0.0), "rad", "phase of each harmonic"),
    }
    fit_free = ()
    fit_polar = (("amplitude", "phase"),)

    def check(self, p):
        return same_length(p, "amplitude", "phase")

    def error(self, p, theta_motor):
        """e(theta_m), rad at the HD output."""
        k = jnp.arange(1, p["amplitude"].shape[-1] + 1, dtype=jnp.result_type(theta_motor))
        return jnp.sum(p["amplitude"] * sincos(2.0 * k * theta_motor[..., None] + p["phase"])[0], axis=-1)

    def mesh_offset(self, p, ctx):
        return self.error(p, ctx.theta_motor)  # Active.force adds -k_HD e along the mesh
