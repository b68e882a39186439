"""The parameter tree of a model: a small typed container (jaxsim.model.make_model builds it).

    model, params = make_model(load_config("micado"))
    params.dtype                      # float64 (float32 after cast_params)
    params["friction"]                # the configuration's [friction], SI values
    params.effects["backlash"]        # an added effect's parameters
    params.derived.feedforward_inertia

`Params` holds three things apart: the configuration's sections (SI values, one dict per
section), the parameters of the added effects, and the values derived from the
configuration (`Derived`), which are not configuration entries and are not written back
into a fitted configuration. It is a JAX pytree (every leaf may carry a batch axis) and a
mapping (`params["friction"]`, `params["effects"]`, `params["derived"]`) whose top level is
not assigned to: a variant is `params.replace(friction={...})`, or built with dict idioms
(`{**params, "friction": ...}`: a plain dict, which `as_params` turns back into a `Params`, as
the simulation's entry points do). The section dicts themselves are plain dicts, shared
between a tree and its variants: change them by replacing them, not in place.

`merge(const, varying)`: the shared (unbatched) tree with one scenario's varying leaves put
in; the campaign, the env and the pictures' re-simulation build each lane's tree with it.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, NamedTuple

import jax


class Derived(NamedTuple):
    """Values make_model derives from the configuration."""

    feedforward_inertia: Any  # kg m^2 (kg on a linear axis): bearing-referred inertia of the controller's feed-forward
    compensator: dict  # the nominal LuGre friction the model-based compensator uses, unchanged by perturbations


_OWN = ("effects", "derived")


@jax.tree_util.register_pytree_node_class
class Params(Mapping):
    __slots__ = ("sections", "effects", "derived")

    def __init__(self, sections: dict, effects: dict, derived: Derived):
        clash = set(sections) & set(_OWN)
        if clash:
            raise ValueError(f"a configuration section may not be named {sorted(clash)}")
        self.sections = dict(sections)
        self.effects = dict(effects)
        self.derived = derived if isinstance(derived, Derived) else Derived(**derived)

    # -- typed access ------------------------------------------------------------------------------
    @property
    def dtype(self):
        """The float dtype of the tree (the load inertia's: every leaf has it, cast_params keeps it so)."""
        import jax.numpy as jnp

        return jnp.result_type(self.sections["load"]["inertia"])

    def replace(self, effects: dict | None = None, derived: Derived | None = None, **sections) -> Params:
        """A copy with sections, the effects or the derived values replaced."""
        return Params({**self.sections, **sections}, self.effects if effects is None else effects,
                      self.derived if derived is None else derived)

    # -- the mapping view ---------------------------------------------------------------------------
    def __getitem__(self, key: str):
        if key == "effects":
            return self.effects
        if key == "derived":
            return self.derived
        return self.sections[key]

    def __iter__(self):
        yield from self.sections
        yield from _OWN

    def __len__(self) -> int:
        return len(self.sections) + len(_OWN)

    def __repr__(self) -> str:
        return f"Params(sections={sorted(self.sections)}, effects={sorted(self.effects)})"

    # -- pytree ---------------------------------------------------------------------------------
    def tree_flatten(self):
        return (self.sections, self.effects, self.derived), None

    @classmethod
    def tree_unflatten(cls, aux, children):
        out = object.__new__(cls)
        out.sections, out.effects, out.derived = children
        return out


def as_params(tree) -> Params:
    """`tree` as a Params: itself, or a mapping with the same keys (a variant built with dict idioms)."""
    if isinstance(tree, Params):
        return tree
    if not isinstance(tree, Mapping) or "derived" not in tree:
        raise TypeError("expected the parameter tree of jaxsim.model.make_model (a Params, or a mapping with its "
                        f"keys 'effects' and 'derived'), got {type(tree).__name__}")
    derived = tree["derived"]
    if isinstance(derived, Mapping):
        derived = Derived(**derived)
    return Params({k: v for k, v in tree.items() if k not in _OWN}, tree.get("effects", {}), derived)


def merge(const, varying: dict):
    """`const` with the leaves of the nested dict `varying` put in (`varying` may hold a subset of the
    keys at any depth; sections not named in it are shared, not copied). A Params stays a Params."""
    if isinstance(const, Derived):  # a NamedTuple: its fields replaced
        return const._replace(**{k: merge(getattr(const, k), v) if isinstance(v, dict) else v
                                 for k, v in varying.items()})
    out = dict(const)
    for k, v in varying.items():
        out[k] = merge(const[k], v) if isinstance(v, dict) else v
    return as_params(out) if isinstance(const, Params) else out
