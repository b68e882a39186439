"""Registry of physical effects: one module per effect, one line per effect here.

    from jaxsim.effects import REGISTRY
    REGISTRY["backlash"].parameters

Adding an effect: write `effects/my_effect.py` with a subclass of `Effect`, and add
one `register(...)` line below. Tests parametrised over `REGISTRY` pick it up.
"""

from __future__ import annotations

from .backlash import Backlash
from .base import Effect, EffectContext, Param
from .encoder_error import EncoderError
from .friction_asymmetry import FrictionAsymmetry
from .friction_scale import FrictionScale
from .mesh_ripple import MeshRipple
from .motor_cogging import MotorCogging
from .position_friction import PositionFriction

REGISTRY: dict[str, Effect] = {}


def register(effect: Effect) -> Effect:
    """Add an effect under its stable name; a second effect of the same name is refused."""
    if effect.name in REGISTRY:
        raise ValueError(f"effect '{effect.name}' is already registered")
    REGISTRY[effect.name] = effect
    return effect


register(PositionFriction())
register(FrictionAsymmetry())
register(Backlash())
register(MeshRipple())
register(MotorCogging())
register(EncoderError())
register(FrictionScale())

__all__ = ["REGISTRY", "Effect", "EffectContext", "Param", "register"]
