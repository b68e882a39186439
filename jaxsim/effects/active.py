"""The effects of one model with their parameters: every hook loop, written once.

    active = Active(model, params)          # model.effects, in order, with params["effects"][name]
    force = active.force(ctx, params, mech, start=mech.B * tau)
    levels = active.friction_levels(ctx, params["friction"])

The plant (jaxsim.plant), the closed loop and the diagnosis replay (jaxsim.diagnosis.channels)
call the effects only through it, so an effect defined anywhere (a subclass of `Effect`,
registered with `jaxsim.effects.register`) is simulated, fitted and swept with no other code.
Sums start from the caller's value and add the effects in the model's order; friction levels
pass through the effects in the model's order, the plant applying those evaluated once per
controller period (`levels_per_tick`) first (the shipped ones multiply, so the order is moot).
"""

from __future__ import annotations

from .base import EffectContext, MeshReplay
from .parameters import EffectError
from .registry import REGISTRY


def prepared(model, params):
    """`params` with each effect's per-scenario constants added (`Effect.prepare`: a random field's table),
    once per scenario before a time loop (jaxsim.simulate.ClosedLoop, the diagnosis replay) so that
    the hooks inside the loop only interpolate; a tree without such effects is returned as it is."""
    from ..params import as_params

    names = [n for n in model.effects if "prepare" in REGISTRY[n].hooks()]
    if not names:
        return params
    params = as_params(params)
    effects = dict(params.effects)
    for n in names:
        effects[n] = REGISTRY[n].prepare(effects[n])
    return params.replace(effects=effects)


class Active:
    def __init__(self, model, params):
        """The effects of `model` (names in the registry), with their parameters from `params["effects"]`."""
        self.names = tuple(model.effects)
        self._entries = tuple((REGISTRY[n], params["effects"][n]) for n in self.names)

    def __bool__(self) -> bool:
        return bool(self._entries)

    def with_hook(self, hook: str) -> tuple[str, ...]:
        """Names of the effects that define `hook` (jaxsim.effects.base.HOOKS)."""
        return tuple(e.name for e, _ in self._entries if hook in e.hooks())

    def without(self, names) -> Active:
        """The same effects less `names`."""
        out = object.__new__(Active)
        out._entries = tuple((e, p) for e, p in self._entries if e.name not in names)
        out.names = tuple(e.name for e, _ in out._entries)
        return out

    def force(self, ctx: EffectContext, params: dict, mech, start):
        """`start` plus every effect's generalised force (n,), and the linear HD spring's force on the mesh
        offsets (`mesh_offset`): -k_HD offset along the mesh."""
        for effect, p in self._entries:
            f = effect.force(p, ctx, params, mech)
            if f is not None:
                start = start + f
        if self.with_hook("mesh_offset"):
            start = start - mech.stiffness_mesh * self.mesh_offset(ctx) * mech.mesh
        return start

    def mesh_offset(self, ctx: EffectContext):
        """The sum of the effects' kinematic offsets of the HD spring's twist (rad at the HD output; 0.0: none)."""
        total = 0.0
        for effect, p in self._entries:
            e = effect.mesh_offset(p, ctx)
            if e is not None:
                total = total + e
        return total

    def friction_levels(self, ctx: EffectContext, levels: dict, per_tick: bool | None = None) -> dict:
        """`levels` through the effects' friction_levels hooks; `per_tick` True / False: only the effects
        evaluated once per controller period (Effect.levels_per_tick) / only the others; None: all."""
        for effect, p in self._entries:
            if per_tick is None or effect.levels_per_tick == per_tick:
                levels = effect.friction_levels(p, ctx, levels)
        return levels

    def has_per_tick_levels(self) -> bool:
        return any(e.levels_per_tick for e, _ in self._entries)

    def encoder_error(self, ctx: EffectContext, start):
        """`start` plus every effect's band-encoder reading error (rad)."""
        for effect, p in self._entries:
            e = effect.encoder_error(p, ctx)
            if e is not None:
                start = start + e
        return start

    def initial_offset(self, params: dict, mech, start):
        """`start` plus every effect's offset of the initial body angles (n,)."""
        for effect, p in self._entries:
            offset = effect.initial_offset(p, params, mech)
            if offset is not None:
                start = start + offset
        return start

    def replay_mesh(self, mech, mesh: MeshReplay):
        """The mesh twist of the one effect with a mesh law (`Effect.replay_mesh`), or None if none has
        one. A mesh law is the whole law of the mesh, so two of them do not compose: refused."""
        names = self.with_hook("replay_mesh")
        if len(names) > 1:
            raise EffectError(f"effects {', '.join(names)} each define the mesh law (replay_mesh): at most one may")
        for effect, p in self._entries:
            if effect.name in names:
                twist = effect.replay_mesh(p, mech, mesh)
                if twist is None:
                    raise EffectError(f"effect '{effect.name}': replay_mesh returned no twist")
                return twist
        return None
