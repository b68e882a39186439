"""Plain numpy reference of the closed-loop tick: a second implementation of jaxsim's step.

The same equations as jaxsim.plant / jaxsim.controller / jaxsim.simulate, written
out again without JAX: band and motor encoder (quantised, error state), the
cascaded controller (with the optional LuGre compensator), then `substeps` plant
substeps (torque lag, exact bristle update with the predictor-corrector bristle
rate, trapezoidal drive train with the Sherman-Morrison friction correction). Two forms:

- `run_vectorised`: numpy arrays with a leading batch axis (B, ...), any float dtype;
- `run_loop`:       one scenario at a time in plain Python floats and `math`
                    (the "scalar loop" a C-like implementation would be).

Both return the running statistics of `jaxsim.simulate.Summary` as a dict, so
they can be compared with `simulate(..., record=False)` (tests/test_numpy_reference.py
checks they agree to ~1e-9), and `run_vectorised(record=True)` also returns the
per-tick signals. `derot bench` times them against the JAX simulation.

Scope: the base model (no effects; `model.effects` must be empty), profiles with a
closed-form derivative (constant, sine-velocity, reversal, chirp), parameters
shared by the batch (profile parameters may vary per scenario). The drive-train
matrices come from `jaxsim.mechanics.build_mechanics` (set-up, not the step); the vectorised
form takes the bristle weights phi, psi and expm1(-x) from `jaxsim.friction.phi_psi_em1`
with numpy as its array module (one formula with its series thresholds, not two copies; the
scalar loop writes them out in `math`).
Noise: pass the standard normals (`noise`, shape (n_ticks, B, 2)) to reproduce a
JAX run exactly, or a numpy `rng` to draw them (the benchmark).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .friction import phi_psi_em1  # the bristle weights: the same operations as the JAX step, in numpy
from .mechanics import build_mechanics

SUPPORTED_PROFILES = ("constant", "sine-velocity", "reversal", "chirp")


# ---------------------------------------------------------------------------------------------
# Set-up: the per-run constants (everything the step needs, as numpy scalars / small arrays)

@dataclass
class Constants:
    n: int
    substeps: int
    noise: bool
    lugre_compensation: bool
    T: float  # controller period
    h: float  # substep
    M: np.ndarray
    B: np.ndarray
    b: np.ndarray
    K: np.ndarray
    gear: np.ndarray
    motor: np.ndarray
    ratio: float
    A0inv: np.ndarray
    A1: np.ndarray
    A0inv_b: np.ndarray
    s: float
    Dr: np.ndarray
    Mr: np.ndarray
    friction: dict
    compensator: dict
    controller: dict
    sensors: dict
    torque_time_constant: float
    torque_max: float
    dtype: type


def _scalar(x, dtype, name):
    a = np.asarray(x, dtype=dtype)
    if a.ndim:
        raise ValueError(f"numpy reference: parameter {name} must be shared by the batch (got shape {a.shape})")
    return a[()]


def prepare(model, params: dict, dtype=np.float64) -> Constants:
    """Constants of the step for `model`, `params` (a jaxsim parameter tree), in `dtype`."""
    if model.effects:
        raise NotImplementedError(f"numpy reference: effects are not implemented ({', '.join(model.effects)})")
    dtype = np.dtype(dtype).type
    mech = build_mechanics(model.structure, params)
    arr = {k: np.asarray(getattr(mech, k), dtype=np.float64) for k in ("M", "D", "K", "B", "b", "r", "motor", "gear")}
    ratio = float(mech.ratio)
    # Same construction as jaxsim.plant.make_integrator, here in float64 then cast.
    h64 = model.dt / model.substeps
    A0 = arr["M"] + 0.5 * h64 * arr["D"] + 0.25 * h64 * h64 * arr["K"]
    A0inv = np.linalg.inv(A0)
    A0inv_b = A0inv @ arr["b"]
    A1 = arr["M"] - 0.5 * h64 * arr["D"] - 0.25 * h64 * h64 * arr["K"]

    def cast(x):
        return np.asarray(x, dtype=dtype)

    def section(name, values=None):
        return {k: _scalar(v, dtype, f"{name}.{k}") for k, v in (values or params[name]).items()}

    derived = params["derived"]
    controller = {**section("controller"),
                  "feedforward_inertia": _scalar(derived.feedforward_inertia, dtype, "derived.feedforward_inertia")}

    return Constants(
        n=model.structure.n_dof, substeps=model.substeps, noise=model.noise,
        lugre_compensation=model.compensation == "lugre",
        T=dtype(model.dt), h=dtype(h64),
        M=cast(arr["M"]), B=cast(arr["B"]), b=cast(arr["b"]), K=cast(arr["K"]), gear=cast(arr["gear"]),
        motor=cast(arr["motor"]), ratio=dtype(ratio), A0inv=cast(A0inv), A1=cast(A1), A0inv_b=cast(A0inv_b),
        s=dtype(arr["b"] @ A0inv_b), Dr=cast(arr["D"] @ arr["r"]), Mr=cast(arr["M"] @ arr["r"]),
        friction=section("friction"), compensator=section("derived.compensator", derived.compensator), controller=controller,
        sensors=section("sensors"),
        torque_time_constant=_scalar(params["motor"]["torque_time_constant"], dtype, "motor.torque_time_constant"),
        torque_max=_scalar(params["motor"]["torque_max"], dtype, "motor.torque_max"),
        dtype=dtype,
    )


# ---------------------------------------------------------------------------------------------
# Reference trajectories in closed form (jaxsim.profiles differentiates theta by autodiff)

def reference(profile: str, p: dict, t, xp=np):
    """(theta, omega, alpha) of `profile` at t; `xp` is numpy (arrays) or math (floats)."""
    sin, cos, pi = xp.sin, xp.cos, math.pi
    if profile == "sine-velocity":
        v, period = p["velocity"], p["period"]
        w = 2 * pi / period
        swt, cwt = sin(w * t), cos(w * t)
        return 0.5 * v * (t - swt / w), 0.5 * v * (1.0 - cwt), 0.5 * v * w * swt
    if profile == "reversal":
        a, w, ph = p["amplitude"], 2 * pi / p["period"], p["phase"]
        return a * (sin(w * t + ph) - sin(ph)), a * w * cos(w * t + ph), -a * w * w * sin(w * t + ph)
    if profile == "chirp":
        a, f0, f1, d = p["amplitude"], p["f0"], p["f1"], p["duration"]
        phase = f0 * t + (f1 - f0) * t * t / (2 * d)
        dphase = f0 + (f1 - f0) * t / d
        s, c = sin(2 * pi * phase), cos(2 * pi * phase)
        return (a * s, a * c * 2 * pi * dphase,
                -a * s * (2 * pi * dphase) ** 2 + a * c * 2 * pi * (f1 - f0) / d)
    if profile == "constant":
        v, tr = p["velocity"], p["ramp"]
        k = pi / tr
        if xp is math:
            if t < tr:
                return (v * (0.5 * t - tr / (2 * pi) * sin(k * min(t, tr))),
                        v * 0.5 * (1.0 - cos(k * t)), v * 0.5 * k * sin(k * t))
            return v * (t - 0.5 * tr), v, 0.0 * v
        ramp = t < tr
        return (np.where(ramp, v * (0.5 * t - tr / (2 * pi) * sin(k * np.minimum(t, tr))), v * (t - 0.5 * tr)),
                np.where(ramp, v * 0.5 * (1.0 - cos(k * t)), v),
                np.where(ramp, v * 0.5 * k * sin(k * t), 0.0 * v))
    raise NotImplementedError(f"numpy reference: profile '{profile}' (supported: {', '.join(SUPPORTED_PROFILES)})")


# ---------------------------------------------------------------------------------------------
# Vectorised numpy step (batch axis first)

def _phi(x):
    small = x < 1e-6
    xs = np.where(small, 1.0, x)
    return np.where(small, 1.0 - 0.5 * x + x * x / 6.0, -np.expm1(-xs) / xs)


def _bristle(lv: dict, z, v, h, g=None):
    """(E, phi, T0, Deff, g) of jaxsim.friction.BristleStep, vectorised; `g` given: the Stribeck
    level held (BristleStep.at_velocity, the predictor after a period's first substep)."""
    sigma0 = lv["bristle_stiffness"]
    sigma1 = lv["bristle_damping"] * np.exp(-np.square(v * (1.0 / lv["microdamping_velocity"])))
    if g is None:
        ax = np.abs(v * (1.0 / lv["stribeck_velocity"]))
        positive = ax > 0
        shape = np.where(positive, np.where(positive, ax, 1.0) ** lv["stribeck_exponent"], 0.0)
        g = lv["coulomb"] + (lv["stiction"] - lv["coulomb"]) * np.exp(-shape)
    a = np.where(g > 0, sigma0 * np.abs(v) / np.where(g > 0, g, 1.0), np.inf)
    x = a * h
    phi, psi, em1 = phi_psi_em1(x, np)
    E = 1.0 + em1
    T0 = sigma0 * phi * z + sigma1 * em1 * z * (1.0 / h)
    Deff = sigma0 * h * psi + sigma1 * phi + lv["viscous"]
    return E, phi, T0, Deff, g


def _solve(c: Constants, A0invT, base, b_dp, om_mean, T0, Deff):
    """Trapezoidal step, friction velocity term implicit: (A0 + beta b b^T) dp' = rhs (Sherman-Morrison)."""
    beta = 0.5 * c.h * Deff
    rhs = base - c.h * c.b * (T0 + Deff * om_mean)[:, None] - (beta * b_dp)[:, None] * c.b
    y = rhs @ A0invT
    dp_next = y - c.A0inv_b * (beta * (y @ c.b) / (1.0 + beta * c.s))[:, None]
    return dp_next, om_mean + 0.5 * (b_dp + dp_next @ c.b)


def _quantise(offset, value, step):
    safe = np.where(step > 0, step, 1.0)
    q = np.round((offset + value) / safe) * safe - offset
    return np.where(step > 0, q, value)


def _broadcast_profile(profile_p: dict, batch: int, dtype) -> dict:
    out = {}
    for k, v in profile_p.items():
        a = np.asarray(v, dtype=dtype)
        out[k] = np.broadcast_to(a, (batch,)) if a.ndim == 0 else a
        if out[k].shape != (batch,):
            raise ValueError(f"profile parameter {k}: shape {a.shape}, expected () or ({batch},)")
    return out


def run_vectorised(model, params: dict, profile: str, profile_p: dict, n_ticks: int, batch: int | None = None,
                   noise=None, rng=None, dtype=np.float64, record: bool = False, consts: Constants | None = None):
    """Run `n_ticks` closed-loop ticks of B scenarios at once; Summary fields as a dict of (B,) arrays.

    `noise`: (n_ticks, B, 2) standard normals (used when the model has noise), or
    `rng` (numpy Generator) to draw them tick by tick. With `record`, the dict also
    holds per-tick (n_ticks, B) arrays encoder_error, bearing_error, tau_command,
    friction."""
    c = consts if consts is not None else prepare(model, params, dtype)
    dt = c.dtype
    if batch is None:
        sizes = [np.size(v) for v in profile_p.values() if np.ndim(v)]
        batch = sizes[0] if sizes else 1
    pp = _broadcast_profile(profile_p, batch, dt)
    if c.noise and noise is None and rng is None:
        raise ValueError("the model has sensor noise: pass `noise` or `rng`")
    fr, cp, ct, se = c.friction, c.compensator, c.controller, c.sensors
    n, S, T, h = c.n, c.substeps, c.T, c.h
    A1T, KT, A0invT = c.A1.T, c.K.T, c.A0inv.T
    zero = np.zeros(batch, dt)
    dq = np.zeros((batch, n), dt)
    dp = np.zeros((batch, n), dt)
    z = zero.copy()
    tau = zero.copy()
    theta, omega, alpha = (np.asarray(r, dt) * np.ones(batch, dt) for r in reference(profile, pp, dt(0.0)))
    iv, ip, mo, om_prev, zhat = zero.copy(), zero.copy(), zero.copy(), omega.copy(), zero.copy()
    acc = dict(n=0, sum_error=zero.copy(), sum_error2=zero.copy(), max_error=np.full(batch, -np.inf, dt),
               min_error=np.full(batch, np.inf, dt), max_abs_instrument_error=zero.copy(),
               max_abs_torque=zero.copy(), finite=np.ones(batch, bool))
    rec = {k: np.empty((n_ticks, batch), dt) for k in ("encoder_error", "bearing_error", "tau_command", "friction")} \
        if record else None
    res = se["encoder_resolution"]
    counts = se["motor_encoder_counts"]
    step_m = dt(2 * np.pi / counts) if counts > 0 else dt(0.0)
    x_tau = h / c.torque_time_constant
    phi_tau, exp_tau = _phi(x_tau), np.exp(-x_tau)
    limit = c.torque_max * c.ratio
    ff_alpha = ct["torque_feedforward"] * ct["feedforward_inertia"]
    with np.errstate(all="ignore"):
        for k in range(n_ticks):
            # --- sensors (jaxsim.plant.measure)
            reading = dq @ c.b
            if c.noise:
                # Only the encoder noise reaches the loop (the torque reading is not used).
                nz = noise[k][:, 0] if noise is not None else rng.standard_normal(batch, dtype=dt)
                reading = reading + se["encoder_noise"] * nz
            reading = _quantise(np.mod(theta, res if res > 0 else 1.0), reading, res)
            motor_abs = c.ratio * theta
            motor_off = _quantise(np.mod(motor_abs, step_m if step_m > 0 else 1.0), dq @ c.motor, step_m)
            e = -reading
            # --- controller (jaxsim.controller.controller_step)
            om_meas = 0.5 * (omega + om_prev) + (motor_off - mo) / (c.ratio * T)
            om_cmd = ct["velocity_feedforward"] * omega + ct["position_gain"] * e + ct["position_integral_gain"] * ip
            ev = om_cmd - om_meas
            torque = ct["velocity_gain"] * ev + iv + ff_alpha * alpha
            if c.lugre_compensation:
                E_c, phi_c, T0_c, Deff_c, _ = _bristle(cp, zhat, omega, T)
                torque = torque + (T0_c + Deff_c * omega)
                zhat = E_c * zhat + T * phi_c * omega
            hold = (np.abs(torque) >= limit) & (np.sign(ev) == np.sign(torque))
            iv = iv + np.where(hold, 0.0, ct["velocity_integral_gain"] * ev * T)
            ip = ip + np.where(hold, 0.0, e * T)
            tau_cmd = np.clip(torque, -limit, limit) / c.ratio
            mo, om_prev = motor_off, omega
            # --- statistics of this tick (state before the substeps)
            instrument_error = -(dq @ c.gear)
            if record:
                rec["encoder_error"][k] = e
                rec["bearing_error"][k] = -(dq @ c.b)
                rec["tau_command"][k] = tau_cmd
            # --- plant substeps (jaxsim.plant.plant_substep)
            t = dt(k) * T
            om0 = omega
            friction = zero
            g_held = None
            for j in range(S):
                th1, om1, al1 = reference(profile, pp, t + dt(j + 1) * h)
                tau_mean = tau_cmd + (tau - tau_cmd) * phi_tau
                tau = tau_cmd + (tau - tau_cmd) * exp_tau
                b_dp = dp @ c.b
                v = om0 + b_dp
                om_mean = 0.5 * (om0 + om1)
                force = tau_mean[:, None] * c.B
                base = (dp @ A1T
                        + h * (force - c.Dr * om_mean[:, None] - dq @ KT)
                        - c.Mr * (om1 - om0)[:, None])
                # Predictor (bristle rate at v_n; after the first substep with the previous
                # corrector's Stribeck level), corrector (at the predicted mean velocity).
                _, v_pred = _solve(c, A0invT, base, b_dp, om_mean, *_bristle(fr, z, v, h, g_held)[2:4])
                E, phi, T0, Deff, g_held = _bristle(fr, z, v_pred, h)
                dp_next, v_star = _solve(c, A0invT, base, b_dp, om_mean, T0, Deff)
                dq = dq + 0.5 * h * (dp + dp_next)
                friction = T0 + Deff * v_star
                z = E * z + h * phi * v_star
                dp = dp_next
                om0 = om1
            theta, omega, alpha = th1, om1, al1
            if record:
                rec["friction"][k] = friction
            acc["n"] += 1
            acc["sum_error"] += e
            acc["sum_error2"] += e * e
            np.maximum(acc["max_error"], e, out=acc["max_error"])
            np.minimum(acc["min_error"], e, out=acc["min_error"])
            np.maximum(acc["max_abs_instrument_error"], np.abs(instrument_error), out=acc["max_abs_instrument_error"])
            np.maximum(acc["max_abs_torque"], np.abs(tau_cmd), out=acc["max_abs_torque"])
            acc["finite"] &= np.isfinite(e) & np.all(np.isfinite(dq), axis=1)
    acc["n"] = np.full(batch, acc["n"], np.int32)
    if record:
        acc.update(rec)
    return acc


# ---------------------------------------------------------------------------------------------
# Scalar loop: one scenario in Python floats

def _phi_f(x):
    return 1.0 - 0.5 * x + x * x / 6.0 if x < 1e-6 else -math.expm1(-x) / x


def _psi_f(x):
    return 0.5 - x / 6.0 + x * x / 24.0 if x < 1e-3 else (1.0 + math.expm1(-x) / x) / x


def _bristle_f(lv, z, v, h, g=None):
    sigma0 = lv["bristle_stiffness"]
    sigma1 = lv["bristle_damping"] * math.exp(-((v / lv["microdamping_velocity"]) ** 2))
    if g is None:
        ax = abs(v / lv["stribeck_velocity"])
        shape = ax ** lv["stribeck_exponent"] if ax > 0 else 0.0
        g = lv["coulomb"] + (lv["stiction"] - lv["coulomb"]) * math.exp(-shape)
    if g > 0:
        x = sigma0 * abs(v) / g * h
        em1, phi, psi = math.expm1(-x), _phi_f(x), _psi_f(x)
    else:  # no dry friction: the bristles relax at once (x = inf)
        em1, phi, psi = -1.0, 0.0, 0.0
    E = 1.0 + em1  # exp(-x) from expm1, as jaxsim.friction.BristleStep
    T0 = sigma0 * phi * z + sigma1 * em1 * z / h
    Deff = sigma0 * h * psi + sigma1 * phi + lv["viscous"]
    return E, phi, T0, Deff, g


def _quantise_f(offset, value, step):
    if step > 0:
        return round((offset + value) / step) * step - offset
    return value


def _sign(x):
    return (x > 0) - (x < 0)


def run_loop(model, params: dict, profile: str, profile_p: dict, n_ticks: int, noise=None, rng=None,
             consts: Constants | None = None) -> dict:
    """One scenario, plain Python floats and `math`; Summary fields as a dict of floats.

    `profile_p` values are scalars; `noise` is (n_ticks, 2) or `rng` draws them."""
    c = consts if consts is not None else prepare(model, params, np.float64)
    if c.noise and noise is None and rng is None:
        raise ValueError("the model has sensor noise: pass `noise` or `rng`")
    f = float
    fr = {k: f(v) for k, v in c.friction.items()}
    cp = {k: f(v) for k, v in c.compensator.items()}
    ct = {k: f(v) for k, v in c.controller.items()}
    se = {k: f(v) for k, v in c.sensors.items()}
    pp = {k: f(v) for k, v in profile_p.items()}
    n, S, T, h, ratio = c.n, c.substeps, f(c.T), f(c.h), f(c.ratio)
    A1 = c.A1.tolist()
    K = c.K.tolist()
    A0inv = c.A0inv.tolist()
    A0inv_b, Bv, b, gear, motor = (x.tolist() for x in (c.A0inv_b, c.B, c.b, c.gear, c.motor))
    Dr, Mr, s = c.Dr.tolist(), c.Mr.tolist(), f(c.s)
    rn = range(n)
    dq = [0.0] * n
    dp = [0.0] * n
    z = tau = 0.0
    theta, omega, alpha = (f(r) for r in reference(profile, pp, 0.0, xp=math))
    iv = ip = mo = zhat = 0.0
    om_prev = omega
    acc_n, sum_e, sum_e2 = 0, 0.0, 0.0
    max_e, min_e, max_instr, max_tq, finite = -math.inf, math.inf, 0.0, 0.0, True
    res = se["encoder_resolution"]
    counts = se["motor_encoder_counts"]
    step_m = 2 * math.pi / counts if counts > 0 else 0.0
    x_tau = h / f(c.torque_time_constant)
    phi_tau, exp_tau = _phi_f(x_tau), math.exp(-x_tau)
    limit = f(c.torque_max) * ratio
    ff_alpha = ct["torque_feedforward"] * ct["feedforward_inertia"]
    enc_noise = se["encoder_noise"]
    for k in range(n_ticks):
        reading = sum(b[i] * dq[i] for i in rn)
        if c.noise:
            n0 = f(noise[k][0]) if noise is not None else rng.standard_normal()
            reading += enc_noise * n0
        reading = _quantise_f(theta % res if res > 0 else theta % 1.0, reading, res)
        motor_abs = ratio * theta
        motor_off = _quantise_f(motor_abs % step_m if step_m > 0 else motor_abs % 1.0,
                                sum(motor[i] * dq[i] for i in rn), step_m)
        e = -reading
        om_meas = 0.5 * (omega + om_prev) + (motor_off - mo) / (ratio * T)
        om_cmd = ct["velocity_feedforward"] * omega + ct["position_gain"] * e + ct["position_integral_gain"] * ip
        ev = om_cmd - om_meas
        torque = ct["velocity_gain"] * ev + iv + ff_alpha * alpha
        if c.lugre_compensation:
            E_c, phi_c, T0_c, Deff_c, _ = _bristle_f(cp, zhat, omega, T)
            torque += T0_c + Deff_c * omega
            zhat = E_c * zhat + T * phi_c * omega
        if not (abs(torque) >= limit and _sign(ev) == _sign(torque)):
            iv += ct["velocity_integral_gain"] * ev * T
            ip += e * T
        tau_cmd = min(max(torque, -limit), limit) / ratio
        mo, om_prev = motor_off, omega
        instrument_error = -sum(gear[i] * dq[i] for i in rn)
        t = float(k) * T
        om0 = omega
        g_held = None
        for j in range(S):
            th1, om1, al1 = reference(profile, pp, t + (j + 1) * h, xp=math)
            tau_mean = tau_cmd + (tau - tau_cmd) * phi_tau
            tau = tau_cmd + (tau - tau_cmd) * exp_tau
            b_dp = sum(b[i] * dp[i] for i in rn)
            om_mean = 0.5 * (om0 + om1)
            dom = om1 - om0
            base = [sum(A1[i][m] * dp[m] for m in rn)
                    + h * (tau_mean * Bv[i] - Dr[i] * om_mean - sum(K[i][m] * dq[m] for m in rn))
                    - Mr[i] * dom for i in rn]
            # Predictor (bristle rate at v_n; after the first substep with the previous corrector's
            # Stribeck level), then corrector (at the predicted mean velocity).
            v_eval = om0 + b_dp
            for corrector in (False, True):
                E, phi, T0, Deff, g = _bristle_f(fr, z, v_eval, h, None if corrector else g_held)
                beta = 0.5 * h * Deff
                fric_rhs = T0 + Deff * om_mean
                rhs = [base[i] - h * b[i] * fric_rhs - beta * b[i] * b_dp for i in rn]
                y = [sum(A0inv[i][m] * rhs[m] for m in rn) for i in rn]
                corr = beta * sum(b[i] * y[i] for i in rn) / (1.0 + beta * s)
                dp_next = [y[i] - A0inv_b[i] * corr for i in rn]
                v_eval = om_mean + 0.5 * (b_dp + sum(b[i] * dp_next[i] for i in rn))
            v_star, g_held = v_eval, g
            dq = [dq[i] + 0.5 * h * (dp[i] + dp_next[i]) for i in rn]
            z = E * z + h * phi * v_star
            dp = dp_next
            om0 = om1
        theta, omega, alpha = th1, om1, al1
        acc_n += 1
        sum_e += e
        sum_e2 += e * e
        max_e = max(max_e, e)
        min_e = min(min_e, e)
        max_instr = max(max_instr, abs(instrument_error))
        max_tq = max(max_tq, abs(tau_cmd))
        finite = finite and math.isfinite(e) and all(math.isfinite(x) for x in dq)
    return dict(n=acc_n, sum_error=sum_e, sum_error2=sum_e2, max_error=max_e, min_error=min_e,
                max_abs_instrument_error=max_instr, max_abs_torque=max_tq, finite=finite)
