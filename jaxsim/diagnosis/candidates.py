"""How each effect is fitted when it is a candidate for what the model misses.

An effect's parameters at their defaults leave the plant unchanged; to be fitted
they need a parametrisation that starts there. `TEMPLATES` gives it for the
registered effects:

- `free`: parameters fitted directly (arrays element by element);
- `polar`: (amplitude, phase) pairs, fitted as u = A cos(phase), w = A sin(phase),
  so that A sin(x + phase) = u sin x + w cos x is linear at A = 0 (a phase alone has
  no gradient there);
- `overrides`: shape-setting values the diagnosis chooses (friction_scale's time
  profile: knots spread over the longest run, 5 knots: a slow drift of the friction
  level in time, the friction simulator's ramp);
- everything else stays at its default (sector tables of position_friction, which
  duplicate its Fourier terms; backlash's initial_contact; cogging periods; teeth).

An effect registered later without a template is fitted generically: every
parameter free, an (amplitude, phase) pair if it has both names. Its hooks
(friction_levels, force, encoder_error) carry it into the torque and kinematic
replays with no further code (`jaxsim.diagnosis.channels`).
"""

from __future__ import annotations

import numpy as np

from jaxsim.effects import REGISTRY

PROFILE_KNOTS = 5

TEMPLATES: dict[str, dict] = {
    "position_friction": {"free": ("coulomb_cos", "coulomb_sin", "stiction_cos", "stiction_sin")},
    "friction_asymmetry": {"free": ("coulomb", "stiction", "viscous")},
    "backlash": {"free": ("width",)},
    "mesh_ripple": {"polar": (("amplitude", "phase"),)},
    "motor_cogging": {"polar": (("amplitude", "phase"),)},
    "encoder_error": {"free": ("cos", "sin")},
    "friction_scale": {"free": ("profile_factor",), "overrides": "time_profile"},
}


def template(name: str) -> dict:
    """The fit template of effect `name` (generic for an effect without one)."""
    if name in TEMPLATES:
        return TEMPLATES[name]
    params = REGISTRY[name].parameters
    polar = (("amplitude", "phase"),) if {"amplitude", "phase"} <= set(params) else ()
    in_polar = {k for pair in polar for k in pair}
    return {"free": tuple(k for k in params if k not in in_polar), "polar": polar}


def overrides(name: str, t_max: float) -> dict:
    """Shape-setting parameter values for the diagnosis parametrisation of `name`."""
    if template(name).get("overrides") == "time_profile":
        return {"profile_time": list(np.linspace(0.0, max(t_max, 1e-3), PROFILE_KNOTS)),
                "profile_factor": [1.0] * PROFILE_KNOTS}
    return {}
