"""LuGre bearing friction against its closed forms (physics.md §4) and passivity.

The Stribeck curve (seed eq. 79) is written here independently of jaxsim:
    T_ss(v) = sgn(v) [Fc + (Fs - Fc) exp(-|v/vs|^delta_s)] + Fv v
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.optimize
from conftest import all_effects_model, run_open_loop
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from jaxsim.config import load_config
from jaxsim.friction import BristleStep, steady_state_friction
from jaxsim.model import make_model
from jaxsim.plant import PlantState, initial_state
from jaxsim.profiles import profile_params
from jaxsim.simulate import simulate

LEVEL_KEYS = ("coulomb", "stiction", "viscous", "stribeck_velocity", "stribeck_exponent",
              "bristle_stiffness", "bristle_damping", "microdamping_velocity")


def stribeck_eq79(v, Fc, Fs, Fv, vs, delta):
    v = np.asarray(v, dtype=float)
    return np.sign(v) * (Fc + (Fs - Fc) * np.exp(-np.abs(v / vs) ** delta)) + Fv * v


def _levels(config):
    return {k: config.value("friction", k) for k in LEVEL_KEYS}


def _eq79(levels, v):
    return stribeck_eq79(v, levels["coulomb"], levels["stiction"], levels["viscous"],
                         levels["stribeck_velocity"], levels["stribeck_exponent"])


# ------------------------------------------------------------ closed loop, constant velocity

SPEEDS = np.array([0.002, 0.004, 0.007, 0.01, 0.015, 0.02, 0.03, 0.05])  # rad/s, 8 per direction
VELOCITIES = np.concatenate([SPEEDS, -SPEEDS])
# Direction-dependent levels. (A steeper Stribeck slope in one direction, e.g. stiction -0.1 with
# viscous +0.3, gives the physical stick-slip limit cycle at -0.007 rad/s instead of a steady state.)
ASYMMETRY = {"coulomb": 0.2, "stiction": 0.2, "viscous": 0.2}


@pytest.fixture(scope="module")
def constant_velocity_runs():
    """One vmapped closed-loop run: 8 speeds per direction, without and with friction_asymmetry
    (the test stand with every effect compiled in, all others at their defaults)."""
    model, params = all_effects_model()
    n_ticks, ramp, settle = 1500, 0.3, 1000
    velocity = np.concatenate([VELOCITIES, VELOCITIES])
    pp = {"velocity": jnp.asarray(velocity), "ramp": jnp.full(velocity.shape, ramp)}
    assert set(pp) == set(profile_params("constant"))
    on = np.repeat([0.0, 1.0], VELOCITIES.size)
    asym = {k: jnp.asarray(on * ASYMMETRY[k]) for k in ("coulomb", "stiction", "viscous")}

    def run(profile_p, asymmetry):
        p = dict(params, effects=dict(params["effects"], friction_asymmetry=asymmetry))
        return simulate(model, p, "constant", profile_p, jax.random.PRNGKey(3), n_ticks=n_ticks)

    trace = jax.jit(jax.vmap(run))(pp, asym)
    friction = np.asarray(trace.friction[:, settle:]).mean(axis=1).reshape(2, -1)
    velocity = np.asarray(trace.velocity[:, settle:]).mean(axis=1).reshape(2, -1)
    return dict(zip(("symmetric", "friction_asymmetry"), zip(friction, velocity, strict=True), strict=True))


@pytest.mark.parametrize("case", ["symmetric", "friction_asymmetry"])
def test_closed_loop_constant_velocity_friction_is_the_stribeck_curve(constant_velocity_runs, case):
    """Closed loop on the "constant" profile at 8 speeds per direction: after the loop has
    settled, the mean bearing friction is eq. 79 at the commanded velocity within 0.5 %.
    With direction-dependent levels, X(+/-) = X (1 +/- a_X) in eq. 79."""
    mean_friction, mean_velocity = constant_velocity_runs[case]
    lv = _levels(load_config("test_stand"))
    sign = np.sign(VELOCITIES)
    a = ASYMMETRY if case == "friction_asymmetry" else {}
    expected = stribeck_eq79(VELOCITIES,
                             lv["coulomb"] * (1 + sign * a.get("coulomb", 0.0)),
                             lv["stiction"] * (1 + sign * a.get("stiction", 0.0)),
                             lv["viscous"] * (1 + sign * a.get("viscous", 0.0)),
                             lv["stribeck_velocity"], lv["stribeck_exponent"])
    np.testing.assert_allclose(mean_velocity, VELOCITIES, rtol=5e-3)
    np.testing.assert_allclose(mean_friction, expected, rtol=5e-3)
    # the curve is not flat over these speeds: the test can tell Stribeck from Coulomb + viscous
    assert np.ptp(expected[:8]) > 0.2 * np.abs(expected[:8]).max()


# ------------------------------------------------------------ the bristle update itself


@jax.jit
def _hold_velocity(levels, v, h, z0, n_steps):
    """`n_steps` bristle updates at a held velocity; (z, mean torque of the last step)."""
    def body(_, carry):
        z, _torque = carry
        b = BristleStep(levels, z, v, h)
        return b.next_z(v), b.mean_torque(v)
    return jax.lax.fori_loop(0, n_steps, body, (z0, jnp.zeros_like(z0)))


@pytest.mark.parametrize("h", [1e-5, 2.5e-4, 1e-2])
def test_bristle_update_at_held_velocity_converges_to_stribeck(h):
    """z -> sgn(v) g(v)/sigma0 and the mean torque -> eq. 79, at every step size (the stiff
    z equation is integrated exactly for a held velocity)."""
    lv = _levels(load_config("test_stand"))
    levels = {k: jnp.asarray(x) for k, x in lv.items()}
    speeds = np.geomspace(1e-3, 0.2, 9)
    v = np.concatenate([speeds, -speeds])
    g = lv["coulomb"] + (lv["stiction"] - lv["coulomb"]) * np.exp(-np.abs(v / lv["stribeck_velocity"]))
    rate = lv["bristle_stiffness"] * np.abs(v) / g  # 1/s, relaxation rate of z
    n_steps = int(np.ceil(40.0 / (rate.min() * h)))  # 40 relaxation times for the slowest
    z, torque = jax.vmap(_hold_velocity, in_axes=(None, 0, None, None, None))(
        levels, jnp.asarray(v), h, jnp.asarray(0.0), n_steps)
    np.testing.assert_allclose(np.asarray(z), np.sign(v) * g / lv["bristle_stiffness"], rtol=1e-12)
    np.testing.assert_allclose(np.asarray(torque), _eq79(lv, v), rtol=1e-12)
    np.testing.assert_allclose(np.asarray(steady_state_friction(levels, jnp.asarray(v))), _eq79(lv, v), rtol=1e-13)


@pytest.mark.parametrize("v", [3e-3, -0.02, 0.05])
def test_bristle_step_is_the_exact_integral_for_a_held_velocity(v):
    """Held v, constant sigma1: z(t) = z_ss + (z0 - z_ss) exp(-a t), a = sigma0 |v|/g(v), and
    int_0^h T_f dt = sigma0 [z_ss h + (z0 - z_ss)(1 - exp(-a h))/a] + sigma1 (z(h) - z0) + Fv v h."""
    lv = dict(_levels(load_config("test_stand")), microdamping_velocity=1e6)  # sigma1(v) = sigma1
    levels = {k: jnp.asarray(x) for k, x in lv.items()}
    g = lv["coulomb"] + (lv["stiction"] - lv["coulomb"]) * math.exp(-abs(v / lv["stribeck_velocity"]))
    s0, s1, fv = lv["bristle_stiffness"], lv["bristle_damping"], lv["viscous"]
    a = s0 * abs(v) / g
    z_ss = math.copysign(g / s0, v)
    z0 = -0.7 * z_ss
    for h in (1e-6, 1e-4, 1e-2):
        b = BristleStep(levels, jnp.asarray(z0), jnp.asarray(v), jnp.asarray(h))
        z1 = z_ss + (z0 - z_ss) * math.exp(-a * h)
        integral = s0 * (z_ss * h + (z0 - z_ss) * (-math.expm1(-a * h)) / a) + s1 * (z1 - z0) + fv * v * h
        assert float(b.next_z(v)) == pytest.approx(z1, rel=1e-12, abs=1e-12 * abs(z_ss))
        assert float(b.mean_torque(v)) == pytest.approx(integral / h, rel=1e-10)


def test_stiff_open_loop_steady_state_does_not_depend_on_the_step(write_config, open_loop):
    """Direct-drive rotor on the test-stand bearing, held motor torque T from rest. It settles
    where T = T_ss(v) + d_M v (eq. 79; solved here by brentq), for steps from 1e-4 s to 1e-2 s,
    although sigma0 |v| h / g reaches ~90 (stiff)."""
    T = 1000.0
    velocities = {}
    for rate, substeps in ((1000.0, 10), (1000.0, 1), (100.0, 1)):
        cfg = write_config({"controller": {"rate": rate, "substeps": substeps}}, drop=("transmission", "support"))
        model, params = make_model(cfg, noise=False)
        h = model.dt / model.substeps
        lv = _levels(cfg)
        d_m = cfg.value("motor", "damping")
        v_ss = scipy.optimize.brentq(lambda v, lv=lv, d_m=d_m: _eq79(lv, v) + d_m * v - T, 1e-6, 1.0, xtol=1e-15, rtol=1e-15)
        n = int(round(1.0 / h))
        states, friction = open_loop(model, params, initial_state(model, params), T, n)
        v_end = float(states.dp[-1, 0])
        assert np.all(np.isfinite(np.asarray(states.dp)))
        assert v_end == pytest.approx(v_ss, rel=1e-8), (h, v_end, v_ss)
        assert float(friction[-1]) == pytest.approx(T - d_m * v_ss, rel=1e-8)
        stiffness_ratio = lv["bristle_stiffness"] * v_ss * h / lv["coulomb"]
        velocities[h] = (v_end, stiffness_ratio)
    assert max(r for _, r in velocities.values()) > 50


# ------------------------------------------------------------ passivity (hypothesis)

PASSIVE_EFFECTS = ("friction_asymmetry", "position_friction", "friction_scale")


def _energy_matrices(config):
    """Mass and stiffness of the test stand (E1, GC, BF) from physics.md §3."""
    v = config.value
    n1 = v("transmission", "hd_ratio")
    n2 = v("transmission", "gear_teeth") / v("transmission", "pinion_teeth")
    k = v("transmission", "stiffness")
    M = np.diag([(v("motor", "inertia") + v("transmission", "hd_inertia")) * n1**2,
                 v("load", "inertia") + v("transmission", "pinion_inertia") * n2**2,
                 v("support", "inertia")])
    mesh = np.array([1.0, -n2, 0.0])
    K = k * np.outer(mesh, mesh) + np.diag([0.0, 0.0, v("support", "stiffness")])
    return M, K


_PASSIVE_CONFIG = load_config("test_stand")
_PASSIVE_MODELS = {
    with_effects: make_model(_PASSIVE_CONFIG, effects={e: {} for e in PASSIVE_EFFECTS} if with_effects else None,
                             noise=False)
    for with_effects in (False, True)
}
_M, _K = _energy_matrices(_PASSIVE_CONFIG)


def _log_uniform(lo, hi):
    return st.floats(math.log(lo), math.log(hi)).map(math.exp)


@settings(max_examples=25, deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    with_effects=st.booleans(),
    coulomb=st.one_of(st.just(0.0), _log_uniform(1.0, 3000.0)),
    stiction_ratio=st.floats(1.0, 4.0),
    viscous=st.one_of(st.just(0.0), _log_uniform(1.0, 1e5)),
    stribeck_velocity=_log_uniform(1e-4, 0.1),
    stribeck_exponent=st.floats(0.5, 2.0),
    bristle_stiffness=_log_uniform(1e5, 1e9),
    microdamping_velocity=_log_uniform(1e-5, 1e-2),
    damping_margin=st.floats(0.0, 0.9),
    asymmetry=st.floats(-0.5, 0.5),
    harmonic=st.floats(-0.3, 0.3),
    velocities=st.lists(st.floats(-0.1, 0.1), min_size=3, max_size=3),
    angles=st.lists(st.floats(-1e-4, 1e-4), min_size=3, max_size=3),
    bristle=st.floats(-1.0, 1.0),
)
def test_passive_friction_never_injects_energy(with_effects, coulomb, stiction_ratio, viscous, stribeck_velocity,
                                               stribeck_exponent, bristle_stiffness, microdamping_velocity,
                                               damping_margin, asymmetry, harmonic, velocities, angles, bristle):
    """Zero motor torque, test stand (3 DOF): E = p'Mp/2 + q'Kq/2 + sigma0 z^2/2 never grows
    beyond round-off, step to step, whatever the friction levels and the initial motion.

    LuGre with micro-damping sigma1(v) is dissipative when sigma1(v) |v| <= 4 g(v) for all v
    (the storage sigma0 z^2/2; Barabanov & Ortega 2000), i.e. sigma1 vd / sqrt(2e) <= 4 min g:
    sigma1 is drawn inside that bound. Position-, direction- and time-dependent levels (the
    passive effects) are passive too."""
    model, params = _PASSIVE_MODELS[with_effects]
    stiction = coulomb * stiction_ratio
    g_min = coulomb
    fr = dict(coulomb=coulomb, stiction=stiction, viscous=viscous, stribeck_velocity=stribeck_velocity,
              stribeck_exponent=stribeck_exponent, bristle_stiffness=bristle_stiffness,
              microdamping_velocity=microdamping_velocity)
    effects = params["effects"]
    if with_effects:
        effects = {
            "friction_asymmetry": {"coulomb": jnp.asarray(asymmetry), "stiction": jnp.asarray(-asymmetry),
                                   "viscous": jnp.asarray(asymmetry)},
            "position_friction": dict(params["effects"]["position_friction"],
                                      coulomb_cos=jnp.asarray([harmonic, 0.0, 0.0, 0.5 * harmonic]),
                                      stiction_sin=jnp.asarray([0.0, harmonic, 0.0, 0.0])),
            "friction_scale": {"factor": jnp.asarray(1.0), "profile_time": jnp.asarray([0.0, 0.05]),
                               "profile_factor": jnp.asarray([1.0, 2.0])},
        }
        # lowest dry level anywhere: Fc and Fs modulated separately (Fs may fall below Fc)
        g_min = min(coulomb, stiction) * (1 - abs(asymmetry)) * (1 - 1.5 * abs(harmonic))
    fr["bristle_damping"] = damping_margin * 4.0 * g_min * math.sqrt(2 * math.e) / microdamping_velocity
    params = dict(params, friction={k: jnp.asarray(x) for k, x in fr.items()}, effects=effects)

    s0 = initial_state(model, params)
    z0 = bristle * stiction / bristle_stiffness
    state0 = PlantState(dq=jnp.asarray(angles), dp=jnp.asarray(velocities), z=jnp.asarray(z0), tau=s0.tau)
    states, _ = _run_passive(model, params, state0)
    q, p, z = (np.asarray(x) for x in (states.dq, states.dp, states.z))
    q = np.vstack([np.asarray(angles)[None], q])
    p = np.vstack([np.asarray(velocities)[None], p])
    z = np.concatenate([[z0], z])
    energy = (0.5 * np.einsum("ni,ij,nj->n", p, _M, p) + 0.5 * np.einsum("ni,ij,nj->n", q, _K, q)
              + 0.5 * bristle_stiffness * z**2)
    assert np.all(np.isfinite(energy))
    assert np.all(np.asarray(states.tau) == 0.0)
    increase = np.diff(energy)
    assert increase.max() <= 1e-11 * energy[0] + 1e-300, (increase.max(), energy[0])


def _run_passive(model, params, state0):
    return run_open_loop(model, params, state0, 0.0, 400)
