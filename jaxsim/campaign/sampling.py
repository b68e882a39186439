"""The campaign's design: one row of scenario variables per scenario, from the spec and its seed.

- sampling = "sobol": every varying variable is a column of one scrambled Sobol sequence
  (scipy.stats.qmc.Sobol, seeded with the campaign seed) of n points: a range maps
  u -> min + u (max - min), a value list picks values[floor(u len)].
- sampling = "grid": the grid axes ({min, max, points} or {values}) form a full factorial
  grid (the first variable of VARIABLES slowest); each grid point gets `draws` scenarios
  whose ranged variables ({min, max}) are drawn from one Sobol sequence over all n
  scenarios. Scenario s is grid point s // draws, draw s % draws.

- sampling = "stratified": a pool of `pool` candidates is drawn from the space as for
  "sobol" (the space is the *base distribution*: the sky and the conditions the derotator
  meets); candidates the zenith or altitude limit would flag are dropped (the observable
  sky), the rest are classified into the strata (`classify`: the first stratum whose
  condition holds; the last takes the rest), and each stratum takes its first n_s
  candidates in the pool's order. A stratum's weight is its share of the observable pool,
  so sum_s weight_s x (pass fraction in s) estimates the pass probability over the base
  distribution without bias, however densely each stratum is sampled. Scenarios are
  ordered stratum by stratum.

Scenario s is always row s, whatever the chunk size: the design is computed whole
(it is small) and a chunk takes its rows.
"""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
from scipy.stats import qmc

from .spec import DERIVED, CampaignError, CampaignSpec
from .tracks import commanded_track, jitted, track_zenith_distances


def _sobol(d: int, n: int, seed: int) -> np.ndarray:
    if d == 0:
        return np.zeros((n, 0))
    sobol = qmc.Sobol(d, scramble=True, seed=np.random.default_rng(seed))
    with warnings.catch_warnings():  # n need not be a power of 2: the first n points are used
        warnings.filterwarnings("ignore", message=".*balance properties.*")
        return sobol.random(n)


def _map(axis, u: np.ndarray) -> np.ndarray:
    if axis.kind == "values":
        vals = np.asarray(axis.values, float)
        return vals[np.minimum((u * len(vals)).astype(np.int64), len(vals) - 1)]
    return axis.min + u * (axis.max - axis.min)


def sample_design(spec: CampaignSpec) -> dict[str, np.ndarray]:
    """{variable: (n,) float64 values in the campaign file's units} for every variable of `spec.variables()`."""
    if spec.sampling == "stratified":
        return stratified_design(spec).design
    return _design(spec, spec.n)


def _design(spec: CampaignSpec, n: int) -> dict[str, np.ndarray]:
    design = {}
    axes = spec.axes()
    if spec.sampling in ("sobol", "stratified"):
        drawn = [a for a in axes if a.kind in ("range", "values")]
        grid = []
    else:
        grid = spec.grid_axes()
        drawn = [a for a in axes if a.kind == "range"]
    u = _sobol(len(drawn), n, spec.seed)
    for j, a in enumerate(drawn):
        design[a.name] = _map(a, u[:, j])
    if grid:
        values = [np.asarray(a.grid_values(), float) for a in grid]
        mesh = np.meshgrid(*values, indexing="ij")
        cell = np.arange(n) // spec.draws
        for a, m in zip(grid, mesh, strict=True):
            design[a.name] = m.reshape(-1)[cell]
    for a in axes:
        if a.kind == "fixed":
            design[a.name] = np.full(n, float(a.value))
    return {name: np.ascontiguousarray(design[name], dtype=np.float64) for name in spec.variables()}


# ------------------------------------------------------------------------------------- stratified

# Points along an exposure where the field rate is evaluated (10 s apart over 120 s). The rate changes on
# the scale of minutes except within a few deg of the zenith, which the near-zenith stratum takes first; and
# the estimate stays unbiased whatever the classifier's accuracy (the weights come from the same classifier).
RATE_SAMPLES = 13


def classify(spec: CampaignSpec, design: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The DERIVED quantities of each scenario of `design`, from the preset track over the exposure."""
    import jax.numpy as jnp

    from ..trajectory import OMEGA_EARTH

    field_rotation_rate = jitted("field_rotation_rate")

    shifted = {**design, "start_delay": design["start_delay"] + spec.pre_roll}  # the track from the exposure start
    zmin, zmax = track_zenith_distances(spec, shifted, spec.exposure)
    dec, h0 = commanded_track(spec, shifted)
    u = np.linspace(0.0, 1.0, RATE_SAMPLES)
    rate = np.empty((len(dec), RATE_SAMPLES))
    for i in range(0, len(dec), 32768):  # bounded memory
        h = h0[i:i + 32768, None] + OMEGA_EARTH * spec.exposure * u
        rate[i:i + 32768] = np.asarray(field_rotation_rate(jnp.asarray(dec[i:i + 32768, None]), jnp.asarray(h)))
    reverses = (rate.max(axis=1) > 0) & (rate.min(axis=1) < 0)
    return {"min_zenith_distance": zmin, "max_zenith_distance": zmax,
            "min_abs_field_rate": np.where(reverses, 0.0, np.abs(rate).min(axis=1)),
            "friction_change": np.maximum(np.abs(design["friction_drift"]), np.abs(design["friction_step"]))}


def stratum_of(spec: CampaignSpec, design: dict[str, np.ndarray], derived: dict[str, np.ndarray]) -> np.ndarray:
    """Per scenario, the index of the first stratum whose condition holds (the last: the rest)."""
    n = len(next(iter(design.values())))
    out = np.full(n, len(spec.strata) - 1, np.int32)
    free = np.ones(n, bool)
    for i, st in enumerate(spec.strata[:-1]):
        hit = np.zeros(n, bool)
        for alt in st.where:
            ok = np.ones(n, bool)
            for c in alt:
                x = derived[c.quantity] if c.quantity in DERIVED else design[c.quantity]
                ok &= (x >= c.lower) & (x < c.upper)
            hit |= ok
        hit &= free
        out[hit] = i
        free &= ~hit
    return out


@dataclasses.dataclass(frozen=True)
class Stratified:
    """A stratified design: rows stratum by stratum, with the strata's weights (shares of the observable
    pool) and what the pool was."""

    design: dict  # {variable: (n,)}
    stratum: np.ndarray  # (n,) int32
    weights: np.ndarray  # (n_strata,) shares of the observable pool (sum 1)
    pool_counts: np.ndarray  # (n_strata,) observable candidates of each stratum in the pool
    n_pool: int
    n_observable: int  # candidates inside the zenith and altitude limits

    def scenario_weight(self) -> np.ndarray:
        """Per scenario: its stratum's weight / the stratum's count (sum 1 over the design)."""
        counts = np.bincount(self.stratum, minlength=len(self.weights))
        return self.weights[self.stratum] / counts[self.stratum]


_STRATIFIED: dict[str, Stratified] = {}


def stratified_design(spec: CampaignSpec) -> Stratified:
    """The stratified design of `spec` (cached per spec)."""
    key = repr(spec.hash_dict())
    if key in _STRATIFIED:
        return _STRATIFIED[key]
    pool = _design(spec, spec.pool)
    derived = classify(spec, pool)
    observable = (derived["min_zenith_distance"] >= spec.zenith_limit) & \
        (derived["max_zenith_distance"] <= spec.max_zenith_distance)
    # the zenith test over the whole simulated track (the pre-roll too), as the plan's flags
    zmin_all, zmax_all = track_zenith_distances(spec, pool, spec.pre_roll + spec.exposure)
    observable &= (zmin_all >= spec.zenith_limit) & (zmax_all <= spec.max_zenith_distance)
    stratum = stratum_of(spec, pool, derived)
    counts = np.array([int((observable & (stratum == i)).sum()) for i in range(len(spec.strata))])
    rows = []
    for i, st in enumerate(spec.strata):
        members = np.nonzero(observable & (stratum == i))[0]
        if len(members) < st.n:
            raise CampaignError(f"{spec.source}: strata[{i}] ({st.name}): {len(members)} of the pool's {spec.pool} "
                                f"candidates fall in it, {st.n} asked; raise pool or lower the stratum's n")
        rows.append(members[:st.n])
    rows = np.concatenate(rows)
    n_obs = int(observable.sum())
    if n_obs == 0:
        raise CampaignError(f"{spec.source}: no candidate of the pool lies inside the zenith and altitude limits")
    out = Stratified({k: np.ascontiguousarray(v[rows]) for k, v in pool.items()}, stratum[rows].astype(np.int32),
                     counts / n_obs, counts, spec.pool, n_obs)
    _STRATIFIED[key] = out
    return out
