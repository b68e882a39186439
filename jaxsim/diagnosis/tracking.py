"""The tracking channel: closed-loop replay of a run's reference through `jaxsim.simulate`.

The measured `theta_ref` becomes a reference profile (a cubic Hermite table, so the
controller's feed-forward gets a continuous velocity and acceleration by autodiff as
for the analytic profiles), the closed loop runs from rest on the reference without
sensor noise, and its tracking error theta_ref - band-encoder reading is compared
with the measured theta_ref - theta. Unit: rad (m on a linear axis).

The table profile is registered in `jaxsim.profiles.PROFILES` under the name
`measured-reference` when this module is imported (`derot simulate` does not offer
it: it needs a run's samples).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from jaxsim.profiles import PROFILES
from jaxsim.simulate import initial_carry, run_ticks

PROFILE = "measured-reference"
CHUNK_TICKS = 5000  # controller ticks per jitted call (one compilation for any run length)


def _table(p, t):
    """Cubic Hermite interpolation of theta at slopes, uniform knots p['dt'] apart from t = 0."""
    theta, slope, dt = p["theta"], p["slope"], p["dt"]
    n = theta.shape[-1]
    x = t / dt
    i = jnp.clip(jnp.floor(x), 0, n - 2)
    s = x - i
    i = i.astype(jnp.int32)
    y0, y1 = theta[i], theta[i + 1]
    m0, m1 = slope[i] * dt, slope[i + 1] * dt
    s2, s3 = s * s, s * s * s
    return (2 * s3 - 3 * s2 + 1) * y0 + (s3 - 2 * s2 + s) * m0 + (-2 * s3 + 3 * s2) * y1 + (s3 - s2) * m1


PROFILES.setdefault(PROFILE, (_table, {}))


def _padded(x: np.ndarray, n: int) -> np.ndarray:
    return np.concatenate([x, np.full(n - len(x), x[-1])])


def reference_profile(t: np.ndarray, theta_ref: np.ndarray) -> dict:
    """Profile parameters of the table (length padded to a power of two: few compilations)."""
    dt = float(np.median(np.diff(t)))
    slope = np.gradient(theta_ref, dt)
    n = 1 << int(np.ceil(np.log2(len(theta_ref) + 2)))
    slope_p = np.concatenate([slope, np.zeros(n - len(slope))])
    return {"theta": jnp.asarray(_padded(theta_ref, n)), "slope": jnp.asarray(slope_p), "dt": jnp.asarray(dt)}


def replay_tracking(model, params: dict, t: np.ndarray, theta_ref: np.ndarray) -> np.ndarray:
    """Predicted tracking error theta_ref - reading at the samples t (uniform), rad."""
    t0 = t - t[0]
    profile_p = reference_profile(t0, theta_ref)
    n_ticks = int(np.ceil(t0[-1] / model.dt)) + 1
    carry = initial_carry(model, params, PROFILE, profile_p)
    key = jax.random.PRNGKey(0)
    errors = []
    done = 0
    while done < n_ticks:
        carry, trace = run_ticks(model, params, PROFILE, profile_p, key, carry, done, CHUNK_TICKS, True)
        errors.append(np.asarray(trace.encoder_error))
        done += CHUNK_TICKS
    e = np.concatenate(errors)[:n_ticks]
    return np.interp(t0, np.arange(n_ticks) * model.dt, e)
