"""Accuracy metrics of a tracking error over an exposure (physics.md §2, seed Table 2).

Requirement: relative angular positioning accuracy during one 120 s exposure,
<= 2 arcsec rms and <= 6 arcsec peak-to-valley.
"""

from __future__ import annotations

import numpy as np

from . import ARCSEC

REQUIREMENT_RMS_ARCSEC = 2.0  # seed Table 2
REQUIREMENT_PTV_ARCSEC = 6.0  # seed Table 2
EXPOSURE_S = 120.0  # seed Table 2


def window_stats(t, error_rad, start=-np.inf, stop=np.inf) -> dict:
    """rms, peak-to-valley and max |e| of an error (rad) over start <= t < stop, in arcsec."""
    t = np.asarray(t)
    e = np.asarray(error_rad)[(t >= start) & (t < stop)] / ARCSEC
    if e.size == 0:
        raise ValueError(f"no samples in [{start}, {stop}) s")
    return {"rms": float(np.sqrt(np.mean(e**2))), "ptv": float(e.max() - e.min()), "max_abs": float(np.abs(e).max()),
            "mean": float(e.mean())}


def meets_requirement(stats: dict) -> bool:
    return bool(meets(stats["rms"], stats["ptv"]))


def meets(rms, ptv):
    """rms <= 2 and PtV <= 6 arcsec (seed Table 2), elementwise (NaN: not met)."""
    return (np.asarray(rms) <= REQUIREMENT_RMS_ARCSEC) & (np.asarray(ptv) <= REQUIREMENT_PTV_ARCSEC)


def requirement_ratio(rms, ptv):
    """max(rms / 2 arcsec, PtV / 6 arcsec), elementwise: <= 1 meets the requirement, 1 / it is the margin
    factor on the error."""
    return np.maximum(np.asarray(rms) / REQUIREMENT_RMS_ARCSEC, np.asarray(ptv) / REQUIREMENT_PTV_ARCSEC)
