"""The campaign's design: one row of scenario variables per scenario, from the spec and its seed.

- sampling = "sobol": every varying variable is a column of one scrambled Sobol sequence
  (scipy.stats.qmc.Sobol, seeded with the campaign seed) of n points: a range maps
  u -> min + u (max - min), a value list picks values[floor(u len)].
- sampling = "grid": the grid axes ({min, max, points} or {values}) form a full factorial
  grid (the first variable of VARIABLES slowest); each grid point gets `draws` scenarios
  whose ranged variables ({min, max}) are drawn from one Sobol sequence over all n
  scenarios. Scenario s is grid point s // draws, draw s % draws.

Scenario s is always row s, whatever the chunk size: the design is computed whole
(it is small) and a chunk takes its rows.
"""

from __future__ import annotations

import warnings

import numpy as np
from scipy.stats import qmc

from .spec import CampaignSpec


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
    n = spec.n
    design = {}
    axes = spec.axes()
    if spec.sampling == "sobol":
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
