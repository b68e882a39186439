"""The preset track of a design row, analytically: its start, its zenith distances, its slew.

Shared by the design (jaxsim.campaign.sampling: the strata's conditions) and the plan
(jaxsim.campaign.scenarios: the flags and the per-lane inputs).
"""

from __future__ import annotations

import functools
import math

import numpy as np

from .. import ARCSEC
from .spec import CampaignSpec

SLEW_SHAPE = 1.875  # peak / mean velocity of a minimum-jerk move (jaxsim.profiles: 10u^3 - 15u^4 + 6u^5)


def slew_durations(design: dict[str, np.ndarray]) -> np.ndarray:
    """s, the minimum-jerk slew of each scenario at its peak rate (0 without a slew)."""
    return SLEW_SHAPE * np.abs(design["slew_angle"]) / design["slew_rate"]


def commanded_track(spec: CampaignSpec, design: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """(dec, hour angle at the start of the simulation) of the preset track, rad."""
    from ..trajectory import OMEGA_EARTH

    dec = np.deg2rad(design["dec"]) + design["pointing_error"] * ARCSEC
    ha = design["ha"] * (math.pi / 12) + OMEGA_EARTH * (design["start_delay"] - spec.pre_roll)
    return dec, ha


def track_zenith_distances(spec: CampaignSpec, design: dict[str, np.ndarray], duration: float):
    """Smallest and largest zenith distance (deg) along each preset track over `duration` s, analytically.

    At fixed declination the altitude rises with cos(h): the track comes closest to the zenith at
    the hour angle of the interval nearest to transit (h = 0) and lowest at an end or at the lower
    culmination (h = pi)."""
    from ..trajectory import OMEGA_EARTH

    dec, h0 = commanded_track(spec, design)
    h0 = np.mod(h0 + math.pi, 2 * math.pi) - math.pi  # [-pi, pi)
    h1 = h0 + OMEGA_EARTH * duration  # < h0 + pi for tracks of <= 12 h

    def zd(h):
        return np.rad2deg(np.asarray(jitted("zenith_distance")(dec, h), np.float64))

    zmin = zd(np.clip(0.0, h0, h1))
    zmax = np.maximum(zd(h0), zd(h1))
    lower = (h0 <= math.pi) & (h1 >= math.pi)
    zmax = np.where(lower, np.maximum(zmax, zd(np.full_like(h0, math.pi))), zmax)
    return zmin, zmax


@functools.cache
def jitted(name: str):
    """jax.jit of a jaxsim.trajectory function, compiled once per shape: called eagerly on arrays of a
    design, each of its some hundred operations would compile on its own (~6 s per campaign start)."""
    import jax

    from .. import trajectory

    return jax.jit(getattr(trajectory, name))
