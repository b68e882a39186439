"""Whether a candidate's fit is a physical, identified answer: only such a fit may be named.

Two tests, on the fitted values before they are projected into the parameters' bounds:

- **physical**: the effect's own `Effect.implausible` (by default, every parameter inside its
  declared `Param.bounds`; an effect adds joint conditions, e.g. position-dependent friction's
  harmonics may not make a level vanish);
- **identified**: the effect's fitted parameters, as deviations from their neutral values in the
  fit's coordinates (a polar pair as u = A cos, w = A sin), must stand out of their Gauss-Newton
  covariance: the Wald statistic x' C^-1 x at least the number of parameters k, i.e. on average a
  standard error below the value. Parameters that trade exactly with the base or with each
  other get huge standard errors (`fitting.covariance`), and the candidate fails here.

A candidate that fails either is reported with `plausible: false` and `implausible` (why), and is
never significant.
"""

from __future__ import annotations

import numpy as np

from jaxsim.effects import REGISTRY


def _effect_slice(layout, name: str) -> np.ndarray:
    """Indices into the fit's x of the entries of effect `name`."""
    out, i = [], 0
    for e in layout:
        if e.group == name:
            out += list(range(i, i + e.width))
        i += e.width
    return np.array(out, dtype=int)


def _neutral_x(layout, scales, name: str) -> np.ndarray:
    """The fit coordinates of effect `name` at its neutral (default) values."""
    effect = REGISTRY[name]
    out, i = [], 0
    for e in layout:
        if e.group == name:
            if e.kind == "polar":
                out += [0.0, 0.0]
            else:
                default = np.ravel(np.asarray(effect.parameters[e.path[2]].default, dtype=float))
                # An array default shorter than the fitted array (a one-knot profile, no deviates): its last
                # value, or 0 when it is empty.
                value = float(default[min(e.index or 0, default.size - 1)]) if default.size else 0.0
                out.append(value / scales[i])
        i += e.width
    return np.array(out, dtype=float)


def wald(state, name: str) -> tuple[float, int]:
    """(x' C^-1 x, k) of effect `name`'s fitted deviation from neutral in `state`'s fit."""
    idx = _effect_slice(state.layout, name)
    if idx.size == 0:
        return 0.0, 0
    dev = state.x[idx] - _neutral_x(state.layout, state.scales, name)
    C = state.cov[np.ix_(idx, idx)]
    if not np.all(np.isfinite(C)):
        return 0.0, int(idx.size)
    return float(dev @ np.linalg.pinv(C) @ dev), int(idx.size)


def assess(state, name: str) -> tuple[bool, str | None]:
    """(plausible, why not) of effect `name`'s fit in `state` (raw fitted parameters, covariance)."""
    p = {k: np.asarray(v) for k, v in state.params["effects"][name].items()}
    why = REGISTRY[name].implausible(p)
    if why is not None:
        return False, f"not physical: {why}"
    w, k = wald(state, name)
    if k and not w >= k:
        return False, (f"not identified: its {k} fitted parameter{'s' if k > 1 else ''} stand{'s' if k == 1 else ''} "
                       f"{np.sqrt(max(w, 0.0) / k):.2g} standard errors from neutral (rms), below 1")
    return True, None


def of_effect(report: dict, name: str, field: str) -> dict:
    """{param: report[...][field]} of effect `name` from `fitting.parameter_report` ('value' or 'std'; arrays
    element by element)."""
    return {k.split(".", 1)[1]: v[field] for k, v in report.items() if k.split(".", 1)[0] == name}
