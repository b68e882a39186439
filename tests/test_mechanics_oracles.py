"""Open-loop drive-train oracles: closed forms written here from physics.md §3, not from the code.

The plant is driven by `plant_substep` alone (conftest.run_open_loop), the motor
torque command held. The motor's torque loop is the first-order lag
tau' = (T - tau)/tau_c from rest, so the applied torque is T (1 - exp(-t/tau_c)).
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg
from conftest import IDEAL_SENSORS, NO_FRICTION

from jaxsim.model import make_model
from jaxsim.plant import PlantState, Reference, initial_state, make_integrator, measure

DIRECT = ("transmission", "support")  # a direct-drive, 1-DOF rotor: the motor turns the load
REFERENCES = {
    "at-rest": (0.0, 0.0, 0.0),
    "moving": (0.3, 0.02, 0.01),  # theta0 rad, omega0 rad/s, alpha rad/s^2: the error state must not matter
}


def _v(config, section, key):
    return config.value(section, key)


def _state(model, params, dq, dp, z=0.0, tau=0.0):
    s = initial_state(model, params)
    return PlantState(dq=jnp.asarray(dq, s.dq.dtype), dp=jnp.asarray(dp, s.dp.dtype),
                      z=jnp.asarray(z, s.z.dtype), tau=jnp.asarray(tau, s.tau.dtype))


def _ref_theta(ref, t):
    theta0, omega0, alpha = ref
    return theta0 + omega0 * t + 0.5 * alpha * t * t


def _ref_omega(ref, t):
    return ref[1] + ref[2] * t


# ---------------------------------------------------------------- rigid rotor


@pytest.mark.parametrize("ref", list(REFERENCES.values()), ids=list(REFERENCES))
def test_rigid_rotor_under_constant_torque(write_config, open_loop, ref):
    """J theta'' = tau(t), tau = T (1 - exp(-t/tau_c)), from rest:
    omega = T/J (t - tau_c (1 - e)), theta = T/J (t^2/2 - tau_c t + tau_c^2 (1 - e)), e = exp(-t/tau_c).

    The velocity update integrates the exact mean torque, so omega is exact at the
    nodes; the trapezoidal position carries the Euler-Maclaurin error of the quadrature."""
    cfg = write_config({"friction": NO_FRICTION, "motor": {"damping": 0.0}}, drop=DIRECT)
    model, params = make_model(cfg, noise=False)
    J = _v(cfg, "motor", "inertia") + _v(cfg, "load", "inertia")
    tau_c = _v(cfg, "motor", "torque_time_constant")
    T, n = 50.0, 800
    h = model.dt / model.substeps
    state0 = _state(model, params, dq=[0.0], dp=[-ref[1]])  # absolute rest at t = 0
    states, friction = open_loop(model, params, state0, T, n, ref)

    t = h * np.arange(1, n + 1)
    e = np.exp(-t / tau_c)
    omega = T / J * (t - tau_c * (1 - e))
    theta = T / J * (0.5 * t * t - tau_c * t + tau_c**2 * (1 - e))
    accel = T / J * (1 - e)
    omega_num = _ref_omega(ref, t) + np.asarray(states.dp[:, 0])
    theta_num = _ref_theta(ref, t) + np.asarray(states.dq[:, 0]) - ref[0]

    np.testing.assert_allclose(np.asarray(states.tau), T * (1 - e), rtol=1e-12)
    np.testing.assert_allclose(omega_num, omega, rtol=1e-10, atol=1e-15)
    # Euler-Maclaurin: trapezoid - integral = h^2/12 [a] - h^4/720 [a''] + O(h^6), a(0) = 0
    quadrature = h**2 / 12.0 * accel - h**4 / 720.0 * T / J / tau_c**2 * (1 - e)
    assert np.max(np.abs(theta_num - theta)) > 0.5 * np.max(quadrature)  # the scheme's error is visible ...
    np.testing.assert_allclose(theta_num - theta, quadrature, rtol=0, atol=2e-13)  # ... and exactly that
    assert np.all(np.asarray(friction) == 0.0)


# ---------------------------------------------------------------- viscous decay

DAMPING = 6500.0  # N m s/rad: time constant J/d = 0.05 s on the 325 kg m^2 load


@pytest.mark.parametrize("ref", list(REFERENCES.values()), ids=list(REFERENCES))
@pytest.mark.parametrize("source", ["motor-damping", "bearing-viscous"])
def test_viscous_decay(write_config, open_loop, source, ref):
    """J omega' = -d omega: omega = v0 exp(-lambda t), lambda = d/J; theta = v0/lambda (1 - exp(-lambda t)).

    The trapezoidal rule's own solution is omega_n = v0 rho^n, rho = (1 - lambda h/2)/(1 + lambda h/2),
    and its relative distance to the exact decay is -t lambda^3 h^2 / 12 to leading order."""
    overrides = {"friction": dict(NO_FRICTION), "motor": {"damping": 0.0}}
    if source == "motor-damping":
        overrides["motor"]["damping"] = DAMPING
    else:
        overrides["friction"]["viscous"] = DAMPING
    cfg = write_config(overrides, drop=DIRECT)
    model, params = make_model(cfg, noise=False)
    J = _v(cfg, "motor", "inertia") + _v(cfg, "load", "inertia")
    lam = DAMPING / J
    v0, n = 0.05, 400
    h = model.dt / model.substeps
    state0 = _state(model, params, dq=[0.0], dp=[v0 - ref[1]])
    states, friction = open_loop(model, params, state0, 0.0, n, ref)

    k = np.arange(1, n + 1)
    t = h * k
    omega_num = _ref_omega(ref, t) + np.asarray(states.dp[:, 0])
    theta_num = _ref_theta(ref, t) + np.asarray(states.dq[:, 0]) - ref[0]
    rho = (1 - 0.5 * lam * h) / (1 + 0.5 * lam * h)
    np.testing.assert_allclose(omega_num, v0 * rho**k, rtol=1e-10)
    exact = v0 * np.exp(-lam * t)
    leading = -t * lam**3 * h * h / 12.0  # ln rho = -lambda h - (lambda h)^3/12 - ...
    np.testing.assert_allclose(omega_num / exact - 1.0, leading, rtol=0.02, atol=1e-12)
    np.testing.assert_allclose(theta_num, v0 / lam * (1 - np.exp(-lam * t)), rtol=1e-5)
    if source == "bearing-viscous":  # the friction output is d times the step's mean velocity
        mean_v = 0.5 * (np.concatenate([[v0], omega_num[:-1]]) + omega_num)
        np.testing.assert_allclose(np.asarray(friction), DAMPING * mean_v, rtol=1e-10)


# ------------------------------------------- test stand: physics.md equations, matrix exponential


def _physics_system(cfg):
    """(M, D, K, B, bearing) of the 3-DOF test stand written from physics.md §3, dry friction off.

    Coordinates (theta_E1, theta_GC, theta_BF); T_mesh = k (theta_E1 - N2 theta_GC);
    bearing friction Fv (theta_GC' - theta_BF') between GC and BF."""
    n1 = _v(cfg, "transmission", "hd_ratio")
    n2 = _v(cfg, "transmission", "gear_teeth") / _v(cfg, "transmission", "pinion_teeth")
    k = _v(cfg, "transmission", "stiffness")
    j_e1 = (_v(cfg, "motor", "inertia") + _v(cfg, "transmission", "hd_inertia")) * n1**2
    d_e1 = _v(cfg, "motor", "damping") * n1**2
    j_e2 = _v(cfg, "load", "inertia") + _v(cfg, "transmission", "pinion_inertia") * n2**2
    j_bf, k_s, d_s = (_v(cfg, "support", x) for x in ("inertia", "stiffness", "damping"))
    fv = _v(cfg, "friction", "viscous")
    M = np.diag([j_e1, j_e2, j_bf])
    # J_E1 th1'' = N1 tau - d_E1 th1' - k (th1 - N2 th2)
    # J_E2 th2'' = N2 k (th1 - N2 th2) - Fv (th2' - th3')
    # J_BF th3'' = Fv (th2' - th3') - k_S th3 - d_S th3'
    K = np.array([[k, -n2 * k, 0.0], [-n2 * k, n2 * n2 * k, 0.0], [0.0, 0.0, k_s]])
    D = np.array([[d_e1, 0.0, 0.0], [0.0, fv, -fv], [0.0, -fv, fv + d_s]])
    B = np.array([n1, 0.0, 0.0])
    return M, D, K, B, dict(n1=n1, n2=n2, k=k, d_e1=d_e1, fv=fv, k_s=k_s)


def _exact_response(cfg, T, times):
    """q(t), q'(t) from rest under the lagged torque: expm of the augmented linear system
    x = (q, q', tau, 1), tau' = (T - tau)/tau_c."""
    M, D, K, B, _ = _physics_system(cfg)
    tau_c = _v(cfg, "motor", "torque_time_constant")
    Minv = np.linalg.inv(M)
    A = np.zeros((8, 8))
    A[0:3, 3:6] = np.eye(3)
    A[3:6, 0:3] = -Minv @ K
    A[3:6, 3:6] = -Minv @ D
    A[3:6, 6] = Minv @ B
    A[6, 6] = -1.0 / tau_c
    A[6, 7] = T / tau_c
    x0 = np.zeros(8)
    x0[7] = 1.0
    out = np.array([scipy.linalg.expm(A * t) @ x0 for t in times])
    return out[:, 0:3], out[:, 3:6]


def _stand_config(write_config):
    return write_config({"friction": {"coulomb": 0.0, "stiction": 0.0, "bristle_damping": 0.0},
                         "sensors": IDEAL_SENSORS})


def test_feedforward_inertia_is_the_bearing_referred_inertia(write_config):
    """J_ff = (J_M + J_HD) N1^2 N2^2 + J_GC + J_P N2^2 (everything that turns with the bearing)."""
    cfg = _stand_config(write_config)
    _, params = make_model(cfg, noise=False)
    n1 = _v(cfg, "transmission", "hd_ratio")
    n2 = _v(cfg, "transmission", "gear_teeth") / _v(cfg, "transmission", "pinion_teeth")
    expected = ((_v(cfg, "motor", "inertia") + _v(cfg, "transmission", "hd_inertia")) * (n1 * n2) ** 2
                + _v(cfg, "load", "inertia") + _v(cfg, "transmission", "pinion_inertia") * n2**2)
    assert float(params.derived.feedforward_inertia) == pytest.approx(expected, rel=1e-13)


def test_test_stand_matches_matrix_exponential_with_second_order_convergence(write_config, open_loop):
    """3-DOF test stand, held motor torque from rest, vs expm of physics.md's equations.

    Step halving (diffrax `test_ode_order` style): the error falls by 4 per halving (order 2)."""
    cfg = _stand_config(write_config)
    T, t_end = 0.5, 0.1
    q_ref, p_ref = _exact_response(cfg, T, [t_end])
    n2 = _v(cfg, "transmission", "gear_teeth") / _v(cfg, "transmission", "pinion_teeth")
    assert p_ref[0, 1] > 1e-3 and abs(p_ref[0, 0] / p_ref[0, 1] - n2) < 0.05 * n2  # it moves, geared
    errors = []
    for substeps in (1, 2, 4, 8):
        model, params = make_model(cfg, noise=False, substeps=substeps)
        h = model.dt / substeps
        n = int(round(t_end / h))
        states, _ = open_loop(model, params, initial_state(model, params), T, n)
        q = np.asarray(states.dq[-1])
        p = np.asarray(states.dp[-1])
        # relative to the size of each signal: angles and velocities together
        errors.append(max(np.max(np.abs(q - q_ref[0]) / np.abs(q_ref[0]).max()),
                          np.max(np.abs(p - p_ref[0]) / np.abs(p_ref[0]).max())))
    errors = np.array(errors)
    orders = np.log2(errors[:-1] / errors[1:])
    assert errors[-1] < 2e-5, errors
    np.testing.assert_allclose(orders, 2.0, atol=0.15, err_msg=f"errors {errors}, orders {orders}")


def _steady_state(cfg, tau):
    """Constant bearing velocity under a held motor torque, viscous friction only (physics.md §3):

    omega = N1 N2 tau / (Fv + d_E1 N2^2); mesh twist = T_mesh/k = Fv omega/(N2 k);
    support deflection theta_BF = T_f/k_S = Fv omega/k_S; motor angle = N1 theta_E1."""
    _, _, _, _, c = _physics_system(cfg)
    omega = c["n1"] * c["n2"] * tau / (c["fv"] + c["d_e1"] * c["n2"] ** 2)
    twist = c["fv"] * omega / (c["n2"] * c["k"])
    theta_bf = c["fv"] * omega / c["k_s"]
    return omega, twist, theta_bf, c


def test_gear_kinematics_steady_state_is_an_equilibrium(write_config, open_loop):
    """Put the plant on the analytic steady state (relative to a reference turning at omega):
    it must stay there to round-off, and the sensors must read the geared angles."""
    cfg = _stand_config(write_config)
    model, params = make_model(cfg, noise=False)
    tau = 0.02
    omega, twist, theta_bf, c = _steady_state(cfg, tau)
    # bearing angle (GC - BF) = theta_ref; GC = theta_ref + theta_BF; E1 = N2 GC + twist
    dq = np.array([c["n2"] * theta_bf + twist, theta_bf, theta_bf])
    state0 = _state(model, params, dq=dq, dp=np.zeros(3), tau=tau)
    ref = (0.0, omega, 0.0)
    states, friction = open_loop(model, params, state0, tau, 2000, ref)
    np.testing.assert_allclose(np.asarray(states.dq[-1]), dq, rtol=1e-9)
    assert np.max(np.abs(np.asarray(states.dp))) < 1e-12 * omega
    np.testing.assert_allclose(np.asarray(friction), c["fv"] * omega, rtol=1e-10)

    integ = make_integrator(model, params)
    t = 0.5
    theta_ref = omega * t
    meas = measure(model, params, integ, state0, Reference(jnp.asarray(theta_ref), jnp.asarray(omega), jnp.asarray(0.0)),
                   t, jnp.zeros(2))
    n_total = c["n1"] * c["n2"]
    assert abs(float(meas.position_error)) < 1e-15  # the encoder reads the bearing angle = theta_ref
    # motor angle - N theta_bearing = N1 twist + N theta_BF (the support deflection turns the gear wheel too)
    assert float(meas.motor_offset) == pytest.approx(c["n1"] * twist + n_total * theta_bf, rel=1e-10)
    assert float(meas.torque) == tau


def test_gear_kinematics_from_rest(write_config, open_loop):
    """From rest under a held torque the plant settles on the same analytic steady state:
    velocities N2 omega, omega, 0; motor angle = N1 N2 bearing angle + N1 twist + N theta_BF."""
    cfg = write_config({"friction": {"coulomb": 0.0, "stiction": 0.0, "bristle_damping": 0.0, "viscous": 5.0e4},
                        "sensors": IDEAL_SENSORS})
    model, params = make_model(cfg, noise=False, substeps=1)
    tau = 0.05
    omega, twist, theta_bf, c = _steady_state(cfg, tau)
    n = 3000  # 3 s, over 100 mechanical time constants
    states, _ = open_loop(model, params, initial_state(model, params), tau, n)
    final = PlantState(*(x[-1] for x in states))
    np.testing.assert_allclose(np.asarray(final.dp), [c["n2"] * omega, omega, 0.0], rtol=1e-7, atol=1e-9 * omega)
    integ = make_integrator(model, params)
    zero = jnp.asarray(0.0)
    meas = measure(model, params, integ, final, Reference(zero, zero, zero), n * model.dt, jnp.zeros(2))
    theta_bearing = -float(meas.position_error)
    n_total = c["n1"] * c["n2"]
    assert theta_bearing > 0.5 * omega * n * model.dt  # it has turned
    assert float(meas.motor_offset) - n_total * theta_bearing == pytest.approx(
        c["n1"] * twist + n_total * theta_bf, rel=1e-6)
    assert float(final.dq[2]) == pytest.approx(theta_bf, rel=1e-6)
