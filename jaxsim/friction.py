"""LuGre bearing friction (physics.md §4; seed 5.3, 6.4; Olsson 1996 notation).

    dz/dt = v - sigma0 |v| z / g(v)
    g(v)  = Fc + (Fs - Fc) exp(-|v/vs|^delta_s)
    T_f   = sigma0 z + sigma1(v) dz/dt + Fv v,   sigma1(v) = sigma1 exp(-(v/vd)^2)

The velocity-dependent micro-damping sigma1(v) is Canudas de Wit et al. (1995)'s
remedy: it keeps the damping of the bristles at rest (stick) but removes the
sigma1 term in sliding, where a constant sigma1 of 2 sqrt(sigma0 J) turns the
negative Stribeck slope into negative damping of the support mode (docs/model.md).

`levels` is a dict with keys coulomb, stiction, viscous, stribeck_velocity,
stribeck_exponent, bristle_stiffness, bristle_damping, microdamping_velocity
(the [friction] section of a configuration), possibly modified by effects.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from .fastmath import log_positive, stored


def _safe_abs_pow(x, exponent):
    """|x|**exponent with finite gradients at x = 0 (for any exponent > 0).

    As exp(exponent log|x|) with the vectorised `fastmath.log_positive`: XLA on CPU evaluates
    pow and the float64 log as scalar libm calls per element, where exp is vectorised, and a
    lax.cond on exponent == 1 inside the time loop costs more than it saves (XLA runs each cond
    as a separate, unfused computation, with a fixed cost per call; figures: docs/model.md).
    Relative rounding ~1e-16 against pow. An exponent known while tracing (compiled in by
    jaxsim.specialise, or a value a caller's jit closes over) of 1 or 2 is |x| or x^2 itself, without
    the log and exp; |x| through the same select at 0, so that its gradient there is 0 as the general
    form's (jnp.abs's is 1)."""
    known = None if isinstance(exponent, jax.core.Tracer) else np.asarray(exponent)
    ax = jnp.abs(x)
    positive = ax > 0
    if known is not None and known.ndim == 0 and float(known) in (1.0, 2.0):
        return jnp.where(positive, ax, 0.0) if float(known) == 1.0 else jnp.square(x)
    return jnp.where(positive, jnp.exp(exponent * log_positive(jnp.where(positive, ax, 1.0))), 0.0)


def stribeck_level(levels: dict, v):
    """g(v) = Fc + (Fs - Fc) exp(-|v/vs|^delta_s), N m."""
    # Products with reciprocals of the (per-scenario) constants, not divisions: a float64 division
    # costs XLA on CPU several times a multiplication per element (same value to an ulp).
    shape = _safe_abs_pow(v * (1.0 / levels["stribeck_velocity"]), levels["stribeck_exponent"])
    return levels["coulomb"] + (levels["stiction"] - levels["coulomb"]) * jnp.exp(-shape)


def steady_state_friction(levels: dict, v):
    """The Stribeck curve, seed eq. 79: sgn(v) g(v) + Fv v, N m."""
    return jnp.sign(v) * stribeck_level(levels, v) + levels["viscous"] * v


def microdamping(levels: dict, v):
    """sigma1(v) = sigma1 exp(-(v/vd)^2), N m s/rad."""
    return levels["bristle_damping"] * jnp.exp(-jnp.square(v * (1.0 / levels["microdamping_velocity"])))


def phi(x):
    """(1 - exp(-x)) / x, -> 1 as x -> 0 (exact bristle update weight)."""
    small = x < 1e-6
    xs = jnp.where(small, 1.0, x)
    return jnp.where(small, 1.0 - 0.5 * x + x * x / 6.0, -jnp.expm1(-xs) / xs)


def phi_psi_em1(x, xp=jnp):
    """(phi(x), _psi(x), expm1(-x)) from one expm1 and one division (1/x): expm1 is the costliest
    operation of the substep on CPU, and a float64 division costs several multiplications there.
    phi = -expm1(-x)/x (as phi, to an ulp) and psi = (1 - phi)/x = (x - 1 + exp(-x))/x^2 (to the
    rounding of 1 - phi: ~2e-13 relative just above x = 1e-3, as for (1 + expm1(-x)/x)/x),
    their series below the thresholds; at x = inf (no dry friction) phi = psi = 0. `xp`: jax.numpy,
    or numpy for jaxsim.numpy_reference (the same operations in both)."""
    em1 = xp.expm1(-x)
    small_phi, small_psi = x < 1e-6, x < 1e-3
    r = 1.0 / xp.where(small_phi, 1.0, x)
    x2 = x * x
    w_phi = xp.where(small_phi, 1.0 - 0.5 * x + x2 * (1.0 / 6.0), -em1 * r)
    psi = xp.where(small_psi, 0.5 - x * (1.0 / 6.0) + x2 * (1.0 / 24.0), (1.0 - w_phi) * r)
    return w_phi, psi, em1


class BristleStep:
    """Exact bristle update over a step h with the relaxation rate frozen at v_n.

    With a = sigma0 |v_n| / g(v_n) and x = a h, and the bristles driven by the mean
    velocity v* over the step:
        z_{n+1} = E z_n + h phi(x) v*,                      E = exp(-x)
        (1/h) int T_f dt = T0 + Deff v*                     (exact for frozen a)
        T0 = sigma0 phi z_n + sigma1 (E - 1) z_n / h
        Deff = sigma0 h psi(x) + sigma1 phi(x) + Fv
    Deff >= 0, so treating v* implicitly keeps the step unconditionally stable.
    """

    def __init__(self, levels: dict, z, v_n, h, _levels_at=None, one=None):
        sigma0 = levels["bristle_stiffness"]
        # g(v) and sigma1(v) at v_n, or (`_levels_at`, see `at_velocity`) taken from a nearby velocity.
        g, sigma1 = _levels_at if _levels_at is not None else (stribeck_level(levels, v_n), microdamping(levels, v_n))
        # No dry friction (g = 0, allowed by the schema): the bristles relax at once.
        a = jnp.where(g > 0, sigma0 * jnp.abs(v_n) / jnp.where(g > 0, g, 1.0), jnp.inf)
        # x feeds phi, psi and E and through them every term below: stored once (`one`: a runtime 1.0,
        # fastmath.stored; None: left to XLA).
        x = stored(a * h, one)
        self.phi, psi, em1 = phi_psi_em1(x)
        self.E = 1.0 + em1  # exp(-x) from the same expm1 (absolute error ~1e-16: it multiplies z)
        self.h, self.one = h, one
        self.levels, self.g, self.sigma1 = levels, g, sigma1
        self.z = z
        self.T0 = sigma0 * self.phi * z + sigma1 * em1 * z * (1.0 / h)
        self.Deff = sigma0 * h * psi + sigma1 * self.phi + levels["viscous"]

    def at_velocity(self, z, v_n, levels: dict | None = None) -> BristleStep:
        """The step from (z, v_n) with this step's Stribeck level g (smooth in v) held: the
        relaxation rate sigma0 |v_n| / g and the micro-damping sigma1(v_n) re-evaluated, two
        transcendental calls instead of five. For a predictor, from the previous substep's
        corrector, h/2 away: |v| (with its kink at v = 0) and sigma1 (which changes by orders of
        magnitude within vd = 1e-4 rad/s at breakaway) are exact, g is off by O(h dv/dt)
        (`levels`: current levels, for sigma0, sigma1 and Fv; default: this step's)."""
        levels = self.levels if levels is None else levels
        return BristleStep(levels, z, v_n, self.h, (self.g, microdamping(levels, v_n)), one=self.one)

    def mean_torque(self, v_star):
        return self.T0 + self.Deff * v_star

    def next_z(self, v_star):
        return self.E * self.z + self.h * self.phi * v_star
