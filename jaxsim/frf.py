"""Open-loop frequency response of the plant: stepped sine, lock-in, eq. 80 fit (seed 6.3.2).

The plant alone (`plant_substep` in a `lax.scan`, no controller) is driven by a motor torque

    tau_m(t) = tau_bias + (A / N) sin(2 pi f t)

on top of a constant rotation omega0 (the reference the error state is carried against):
tau_bias is the steady torque that keeps the bearing sliding at omega0 (friction T_ss(omega0)
plus the drive's viscous loss), and the plant starts in that steady state (static twist of
the drive and support, bristles at z = g(omega0)/sigma0). With omega0 = 0 and tau_bias = 0
the bearing stays in pre-sliding (bristle spring) if A is small.

One run per frequency, all frequencies at once with `jax.vmap`. After `settle` seconds the
band-encoder velocity (inner vs outer ring) is demodulated over `window` seconds, an integer
number of periods (f window an integer), which rejects the DC and the harmonics the friction
nonlinearity makes. Angle per torque is velocity per torque / (j omega): the velocity has no
drift, while the angle would carry any mean-velocity shift as a ramp. The torque command is
sampled at mid-substep (second order in h; a held start-of-step sample would add a phase lag
of pi f h, 4.5 deg at 100 Hz and h = 0.25 ms).

Input: bearing-referred drive torque N tau_m (N m); output: band-encoder angle (rad): the
same channel as `jaxsim.linear.linear_plant`'s first output, and the seed's theta_GC / T.
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from .friction import stribeck_level
from .params import as_params
from .plant import PlantState, Reference, make_integrator, plant_substep


def steady_drive_torque(model, params: dict, omega0: float) -> float:
    """Bearing-referred torque N tau_m that holds a steady rotation omega0, N m:
    T_ss(omega0) + r^T D r omega0 (the drive's viscous losses along the rigid motion)."""
    from .friction import steady_state_friction
    from .mechanics import build_mechanics

    mech = build_mechanics(model.structure, params)
    return float(steady_state_friction(params["friction"], jnp.asarray(omega0)) + mech.r @ mech.D @ mech.r * omega0)


def steady_state(model, params: dict, omega0: float) -> tuple[PlantState, float]:
    """The plant's steady state at constant rotation omega0 and the motor torque that holds it.

    Static error-state deflection from K dq = B tau - D r omega0 - b T_ss (consistent: the
    torque balances along the rigid motion r), bristles at their steady deflection."""
    from .friction import steady_state_friction
    from .mechanics import build_mechanics

    mech = build_mechanics(model.structure, params)
    M, D, K = (np.asarray(x, float) for x in (mech.M, mech.D, mech.K))
    B, b, r = (np.asarray(x, float) for x in (mech.B, mech.b, mech.r))
    T = steady_drive_torque(model, params, omega0)
    tau_m = T / float(mech.ratio)
    t_ss = float(steady_state_friction(params["friction"], jnp.asarray(omega0)))
    rhs = B * tau_m - D @ r * omega0 - b * t_ss
    dq = np.linalg.lstsq(K, rhs, rcond=None)[0]
    dq = dq - r * (r @ M @ dq) / (r @ M @ r)  # no rigid offset
    fr = params["friction"]
    z = float(np.sign(omega0) * stribeck_level(fr, jnp.asarray(omega0)) / fr["bristle_stiffness"])
    dtype = as_params(params).dtype
    state = PlantState(dq=jnp.asarray(dq, dtype), dp=jnp.zeros(len(dq), dtype), z=jnp.asarray(z, dtype),
                       tau=jnp.asarray(tau_m, dtype))
    return state, tau_m


@partial(jax.jit, static_argnames=("model", "n_settle", "n_window"))
def _lock_in(model, params, state0, tau_bias, amplitude, omega0, freqs, n_settle: int, n_window: int):
    integ = make_integrator(model, params)
    h = integ.h
    dtype = h.dtype
    mech = integ.mech

    def one(f):
        w = 2 * jnp.pi * f

        def step(carry, k):
            s, acc = carry
            t0 = k.astype(dtype) * h
            r0 = Reference(omega0 * t0, omega0 + 0.0 * t0, 0.0 * t0)
            r1 = Reference(omega0 * (t0 + h), omega0 + 0.0 * t0, 0.0 * t0)
            tau = tau_bias + amplitude / mech.ratio * jnp.sin(w * (t0 + 0.5 * h))
            s, _ = plant_substep(model, params, integ, s, tau, t0, r0, r1)
            v = mech.b @ s.dp  # band-encoder velocity minus omega0
            t1 = t0 + h
            use = k >= n_settle
            acc = acc + jnp.where(use, v * jnp.exp(-1j * w * t1), 0.0)
            return (s, acc), None

        (s, acc), _ = jax.lax.scan(step, (state0, jnp.zeros((), jnp.complex128)), jnp.arange(n_settle + n_window))
        V = 2.0 * acc / n_window
        U = -1j * amplitude  # amplitude sin(w t) = Re(U e^{j w t})
        return V / U / (1j * w), jnp.all(jnp.isfinite(s.dq))

    return jax.vmap(one)(freqs)


def stepped_sine(model, params: dict, freqs, amplitude: float, omega0: float = 0.0, settle: float = 2.0,
                 window: float = 10.0):
    """Simulated FRF band-encoder angle / bearing-referred torque, rad/(N m), one run per frequency.

    `freqs` (Hz) must be multiples of 1/window; `amplitude` is the bearing-referred torque
    amplitude (N m). Returns (H complex array, all runs finite)."""
    freqs = np.asarray(freqs, float)
    cycles = freqs * window
    if np.any(np.abs(cycles - np.round(cycles)) > 1e-6):
        raise ValueError("every frequency must fit an integer number of periods into the window")
    h = model.dt / model.substeps
    n_settle = int(round(settle / h))
    n_window = int(round(window / h))
    state0, tau_bias = steady_state(model, params, omega0)
    H, finite = _lock_in(model, params, state0, jnp.asarray(tau_bias), jnp.asarray(amplitude, float),
                         jnp.asarray(omega0, float), jnp.asarray(freqs), n_settle, n_window)
    return np.asarray(H), bool(np.all(np.asarray(finite)))


def rigid_body_frf(freqs, inertia, damping):
    """Seed eq. 80: H(s) = 1 / (J s^2 + d s) at s = j 2 pi f."""
    s = 2j * np.pi * np.asarray(freqs, float)
    return 1.0 / (inertia * s**2 + damping * s)


def fit_rigid_body(freqs, H, f_max: float):
    """Least-squares fit of eq. 80 to the FRF below f_max: minimises the complex log error
    |log(H_fit / H)|^2 (magnitude in nepers and phase in rad, equal weight per point).

    Returns (J, d, rms residual in dB of magnitude, rms residual of phase in deg)."""
    from scipy.optimize import least_squares

    freqs = np.asarray(freqs, float)
    sel = freqs <= f_max
    f, h = freqs[sel], np.asarray(H)[sel]
    # initial guess: d from the lowest frequency (1/(d s) regime), J from the highest (1/(J s^2))
    w = 2 * np.pi * f
    x0 = np.log([1.0 / (np.abs(h[-1]) * w[-1] ** 2), 1.0 / (np.abs(h[0]) * w[0])])

    def residual(x):
        e = np.log(rigid_body_frf(f, *np.exp(x)) / h)
        return np.concatenate([e.real, e.imag])

    sol = least_squares(residual, x0, method="lm")
    J, d = np.exp(sol.x)
    e = np.log(rigid_body_frf(f, J, d) / h)
    return float(J), float(d), float(np.sqrt(np.mean((20 / np.log(10) * e.real) ** 2))), \
        float(np.sqrt(np.mean(np.rad2deg(e.imag) ** 2)))


def linear_frf(model, params: dict, freqs, friction: str = "sliding", viscous: float | None = None):
    """FRF of `jaxsim.linear.linear_plant` (python-control), band-encoder angle / N tau_m.

    `viscous` replaces the configuration's Fv in the linear friction element (e.g. the local
    slope dT_ss/dv of the Stribeck curve at the operating point)."""
    import control

    from .linear import linear_plant

    if viscous is not None:
        params = {**params, "friction": {**params["friction"], "viscous": jnp.asarray(viscous)}}
    sys = linear_plant(model, params, friction)[0, 0]
    w = 2 * np.pi * np.asarray(freqs, float)
    resp = control.frequency_response(sys, w)
    return np.asarray(resp.complex).reshape(-1)


def stribeck_slope(params: dict, omega0: float) -> float:
    """dT_ss/dv at omega0 (N m s/rad): the friction's damping in the sliding linearisation."""
    from .friction import steady_state_friction

    return float(jax.grad(lambda v: steady_state_friction(params["friction"], v))(jnp.asarray(float(omega0))))
