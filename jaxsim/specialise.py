"""A tick specialised to what a batch shares: shared parameters compiled in as constants.

    model = specialise(model, params, varying=varying)   # the shared leaves that pay, compiled in
    run(model, merge(params, varying), ...)              # the same calls, the same parameter tree

`specialise` records the values of shared parameters in the static `Model` (`Model.constants`,
part of the jit key), and the closed loop (`jaxsim.simulate.ClosedLoop`) puts them back into the
tree as constants (`bind_constants`), where the code that can use a value at trace time does:
the Stribeck power |x|^delta_s is |x| at delta_s = 1 and x^2 at 2, without its log and exp
(`friction._safe_abs_pow`; both shipped configurations have delta_s = 1); everything else XLA
folds as constants.

Which leaves: by default `PAYING`, those measured to make the tick faster (docs/model.md,
"Performance": delta_s compiled in, 11-14 % less time per scenario-step; the drive train compiled
in, 4-7 % more, and the products with its zeros written out at trace time no less, so they are
not); `only=None` compiles in every shared leaf. Per-scenario parameters (`varying`: a nested dict
of leaves, as `params.merge` takes, or paths) stay leaves, and gradients flow through them. A road
that changes a compiled-in leaf between calls compiles once per value, and a run-time value given
for a compiled-in leaf is not read (the constant wins); one that differentiates with respect to it
gets no gradient there. A model without constants is the general tick wherever its parameters
reach the jit as arguments (run_ticks, the campaign, the bench: traced in every parameter); a
caller's jit that closes over concrete parameters gets the Stribeck shortcut too, the same numbers
to rounding.

Results: the same arithmetic with constants folded, so the same to rounding (1e-11 relative on a
run with ideal sensors, tests/test_specialise.py). With a quantised encoder, the closed loop turns
rounding into a reading one quantum off now and then (first after ~2 500-7 000 ticks on the default
campaign), and the runs then differ by ~1e-4 of their rms: as much as the general tick's with one
parameter changed by 4e-16 relative.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from .params import Derived, as_params, merge


def _leaves(tree, prefix=()):
    """(path, value) of every leaf of a parameter tree (sections, effects, derived) or nested dict."""
    if isinstance(tree, Derived):
        tree = tree._asdict()
    if isinstance(tree, Mapping):
        for key in tree:
            yield from _leaves(tree[key], prefix + (key,))
    else:
        yield prefix, tree


def leaf_paths(varying) -> set[tuple]:
    """The leaf paths of a nested dict of leaves (or of a list of paths, dotted or tuples)."""
    if varying is None:
        return set()
    if isinstance(varying, Mapping):
        return {path for path, _ in _leaves(varying)}
    return {tuple(p.split(".")) if isinstance(p, str) else tuple(p) for p in varying}


# The leaves whose compiled-in values make the tick faster (A/B on one pinned core: docs/model.md, "Performance"):
# the Stribeck exponents, the plant's and the model-based compensator's.
PAYING = (("friction", "stribeck_exponent"), ("derived", "compensator", "stribeck_exponent"))


def specialise(model, params, varying=None, only=PAYING):
    """`model` with the float leaves of `params` named in `only` (paths; None: every leaf) compiled in
    as constants, except those in `varying` (a nested dict of the per-scenario leaves, or their paths:
    ("friction", "coulomb") or "friction.coulomb"). `params`: the tree the batch shares (unbatched);
    a leaf with more than one axis is left as it is."""
    params = as_params(params)
    skip = leaf_paths(varying)
    wanted = None if only is None else leaf_paths(only)
    constants = []
    for path, value in _leaves(params):
        if path in skip or any(path[:i] in skip for i in range(1, len(path))):
            continue
        if wanted is not None and path not in wanted:
            continue
        try:
            arr = np.asarray(value)
        except TypeError:  # a tracer (TracerArrayConversionError): not a shared value
            continue
        if arr.dtype.kind != "f" or arr.ndim > 1:
            continue
        # The values as bytes: a NaN leaf equals itself (no recompilation per call) and -0.0 differs from 0.0.
        constants.append((path, arr.dtype.str, arr.shape, np.ascontiguousarray(arr).tobytes()))
    return model._replace(constants=tuple(constants))


def constant_tree(model, dtype=None) -> dict:
    """The model's constants as a nested dict of numpy arrays (`merge`'s form); `dtype`: cast to it (the
    tree's float dtype: a float32 run's constants are float32)."""
    out: dict = {}
    for path, dt, shape, data in model.constants:
        node = out
        for key in path[:-1]:
            node = node.setdefault(key, {})
        node[path[-1]] = np.frombuffer(data, dtype=dt).reshape(shape).astype(dtype or dt)
    return out


def bind_constants(model, params):
    """`params` with the model's constants put in as numpy values (a model without any: `params` as it is).
    Called where a time loop is built (`ClosedLoop`), inside the trace."""
    if not getattr(model, "constants", ()):
        return params
    params = as_params(params)
    return merge(params, constant_tree(model, params.dtype))
