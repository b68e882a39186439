"""An effect's parameters checked: defaults, overrides, physical bounds (`Param.bounds`), the parts of
the drive train it needs. Used by jaxsim.model.make_model and by the configuration reader."""

from __future__ import annotations

from typing import TYPE_CHECKING

import jax.numpy as jnp

from .registry import REGISTRY

if TYPE_CHECKING:
    from ..mechanics import Structure


class EffectError(ValueError):
    """An effect that does not exist, or a parameter it does not have."""


def effect_params(name: str, overrides: dict | None = None, structure: Structure | None = None) -> dict:
    """The parameters of effect `name`: its defaults with `overrides` applied and checked."""
    if name not in REGISTRY:
        raise EffectError(f"unknown effect '{name}' (registered: {', '.join(sorted(REGISTRY))})")
    effect = REGISTRY[name]
    if structure is not None:
        for need in effect.requires:
            if need == "transmission" and not structure.has_transmission:
                raise EffectError(f"effect '{name}' needs a [transmission] section in the configuration")
    p = effect.default_params()
    for key, value in (overrides or {}).items():
        if key not in effect.parameters:
            raise EffectError(f"effect '{name}' has no parameter '{key}' (it has: {', '.join(effect.parameters)})")
        arr = jnp.asarray(value, dtype=float)
        if arr.ndim != p[key].ndim:
            kind = "a list" if p[key].ndim else "a number"
            raise EffectError(f"effect '{name}': parameter '{key}' must be {kind}")
        p[key] = arr
    message = effect.check(p)
    if message:
        raise EffectError(f"effect '{name}': {message}")
    for key, spec in effect.parameters.items():
        if spec.outside(p[key]):
            lo, hi = spec.bounds
            raise EffectError(f"effect '{name}': parameter '{key}' must lie in [{lo:g}, {hi:g}] {spec.unit}")
    return p
