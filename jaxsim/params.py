"""Operations on the parameter tree of a model (jaxsim.model.make_model).

`merge(const, varying)`: the shared (unbatched) tree with one scenario's varying leaves put in;
the campaign, the env and the pictures' re-simulation build each lane's tree with it.
"""

from __future__ import annotations


def merge(const, varying: dict):
    """`const` with the leaves of the nested dict `varying` put in (`varying` may hold a subset of the
    keys at any depth; sections not named in it are shared, not copied)."""
    out = dict(const)
    for k, v in varying.items():
        out[k] = merge(const[k], v) if isinstance(v, dict) else v
    return out
