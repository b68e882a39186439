"""Reference trajectories theta_ref(t) for the bearing; rate and acceleration by autodiff.

Each profile is a pure function theta(p, t) of its parameter dict; `evaluate`
returns (theta, omega, alpha) with forward-mode derivatives, so any new profile
(a field-rotation track, say) needs only its angle.

- constant:       omega_ref held at `velocity` after a raised-cosine start of `ramp` s
- sine-velocity:  the seed's positioning test (6.3.3, Figs. 119-120):
                  omega(t) = velocity/2 (1 - cos(2 pi t / period)), from rest, 0..velocity
- reversal:       theta(t) = amplitude (sin(2 pi t / period + phase) - sin(phase)): velocity reversals
- chirp:          theta(t) = amplitude sin(2 pi (f0 t + (f1 - f0) t^2 / (2 duration)))
- field:          the Nasmyth-A field rotation of a target (jaxsim.trajectory):
                  theta(t) = F_N(dec, ha + OMEGA_EARTH t) - F_N(dec, ha) + slew(t),
                  slew(t) = slew_angle (1 - s(t / slew_duration)), s(u) = 10u^3 - 15u^4 + 6u^5 on [0, 1]:
                  a start `slew_angle` off the track, onto it by a minimum-jerk move (zero rate and
                  acceleration at both ends; peak rate 1.875 slew_angle / slew_duration)

float64 as the rest of jaxsim: once `jaxsim.enable_x64()` (or `make_model`) has run; see
jaxsim/runtime.py.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from .plant import Reference
from .trajectory import field_rotation_track, field_track_constants


def _constant(p, t):
    v, tr = p["velocity"], p["ramp"]
    ramp = v * (0.5 * t - tr / (2 * jnp.pi) * jnp.sin(jnp.pi * jnp.minimum(t, tr) / tr))
    return jnp.where(t < tr, ramp, v * (t - 0.5 * tr))


def _sine_velocity(p, t):
    v, period = p["velocity"], p["period"]
    w = 2 * jnp.pi / period
    return 0.5 * v * (t - jnp.sin(w * t) / w)


def _reversal(p, t):
    return p["amplitude"] * (jnp.sin(2 * jnp.pi * t / p["period"] + p["phase"]) - jnp.sin(p["phase"]))


def _chirp(p, t):
    phase = p["f0"] * t + (p["f1"] - p["f0"]) * t * t / (2 * p["duration"])
    return p["amplitude"] * jnp.sin(2 * jnp.pi * phase)


def _field(p, t):
    track = field_rotation_track(p["dec"], p["ha"], t, refraction_weight=p["refraction"],
                                 pressure_hpa=p["pressure"], temperature_c=p["temperature"],
                                 constants=p.get(_FIELD_CONSTANTS))
    if "slew_angle" not in p:
        return track
    d = p["slew_duration"]
    u = jnp.clip(t / jnp.where(d > 0, d, 1.0), 0.0, 1.0)
    u = jnp.where(d > 0, u, 1.0)
    done = u * u * u * (10.0 + u * (-15.0 + 6.0 * u))
    return track + p["slew_angle"] * (1.0 - done)


_FIELD_CONSTANTS = "_track"  # key of the per-track constants `prepare` adds


def _prepare_field(p):
    c = field_track_constants(p["dec"], p["ha"], refraction_weight=p["refraction"], pressure_hpa=p["pressure"],
                              temperature_c=p["temperature"])
    return {**p, _FIELD_CONSTANTS: c}


# Optional per-profile preparation: constants of a track computed once, before a time loop
# (jaxsim.simulate.run_ticks), instead of in every substep. The angle is the same either way.
_PREPARE = {"field": _prepare_field}


# Profiles smooth on the scale of a few tens of controller periods whatever their parameters: their
# reference may be evaluated exactly every simulate.NOISE_CHUNK ticks and interpolated between
# (simulate.run_ticks). The field track follows the Earth's rotation; the others have periods and
# frequencies that a user may set to anything, so they are evaluated at every tick.
SMOOTH_PROFILES = frozenset({"field"})


def prepare(name: str, p: dict) -> dict:
    """`p` with the constants of profile `name` that do not change along the track added."""
    return _PREPARE[name](p) if name in _PREPARE else p


# name -> (theta function, defaults {param: (value, unit, meaning)})
PROFILES = {
    "constant": (_constant, {
        "velocity": (0.01, "rad/s", "held bearing velocity"),
        "ramp": (2.0, "s", "duration of the raised-cosine start"),
    }),
    "sine-velocity": (_sine_velocity, {
        "velocity": (2.5e-3, "rad/s", "peak velocity (0.145 deg/s: the largest ELT field-rotation rate outside a "
                                        "1.5 deg zenith distance, derot reproduce field-rotation)"),
        "period": (60.0, "s", "period of the velocity sine"),
    }),
    "reversal": (_reversal, {
        "amplitude": (0.01, "rad", "position amplitude"),
        "period": (10.0, "s", "period"),
        "phase": (0.0, "rad", "phase at t = 0 (-pi/2: start from rest); theta(0) = 0 always"),
    }),
    "chirp": (_chirp, {
        "amplitude": (1e-4, "rad", "position amplitude"),
        "f0": (0.1, "Hz", "start frequency"),
        "f1": (50.0, "Hz", "end frequency"),
        "duration": (20.0, "s", "sweep duration"),
    }),
    "field": (_field, {
        "dec": (-0.3, "rad", "target declination"),
        "ha": (-0.1, "rad", "hour angle at the start"),
        "refraction": (0.0, "1", "1: use the apparent (refracted) altitude"),
        "pressure": (750.0, "hPa", "air pressure for the refraction"),
        "temperature": (10.0, "degC", "air temperature for the refraction"),
        "slew_angle": (0.0, "rad", "start this far off the track (at rest) and slew onto it"),
        "slew_duration": (0.0, "s", "duration of that minimum-jerk slew (0: no slew)"),
    }),
}


def profile_params(name: str, **overrides) -> dict:
    """Defaults of profile `name` with `overrides` (unknown names refused)."""
    if name not in PROFILES:
        raise ValueError(f"unknown profile '{name}' (known: {', '.join(PROFILES)})")
    defaults = PROFILES[name][1]
    unknown = set(overrides) - set(defaults)
    if unknown:
        raise ValueError(f"profile '{name}' has no parameter {sorted(unknown)} (it has {sorted(defaults)})")
    return {k: jnp.asarray(overrides.get(k, spec[0]), dtype=float) for k, spec in defaults.items()}


def evaluate(theta_fn, p: dict, t) -> Reference:
    """(theta, d theta/dt, d2 theta/dt2) at t by nested forward-mode autodiff."""
    one = jnp.ones_like(t)

    def first(s):
        return jax.jvp(lambda u: theta_fn(p, u), (s,), (one,))

    (theta, omega), (_, alpha) = jax.jvp(first, (t,), (one,))
    return Reference(theta, omega, alpha)
