"""The registry of physical effects by stable name (the shipped ones are registered in
jaxsim/effects/__init__.py; a user's effect with `register`, from any module)."""

from __future__ import annotations

from .base import Effect

REGISTRY: dict[str, Effect] = {}


def register(effect: Effect) -> Effect:
    """Add an effect under its stable name; a second effect of the same name is refused."""
    if effect.name in REGISTRY:
        raise ValueError(f"effect '{effect.name}' is already registered")
    REGISTRY[effect.name] = effect
    return effect


def unregister(name: str) -> Effect:
    """Remove effect `name` from the registry (a user's or a test's effect); returns it."""
    return REGISTRY.pop(name)
