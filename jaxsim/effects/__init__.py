"""Physical effects: one module per effect, one line per shipped effect here.

    from jaxsim.effects import REGISTRY
    REGISTRY["backlash"].parameters

Adding an effect: write a subclass of `Effect` (jaxsim.effects.base: parameters with units,
neutral defaults and bounds; hooks) in a file of its own, anywhere, and `register()` an
instance; the plant, the diagnosis and campaign variables ("NAME.PARAM") then use it through
`Active`; the commands load such a file with `--effect-file FILE.py` (`load_effect_file`). A
shipped effect lives in `effects/my_effect.py` with one `register(...)` line below; tests
parametrised over `REGISTRY` pick it up.
"""

from __future__ import annotations

from .active import Active, prepared
from .backlash import Backlash
from .base import Effect, EffectContext, MeshReplay, Param
from .encoder_error import EncoderError
from .friction_asymmetry import FrictionAsymmetry
from .friction_scale import FrictionScale
from .harmonic_drive_friction import HarmonicDriveFriction
from .mesh_ripple import MeshRipple
from .motor_cogging import MotorCogging
from .position_friction import PositionFriction
from .random_friction import RandomFriction
from .registry import REGISTRY, register, unregister
from .transmission_error import TransmissionError
from .user_files import effect_source, load_effect_file

register(PositionFriction())
register(FrictionAsymmetry())
register(Backlash())
register(MeshRipple())
register(MotorCogging())
register(EncoderError())
register(FrictionScale())
register(HarmonicDriveFriction())
register(TransmissionError())
register(RandomFriction())

__all__ = ["REGISTRY", "Active", "Effect", "EffectContext", "MeshReplay", "Param", "effect_source", "load_effect_file",
           "prepared", "register", "unregister"]
