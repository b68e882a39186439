"""How each effect is fitted when it is a candidate for what the model misses.

An effect's parameters at their defaults leave the plant unchanged; to be fitted
they need a parametrisation that starts there. Each effect declares it beside its
parameters (jaxsim.effects.base.Effect):

- `fit_free`: parameters fitted directly (arrays element by element);
- `fit_polar`: (amplitude, phase) pairs, fitted as u = A cos(phase), w = A sin(phase),
  so that A sin(x + phase) = u sin x + w cos x is linear at A = 0 (a phase alone has
  no gradient there);
- `diagnosis_overrides(t_max)`: shape-setting values the diagnosis chooses (friction_scale's
  time profile: knots spread over the longest run);
- everything else stays at its default (sector tables of position_friction, which
  duplicate its Fourier terms; backlash's initial_contact; cogging periods; teeth).

An effect that declares nothing is fitted generically: an (amplitude, phase) pair if it
has both names, every other parameter free. Its hooks carry it into the torque and
kinematic replays with no further code (`jaxsim.effects.Active`, `jaxsim.diagnosis.channels`).
"""

from __future__ import annotations

from jaxsim.effects import REGISTRY


def template(name: str) -> dict:
    """{'free': (...), 'polar': ((amplitude, phase), ...)}: how effect `name` is fitted."""
    effect = REGISTRY[name]
    params = effect.parameters
    polar = effect.fit_polar
    if polar is None:
        polar = (("amplitude", "phase"),) if {"amplitude", "phase"} <= set(params) else ()
    in_polar = {k for pair in polar for k in pair}
    free = effect.fit_free if effect.fit_free is not None else tuple(k for k in params if k not in in_polar)
    return {"free": tuple(free), "polar": tuple(polar)}


def overrides(name: str, t_max: float) -> dict:
    """Shape-setting parameter values for the diagnosis parametrisation of `name`."""
    return REGISTRY[name].diagnosis_overrides(t_max)
