"""Linearised drive train and loop margins with python-control (physics.md §3, seed eq. 73).

The bearing friction is replaced by a linear element between inner and outer ring:
- "sliding": the viscous stand-in d_GC = Fv (seed Table 24's linear friction);
- "stick":   the bristles as a spring sigma0 with damping sigma1 (pre-sliding).

`linear_plant` gives the state space from the bearing-referred drive torque
(N tau_m) to [band-encoder angle, motor angle / N], in rad; `eigenfrequencies`
the rotational modes; `loop_margins` the discrete cascade's stability margins
(controller rate, ZOH, the motor torque lag included).
"""

from __future__ import annotations

import control
import numpy as np

from .mechanics import build_mechanics


def mechanics_numpy(model, params, friction: str):
    mech = build_mechanics(model.structure, params)
    M, D, K = (np.asarray(x, dtype=float) for x in (mech.M, mech.D, mech.K))
    b = np.asarray(mech.b, dtype=float)
    fr = params["friction"]
    if friction == "sliding":
        D = D + float(fr["viscous"]) * np.outer(b, b)
    elif friction == "stick":
        K = K + float(fr["bristle_stiffness"]) * np.outer(b, b)
        D = D + (float(fr["bristle_damping"]) + float(fr["viscous"])) * np.outer(b, b)
    else:
        raise ValueError(f"friction must be 'sliding' or 'stick', got {friction!r}")
    return mech, M, D, K, b


def eigenfrequencies(model, params, friction: str = "sliding") -> np.ndarray:
    """Damped rotational eigenfrequencies in Hz (oscillatory modes only), ascending."""
    _, M, D, K, _ = mechanics_numpy(model, params, friction)
    n = M.shape[0]
    Minv = np.linalg.inv(M)
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ K, -Minv @ D]])
    lam = np.linalg.eigvals(A)
    freqs = np.abs(lam.imag[lam.imag > 1e-6]) / (2 * np.pi)
    return np.sort(freqs)


def undamped_eigenfrequencies(model, params, friction: str = "sliding") -> np.ndarray:
    """sqrt(eig(M^-1 K)) / 2 pi in Hz, non-zero ones, ascending (ignores damping)."""
    _, M, _, K, _ = mechanics_numpy(model, params, friction)
    w2 = np.linalg.eigvals(np.linalg.solve(M, K)).real
    return np.sort(np.sqrt(w2[w2 > 1e-9])) / (2 * np.pi)


def linear_plant(model, params, friction: str = "sliding") -> control.StateSpace:
    """Continuous state space: input bearing-referred torque N*tau_m (N m, through the
    motor's first-order torque lag), outputs [band-encoder angle, motor angle / N] (rad)."""
    mech, M, D, K, b = mechanics_numpy(model, params, friction)
    n = M.shape[0]
    N = float(mech.ratio)
    B = np.asarray(mech.B, dtype=float) / N  # per N m of bearing-referred torque
    Minv = np.linalg.inv(M)
    tl = float(params["motor"]["torque_time_constant"])
    # states: q (n), q' (n), torque (1)
    A = np.zeros((2 * n + 1, 2 * n + 1))
    A[:n, n:2 * n] = np.eye(n)
    A[n:2 * n, :n] = -Minv @ K
    A[n:2 * n, n:2 * n] = -Minv @ D
    A[n:2 * n, 2 * n] = Minv @ B
    A[2 * n, 2 * n] = -1.0 / tl
    Bm = np.zeros((2 * n + 1, 1))
    Bm[2 * n, 0] = 1.0 / tl
    C = np.zeros((2, 2 * n + 1))
    C[0, :n] = b
    C[1, :n] = np.asarray(mech.motor, dtype=float) / N
    return control.ss(A, Bm, C, np.zeros((2, 1)))


def _margins_from_response(loop, T, n=20000):
    """(gain margin dB, phase margin deg, gain-crossover Hz) from a dense frequency response.

    Every crossing is examined and the smallest margin kept (lightly damped modes can
    cross several times); state-space evaluation avoids the precision loss of
    transfer-function polynomials of high order."""
    f = np.logspace(-3, np.log10(0.4999 / T), n)
    H = np.asarray(loop(np.exp(2j * np.pi * f * T))).reshape(-1)
    mag, ph = np.abs(H), np.angle(H)
    gm = np.inf
    for k in np.nonzero(np.diff(np.sign(ph)) != 0)[0]:  # phase crossings of +-180 deg (not of 0)
        if abs(abs(ph[k]) - np.pi) < 0.5 and mag[k] > 0:
            g = -20 * np.log10(mag[k])
            if abs(g) < abs(gm):
                gm = g
    pm, wcp = np.inf, float("nan")
    for k in np.nonzero(np.diff(np.sign(mag - 1)) != 0)[0]:  # gain crossings
        p = abs(np.degrees(np.angle(-H[k])))  # distance of the phase from -180 deg
        if p < abs(pm):
            pm, wcp = p, f[k]
    return float(gm), float(pm), float(wcp)


def loop_margins(model, params, friction: str = "sliding") -> dict:
    """Margins of the discrete cascade as simulated (ZOH, no extra computation delay):
    the velocity loop opened at the torque command with the position loop open, and the
    position loop opened with the velocity loop closed.

    Returns {"velocity": (gain margin dB, phase margin deg, crossover Hz), "position": (...)}."""
    T = model.dt
    c = {k: float(v) for k, v in params["controller"].items()}
    plant = control.c2d(linear_plant(model, params, friction), T, method="zoh")
    z = control.tf([1.0, 0.0], [1.0], T)
    ss = control.ss
    derivative = ss((1 - 1 / z) / T)  # motor-encoder backward difference
    pi_v = ss(c["velocity_gain"] + c["velocity_integral_gain"] * T / (1 - 1 / z))
    to_encoder, to_motor = plant[0, 0], plant[1, 0]
    open_velocity = pi_v * to_motor * derivative
    closed_velocity = control.feedback(pi_v, to_motor * derivative)  # w_cmd -> torque
    if c["position_integral_gain"]:
        kp = ss(c["position_gain"] + c["position_integral_gain"] * T / (1 - 1 / z))
    else:
        kp = c["position_gain"]
    open_position = kp * closed_velocity * to_encoder
    return {"velocity": _margins_from_response(open_velocity, T),
            "position": _margins_from_response(open_position, T)}
