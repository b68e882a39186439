"""How far a scenario is from failing: the friction factor at which it fails, the support stiffness it needs.

    from jaxsim.campaign.margins import margin_scenarios, search_margins
    ids = margin_scenarios(plan, ds)                 # the worst of each stratum + a regular subsample
    found = search_margins(plan, ids)                # {"failing_friction_factor": ..., "required_support_stiffness": ...}

For each chosen scenario, two bisections run side by side, every lane of both in one vmapped batch
per step (runner.simulate_inputs), each step a full pre-roll + exposure:

- `failing_friction_factor` (1): the friction factor (the campaign's friction_factor: Fc, Fs and
  Fv together, seed 6.3.3.1) at which the scenario stops meeting the requirement (cryostat rms
  <= 2 and PtV <= 6 arcsec, unsaturated, finite), everything else of the scenario kept, searched
  over [1 / margin_factor_max, margin_factor_max] (absolute factors). inf: it still passes at
  margin_factor_max; 0: it fails already at 1 / margin_factor_max; NaN for a scenario whose own
  factor is 0 (no friction to scale).
- `required_support_stiffness` (N m/rad): the smallest support stiffness k_S (damping at a constant
  ratio, as the support_stiffness variable) with which it still passes, searched over
  [k_S / STIFFNESS_SPAN, k_S x STIFFNESS_SPAN] around its own. inf: it fails even at the top;
  the bottom of the bracket where it passes there too.

Bisection is on the logarithm and takes the pass/fail boundary to be a single crossing (more friction
or a softer support never helps); where it is not, the value is a crossing, not the first one. The
step count gives the resolution: BISECTION_STEPS halvings of the bracket's log width.
"""

from __future__ import annotations

import math

import numpy as np

BISECTION_STEPS = 6  # halvings: a friction bracket of a factor 8 to 8^(1/64) = 3.3 %, a stiffness one of 100 to 7.5 %
STIFFNESS_SPAN = 100.0  # k_S searched from its value / 100 to x 100


def margin_scenarios(plan, ds) -> np.ndarray:
    """The scenarios whose margins are searched: per stratum its `margin_worst` worst (largest
    requirement_ratio) simulated, finite ones, and every (n / margin_regular)-th simulated scenario."""
    spec = plan.spec
    sim = ds["simulated"].values & ds["finite"].values
    ratio = np.where(np.isfinite(ds["requirement_ratio"].values), ds["requirement_ratio"].values, np.inf)
    stratum = ds["stratum"].values
    chosen = set()
    if spec.margin_worst:
        for s in np.unique(stratum):
            members = np.nonzero(sim & (stratum == s))[0]
            order = members[np.argsort(-ratio[members], kind="stable")]
            chosen.update(int(i) for i in order[:spec.margin_worst])
    if spec.margin_regular:
        step = max(1, spec.n // spec.margin_regular)
        chosen.update(int(i) for i in np.nonzero(sim)[0] if i % step == 0)
    return np.array(sorted(chosen), np.int64)


def _passes(plan, summaries) -> np.ndarray:
    from ..metrics import meets
    from .runner import summary_metrics

    m = summary_metrics(summaries, float(plan.params["motor"]["torque_max"]))
    return m["finite"] & ~m["saturated"] & meets(m["cryostat_rms"], m["cryostat_ptv"])


def _with(plan, ids, friction_gain, stiffness):
    """scenario_inputs of `ids` with the friction levels x `friction_gain` and the support stiffness set."""
    from .scenarios import scenario_inputs, support_leaves

    varying, pp_var, keys = scenario_inputs(plan, ids)
    varying["friction"] = {k: v * friction_gain for k, v in varying["friction"].items()}
    varying["support"] = support_leaves(plan.params, stiffness)
    return varying, pp_var, keys


def search_margins(plan, ids: np.ndarray, progress=None, passed=None) -> dict[str, np.ndarray]:
    """{failing_friction_factor, required_support_stiffness}: (len(ids),) arrays (see the module).

    `passed`: whether each scenario passes at its own values, when known (the campaign's result: one
    batch, and its compilation, fewer); else simulated first."""
    from .runner import simulate_inputs
    from .scenarios import support_stiffness

    spec = plan.spec
    n = len(ids)
    out = {"failing_friction_factor": np.full(n, np.nan), "required_support_stiffness": np.full(n, np.nan)}
    if n == 0:
        return out
    own_f = plan.design["friction_factor"][ids]
    frictionless = own_f <= 0  # nothing to scale: NaN
    own_f = np.where(frictionless, 1.0, own_f)
    own_k = support_stiffness(plan.params, plan.design["support_stiffness"][ids])  # make_plan: [support] exists
    # log brackets [lo, hi] per lane: the scenario's own value is one end (its campaign result says which),
    # the far end is tried first.
    if passed is None:
        passed = np.asarray(_passes_at(plan, ids, np.ones(n), own_k, simulate_inputs), bool)
        if progress:
            progress(1)
    passed = np.asarray(passed, bool)
    span_f = math.log(spec.margin_factor_max)
    lf = np.clip(np.log(own_f), -span_f, span_f)  # the bracket's own end inside the searched range
    f_lo, f_hi = np.where(passed, lf, -span_f), np.where(passed, span_f, lf)
    lk = np.log(own_k)
    span_k = math.log(STIFFNESS_SPAN)
    k_lo, k_hi = np.where(passed, lk - span_k, lk), np.where(passed, lk, lk + span_k)
    # the far ends: friction hi (passed) or lo (failed); stiffness lo (passed) or hi (failed)
    f_far = np.where(passed, f_hi, f_lo)
    k_far = np.where(passed, k_lo, k_hi)
    p_f, p_k = _pair(plan, ids, np.exp(f_far) / own_f, np.exp(k_far), own_k, simulate_inputs)
    if progress:
        progress(1)
    # friction: passes at the far top -> inf; fails at the far bottom -> 0
    f_inf = passed & p_f
    f_zero = ~passed & ~p_f
    f_lo = np.where(~passed & p_f, f_far, f_lo)
    # stiffness: passes at the far bottom -> the bottom; fails at the far top -> inf
    k_bottom = passed & p_k
    k_inf = ~passed & ~p_k
    k_hi = np.where(~passed & p_k, k_far, k_hi)
    for _ in range(BISECTION_STEPS):
        f_mid, k_mid = 0.5 * (f_lo + f_hi), 0.5 * (k_lo + k_hi)
        p_f, p_k = _pair(plan, ids, np.exp(f_mid) / own_f, np.exp(k_mid), own_k, simulate_inputs)
        f_lo, f_hi = np.where(p_f, f_mid, f_lo), np.where(p_f, f_hi, f_mid)
        k_lo, k_hi = np.where(p_k, k_lo, k_mid), np.where(p_k, k_mid, k_hi)
        if progress:
            progress(1)
    # the failing factor: the bracket's failing end (friction); the needed stiffness: its passing end
    out["failing_friction_factor"] = np.where(frictionless, np.nan,
                                              np.where(f_inf, np.inf, np.where(f_zero, 0.0, np.exp(f_hi))))
    out["required_support_stiffness"] = np.where(k_inf, np.inf, np.where(k_bottom, np.exp(k_lo), np.exp(k_hi)))
    return out


def steps(passed_known: bool = True) -> int:
    """Batches search_margins simulates (its progress count): the far ends, the halvings, and the own
    values first unless they are known."""
    return BISECTION_STEPS + 1 + (not passed_known)


def _run(plan, ids, gain, stiffness, simulate_inputs) -> np.ndarray:
    """Passes, per lane: the lanes split evenly over the local devices (equal shapes: one compilation),
    the last part padded with its own last lane."""
    import jax

    devices = jax.local_devices()
    parts = min(len(devices), len(ids))
    size = -(-len(ids) // parts)
    pad = size * parts - len(ids)
    take = np.concatenate([np.arange(len(ids)), np.full(pad, len(ids) - 1)])
    inputs = [(_with(plan, ids[take[j * size:(j + 1) * size]], gain[take[j * size:(j + 1) * size]],
                     stiffness[take[j * size:(j + 1) * size]]), devices[j]) for j in range(parts)]
    out = [_passes(plan, jax.tree_util.tree_map(np.asarray, summary)) for summary, _ in simulate_inputs(plan, inputs)]
    return np.concatenate(out)[:len(ids)]


def _passes_at(plan, ids, gain, stiffness, simulate_inputs):
    return _run(plan, ids, gain, stiffness, simulate_inputs)


def _pair(plan, ids, gain, stiffness, own_k, simulate_inputs):
    """(passes with friction x gain at its own k_S, passes at its own friction with k_S = stiffness): one batch."""
    p = _run(plan, np.concatenate([ids, ids]), np.concatenate([gain, np.ones(len(ids))]),
             np.concatenate([own_k, stiffness]), simulate_inputs)
    return p[:len(ids)], p[len(ids):]



def load_or_search(out, plan, ds, log=None, quiet=False):
    """DIR/margins.nc when it belongs to this spec (a resumed, finished campaign), else searched and written."""
    from pathlib import Path

    import xarray as xr

    from ..files import atomic_write
    from .layout import ENGINE, MARGINS

    path = Path(out) / MARGINS
    if path.exists():
        try:
            with xr.open_dataset(path, engine=ENGINE) as old:
                old = old.load()
            if old.attrs.get("spec_hash") == plan.hash and old.sizes.get("scenario") == ds.sizes["scenario"]:
                return old
        except Exception:  # noqa: BLE001 - an unreadable file is searched again
            pass
    found = margins_dataset(plan, ds, log, quiet)
    atomic_write(path, lambda tmp: found.to_netcdf(tmp, engine=ENGINE))
    return found


def margins_dataset(plan, ds, log=None, quiet=False):
    """The margins of the campaign's chosen scenarios searched, as a Dataset over all its scenarios (NaN where
    not searched)."""
    import xarray as xr

    from ..progress import progress_bar
    from .layout import MARGIN_METRICS

    ids = margin_scenarios(plan, ds)
    n = int(ds.sizes["scenario"])
    full = {k: np.full(n, np.nan) for k in MARGIN_METRICS}
    if len(ids):
        (log or (lambda m: None))(f"margins: bisection on {len(ids)} scenarios ({steps()} batches of "
                                  f"{2 * len(ids)} lanes)")
        with progress_bar(steps(), "margins", "batch", disable=quiet) as bar:
            found = search_margins(plan, ids, progress=bar.advance, passed=ds["passed"].values[ids])
        for k, v in found.items():
            full[k][ids] = v
    return xr.Dataset({k: ("scenario", v, {"units": MARGIN_METRICS[k][0], "meaning": MARGIN_METRICS[k][1]})
                       for k, v in full.items()},
                      coords={"scenario": ds["scenario"].values}, attrs={"spec_hash": plan.hash})
