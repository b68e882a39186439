"""A model = static structure (`Model`, hashable, the jit key) + a parameter pytree.

    model, params = make_model(load_config("test_stand"), effects={"backlash": {"width": 9.7e-5}})

`params` is a `jaxsim.params.Params`: the configuration's sections (SI values), one dict
per added effect, and apart from both the derived values (the controller's feed-forward
inertia, the nominal friction of the model-based compensator). Any leaf may carry a
leading batch axis (campaigns vmap over it). Structure — which bodies exist,
which effects are compiled in, the controller period and substeps, noise on or
off — is static.
"""

from __future__ import annotations

import functools
import re
from typing import NamedTuple

import jax
import jax.numpy as jnp

from .config import Config
from .effects.parameters import EffectError, effect_params
from .mechanics import Structure, bearing_referred_inertia
from .params import Derived, Params

COMPENSATIONS = ("none", "lugre")


class Model(NamedTuple):
    name: str
    axis: str  # rotary | linear
    structure: Structure
    effects: tuple[str, ...]  # names in REGISTRY, applied in this order
    dt: float  # s, controller period
    substeps: int  # plant substeps per controller period
    noise: bool  # sensor noise on
    compensation: str  # none | lugre (model-based friction compensation in the torque loop)
    # Parameters compiled in as constants: (path, dtype, shape, value bytes) per leaf (jaxsim.specialise; empty:
    # every parameter a run-time argument, the general tick).
    constants: tuple = ()


def make_model(config: Config, effects: dict[str, dict] | None = None, compensation: str = "none",
               noise: bool = True, substeps: int | None = None) -> tuple[Model, Params]:
    """Static model and parameter pytree from a validated configuration.

    `effects` maps effect name -> parameter overrides; it is merged over the
    configuration's own [effects.*] tables (an effect in both: its parameters updated).

    Switches JAX's float64 on for the process first (`jaxsim.enable_x64()`): the model's
    parameters and everything simulated with them are float64 (importing jaxsim does not)."""
    from .runtime import enable_x64

    enable_x64()
    if compensation not in COMPENSATIONS:
        raise ValueError(f"compensation must be one of {COMPENSATIONS}, got {compensation!r}")
    structure = Structure(config.has("transmission"), config.has("support"), config.has("cold_structure"))
    sections = {section: {k: jnp.asarray(e.value) for k, e in entries.items()}
                for section, entries in config.sections.items()}
    derived = Derived(feedforward_inertia=_referred_inertia(structure, sections),
                      compensator=dict(sections["friction"]))  # nominal model, unchanged by perturbations
    # The configuration's [effects.*] tables first; `effects` adds effects and overrides their parameters.
    merged = {name: dict(ov) for name, ov in getattr(config, "effect_overrides", dict)().items()}
    for name, ov in (effects or {}).items():
        merged.setdefault(name, {}).update(ov or {})
    effects = merged
    params = Params(sections, {name: effect_params(name, ov, structure) for name, ov in effects.items()}, derived)
    model = Model(
        name=config.name,
        axis=config.axis,
        structure=structure,
        effects=tuple(effects),
        dt=1.0 / config.value("controller", "rate"),
        substeps=int(substeps if substeps is not None else config.value("controller", "substeps")),
        noise=bool(noise),
        compensation=compensation,
    )
    return model, params


@functools.partial(jax.jit, static_argnums=0)
def _referred_inertia(structure, sections):
    """bearing_referred_inertia compiled as one program: eagerly, its some thirty small operations compiled one
    by one (~1 s at a process's first model)."""
    return bearing_referred_inertia(structure, sections)


def cast_params(params: Params, dtype) -> Params:
    """The same parameter tree in another float dtype (float32 runs)."""
    return jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype=dtype), params)


_SPLIT = re.compile(r",(?![^\[]*\])")


def parse_effect_spec(spec: str) -> tuple[str, dict]:
    """'backlash:width=9.7e-5' or 'position_friction:coulomb_cos=[0.1 0 0 0]' -> (name, overrides)."""
    name, _, rest = spec.partition(":")
    name = name.strip()
    overrides = {}
    if rest.strip():
        for item in _SPLIT.split(rest):
            key, eq, value = item.partition("=")
            if not eq:
                raise EffectError(f"--effect {spec}: expected key=value, got '{item}' "
                                  f"(e.g. --effect {name}:{item.strip() or 'key'}=1.0; a list as key=[a b c])")
            value = value.strip()
            if key.strip() in overrides:
                raise EffectError(f"--effect {spec}: '{key.strip()}' is given twice; give each parameter once")
            try:
                if value.startswith("["):
                    numbers = value.strip("[]").replace(",", " ").split()
                    overrides[key.strip()] = [float(x) for x in numbers]
                else:
                    overrides[key.strip()] = float(value)
            except ValueError:
                raise EffectError(f"--effect {spec}: '{key.strip()}' has a non-numeric value '{value}' "
                                  f"(give a number, or a list as {key.strip()}=[a b c])") from None
    return name, overrides
