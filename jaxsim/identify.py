"""Identification of friction parameters from steady-state data (seed 6.3.1, eq. 79).

`fit_stribeck` is the seed's procedure: the mean friction torque of constant-
velocity runs in both directions, fitted by nonlinear least squares to
    T_ss(v) = sgn(v) [Fc + (Fs - Fc) exp(-|v/vs|^delta_s)] + Fv v
with scipy's trust-region least squares; standard errors from the Jacobian.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy.optimize import least_squares

STRIBECK_KEYS = ("coulomb", "stiction", "viscous", "stribeck_velocity", "stribeck_exponent")


def stribeck_curve(v, coulomb, stiction, viscous, stribeck_velocity, stribeck_exponent):
    """Eq. 79 in numpy, N m."""
    v = np.asarray(v, dtype=float)
    g = coulomb + (stiction - coulomb) * np.exp(-np.abs(v / stribeck_velocity) ** stribeck_exponent)
    return np.sign(v) * g + viscous * v


@dataclasses.dataclass
class StribeckFit:
    params: dict[str, float]
    std: dict[str, float]
    rms_residual: float  # N m

    def relative_errors(self, reference: dict[str, float]) -> dict[str, float]:
        return {k: self.params[k] / reference[k] - 1.0 for k in STRIBECK_KEYS if k in reference}


def _initial_guess(v, y) -> dict[str, float]:
    """Start values from the data's shape: the fast third gives Fv and Fc (a line in |v|),
    the slowest point Fs, and the 1/e decay of the excess over the line vs."""
    speed, level = np.abs(v), np.abs(y)
    order = np.argsort(speed)
    speed, level = speed[order], level[order]
    fast = speed >= np.quantile(speed, 2 / 3)
    slope, intercept = np.polyfit(speed[fast], level[fast], 1)
    coulomb = max(float(intercept), 1e-9)
    excess = level - (coulomb + slope * speed)
    stiction = coulomb + max(float(excess[0]), 1e-9)
    below = np.nonzero(excess < excess[0] / np.e)[0]
    vs = float(speed[below[0]]) if below.size else float(np.median(speed))
    return {"coulomb": coulomb, "stiction": stiction, "viscous": float(slope), "stribeck_velocity": vs,
            "stribeck_exponent": 1.0}


def fit_stribeck(velocity, torque, initial: dict[str, float] | None = None,
                 fix_exponent: float | None = None) -> StribeckFit:
    """Least-squares fit of eq. 79 to (velocity, mean torque) pairs, both directions."""
    v = np.asarray(velocity, dtype=float)
    y = np.asarray(torque, dtype=float)
    if v.shape != y.shape or v.size < 5:
        raise ValueError("need at least 5 (velocity, torque) pairs of equal length")
    guess = _initial_guess(v, y)
    guess.update(initial or {})
    keys = [k for k in STRIBECK_KEYS if not (k == "stribeck_exponent" and fix_exponent is not None)]
    scale = np.array([max(abs(guess[k]), 1e-6) for k in keys])

    def model(x):
        p = dict(zip(keys, x * scale, strict=True))
        if fix_exponent is not None:
            p["stribeck_exponent"] = fix_exponent
        return stribeck_curve(v, **p)

    lower = np.array([0.0, 0.0, -np.inf, 1e-9, 0.1][: len(keys)]) / scale
    upper = np.array([np.inf, np.inf, np.inf, np.inf, 10.0][: len(keys)]) / scale
    x0 = np.array([guess[k] for k in keys]) / scale
    sol = least_squares(lambda x: model(x) - y, x0, bounds=(lower, upper), x_scale="jac", xtol=1e-14, ftol=1e-14)
    dof = max(v.size - len(keys), 1)
    s2 = float(np.sum(sol.fun**2)) / dof
    try:
        cov = np.linalg.inv(sol.jac.T @ sol.jac) * s2
        std = np.sqrt(np.clip(np.diag(cov), 0, None)) * scale
    except np.linalg.LinAlgError:
        std = np.full(len(keys), np.nan)
    params = dict(zip(keys, sol.x * scale, strict=True))
    stds = dict(zip(keys, std, strict=True))
    if fix_exponent is not None:
        params["stribeck_exponent"] = fix_exponent
        stds["stribeck_exponent"] = 0.0
    return StribeckFit({k: float(params[k]) for k in STRIBECK_KEYS}, {k: float(stds[k]) for k in STRIBECK_KEYS},
                       float(np.sqrt(np.mean(sol.fun**2))))
