"""Batching and determinism: every public step function vmaps over a batch of 3 and equals
the loop; jit equals no-jit; the same key gives the same run (STYLE §1, §5)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import SHORT_PROFILE, SHORT_TICKS, all_effects_model

from jaxsim.controller import ControllerState, controller_step, initial_controller_state
from jaxsim.model import effect_params
from jaxsim.plant import Measurement, PlantState, Reference, initial_state, make_integrator, measure, plant_substep
from jaxsim.profiles import profile_params
from jaxsim.simulate import simulate

B = 3
N_TICKS = SHORT_TICKS  # the closed loop compiled by test_effects as well
PROFILE = SHORT_PROFILE


def _stack(trees):
    return jax.tree_util.tree_map(lambda *xs: jnp.stack([jnp.asarray(x) for x in xs]), *trees)


def _unstack(tree, i):
    return jax.tree_util.tree_map(lambda x: x[i], tree)


def _assert_tree_close(batched, singles, rtol=1e-12):
    for i, single in enumerate(singles):
        got = jax.tree_util.tree_leaves(_unstack(batched, i))
        want = jax.tree_util.tree_leaves(single)
        assert len(got) == len(want)
        for g, w in zip(got, want, strict=True):
            w = np.asarray(w)
            np.testing.assert_allclose(np.asarray(g), w, rtol=rtol, atol=rtol * (np.max(np.abs(w)) + 1e-300))


@pytest.fixture(scope="module")
def scenario():
    """The test stand with every registered effect compiled in, and 3 parameter sets that
    differ in inertia, friction, gains and effect parameters."""
    model, params = all_effects_model()
    variants = []
    for i, scale in enumerate((1.0, 1.3, 0.7)):
        p = dict(params)
        p["load"] = {"inertia": params["load"]["inertia"] * scale}
        p["friction"] = dict(params["friction"], coulomb=params["friction"]["coulomb"] * scale)
        p["controller"] = dict(params["controller"], position_gain=params["controller"]["position_gain"] / scale)
        p["effects"] = dict(params["effects"],
                            backlash=effect_params("backlash", {"width": 5e-5 * i}),
                            friction_asymmetry=effect_params("friction_asymmetry", {"coulomb": 0.1 * (i - 1)}),
                            motor_cogging=effect_params("motor_cogging", {"amplitude": [0.01 * i, 0.0]}))
        variants.append(p)
    return model, variants


def _states(model, params):
    s = initial_state(model, params)
    n = s.dq.shape[0]
    return [PlantState(dq=jnp.linspace(-1e-5, 1e-5, n) * (i + 1), dp=jnp.linspace(0.01, -0.02, n) * (i - 1),
                       z=jnp.asarray(1e-6 * (i - 1)), tau=jnp.asarray(0.1 * i)) for i in range(B)]


def _refs():
    return [Reference(jnp.asarray(0.1 * i), jnp.asarray(0.01 * (i - 1)), jnp.asarray(1e-3 * i)) for i in range(B)]


def test_plant_substep_vmaps_and_equals_the_loop(scenario):
    model, variants = scenario
    states, refs = _states(model, variants[0]), _refs()
    refs1 = [Reference(r.theta + 2.5e-4 * r.omega, r.omega + 2.5e-4 * r.alpha, r.alpha) for r in refs]
    taus = [jnp.asarray(x) for x in (0.3, -0.5, 1.2)]
    ts = [jnp.asarray(x) for x in (0.0, 1.0, 2.5)]

    def step(p, s, u, t, r0, r1):
        return plant_substep(model, p, make_integrator(model, p), s, u, t, r0, r1)

    batched = jax.jit(jax.vmap(step))(_stack(variants), _stack(states), _stack(taus), _stack(ts), _stack(refs), _stack(refs1))
    args = list(zip(variants, states, taus, ts, refs, refs1, strict=True))
    singles = [jax.jit(step)(*a) for a in args]
    _assert_tree_close(batched, singles)
    assert np.min(np.ptp(np.asarray(batched[0].dp), axis=0)) > 0  # the batch members differ
    _assert_tree_close(_stack([step(*args[2])]), singles[2:])  # jit = no-jit


def test_measure_vmaps_and_equals_the_loop(scenario):
    model, variants = scenario
    states, refs = _states(model, variants[0]), _refs()
    noises = [jnp.asarray([0.5 * i - 1.0, 1.0 - i]) for i in range(B)]
    ts = [jnp.asarray(0.1 * i) for i in range(B)]

    def read(p, s, r, t, noise):
        return measure(model, p, make_integrator(model, p), s, r, t, noise)

    batched = jax.jit(jax.vmap(read))(_stack(variants), _stack(states), _stack(refs), _stack(ts), _stack(noises))
    args = list(zip(variants, states, refs, ts, noises, strict=True))
    singles = [jax.jit(read)(*a) for a in args]
    _assert_tree_close(batched, singles)
    assert np.ptp(np.asarray(batched.torque)) > 0  # the batch members differ
    _assert_tree_close(_stack([read(*args[1])]), singles[1:2])  # jit = no-jit


def test_controller_step_vmaps_and_equals_the_loop(scenario):
    model, variants = scenario
    refs = _refs()
    cstates = [ControllerState(jnp.asarray(10.0 * i), jnp.asarray(1e-6 * i), jnp.asarray(1e-4 * (i - 1)),
                               jnp.asarray(0.01 * i), jnp.asarray(0.0)) for i in range(B)]
    meas = [Measurement(jnp.asarray(1e-6 * (i - 1)), jnp.asarray(2e-4 * i), jnp.asarray(0.1)) for i in range(B)]
    ratio = make_integrator(model, variants[0]).mech.ratio

    def step(p, c, m, r):
        return controller_step(model, p, c, m, r, ratio)

    batched = jax.jit(jax.vmap(step))(_stack(variants), _stack(cstates), _stack(meas), _stack(refs))
    args = list(zip(variants, cstates, meas, refs, strict=True))
    singles = [jax.jit(step)(*a) for a in args]
    _assert_tree_close(batched, singles)
    assert np.ptp(np.asarray(batched[1])) > 0
    _assert_tree_close(_stack([step(*args[2])]), singles[2:])  # jit = no-jit
    assert initial_controller_state(variants[0], refs[0]).omega_ref == refs[0].omega


@pytest.fixture(scope="module")
def runs(scenario):
    """simulate for 3 (params, profile, key) scenarios: one vmapped call and a loop."""
    model, variants = scenario
    profiles = [profile_params(PROFILE, velocity=v, ramp=0.1) for v in (0.02, -0.03, 0.01)]
    keys = [jax.random.PRNGKey(i) for i in range(B)]

    def run(p, pp, key):
        return simulate(model, p, PROFILE, pp, key, n_ticks=N_TICKS)

    batched = jax.jit(jax.vmap(run))(_stack(variants), _stack(profiles), _stack(keys))
    singles = [run(*args) for args in zip(variants, profiles, keys, strict=True)]
    return model, variants, profiles, keys, run, batched, singles


def test_simulate_vmaps_and_equals_the_loop(runs):
    *_, batched, singles = runs
    assert batched.encoder_error.shape == (B, N_TICKS)
    _assert_tree_close(batched, singles, rtol=1e-10)
    assert np.min(np.ptp(np.asarray(batched.encoder_error), axis=0)[1:]) > 0  # distinct scenarios


def test_same_key_same_run_and_another_key_another_run(runs):
    model, variants, profiles, keys, run, _, singles = runs
    again = run(variants[0], profiles[0], keys[0])
    for field in again._fields:
        np.testing.assert_array_equal(np.asarray(getattr(again, field)), np.asarray(getattr(singles[0], field)))
    other = run(variants[0], profiles[0], jax.random.PRNGKey(12345))
    assert model.noise
    assert not np.array_equal(np.asarray(other.encoder_error), np.asarray(singles[0].encoder_error))
    np.testing.assert_array_equal(np.asarray(other.theta_ref), np.asarray(singles[0].theta_ref))


def test_simulate_jit_equals_no_jit(runs):
    model, variants, profiles, keys, _, _, singles = runs
    n = 3  # three ticks of sensors, controller and 4 plant substeps, op by op
    with jax.disable_jit():
        eager = simulate(model, variants[0], PROFILE, profiles[0], keys[0], n_ticks=n)
    jitted = _unstack(singles[0], slice(0, n))
    for field in eager._fields:
        want = np.asarray(getattr(jitted, field))
        np.testing.assert_allclose(np.asarray(getattr(eager, field)), want, rtol=1e-10,
                                   atol=1e-10 * (np.max(np.abs(want)) + 1e-300), err_msg=field)
