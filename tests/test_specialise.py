"""The specialised tick (jaxsim.specialise) against the general one: the same numbers to rounding, the
leaves that vary stay leaves, gradients flow through them, and the shortcut is taken only where the
compiled-in value allows it. Against Radau: tests/test_integration_radau.py."""

import collections

import jax
import jax.extend
import jax.numpy as jnp
import numpy as np
import pytest

from jaxsim.config import load_config
from jaxsim.model import cast_params, make_model
from jaxsim.params import merge
from jaxsim.profiles import profile_params
from jaxsim.simulate import simulate
from jaxsim.specialise import PAYING, bind_constants, specialise

PROFILE = "sine-velocity"
N_TICKS = 1500
B = 2
# Relative to the signal's peak: the general and the specialised tick do the same arithmetic, with constants
# folded and exact zero terms left out; on these runs they agree to ~1e-14 (measured).
TOLERANCE = 1e-11
FIELDS = ("bearing_error", "instrument_error", "tau_command", "friction", "encoder_error")


def _ideal(params):
    """Noise off (the model's) and no quantisation: nothing turns rounding into a whole encoder count."""
    return merge(params, {"sensors": {"encoder_resolution": np.asarray(0.0), "motor_encoder_counts": np.asarray(0.0)}})


@pytest.fixture(scope="module")
def micado():
    effects = {"position_friction": {"coulomb_cos": [0.1, 0.0, 0.05, 0.0], "stiction_sin": [0.0, 0.08, 0.0, 0.0]},
               "backlash": {"width": 2e-5}}
    model, params = make_model(load_config("micado"), effects=effects, noise=False)
    return model, _ideal(params)


def _run(model, params):
    pp = {k: jnp.full(B, v) * (jnp.linspace(0.3, 1.0, B) if k == "velocity" else 1.0)
          for k, v in profile_params(PROFILE).items()}
    keys = jax.random.split(jax.random.PRNGKey(3), B)
    tr = jax.jit(lambda p: jax.vmap(lambda q, k: simulate(model, p, PROFILE, q, k, N_TICKS))(pp, keys))(params)
    return {f: np.asarray(getattr(tr, f)) for f in FIELDS}


def _assert_close(a, b):
    for f in FIELDS:
        scale = np.max(np.abs(a[f]))
        assert scale > 0, f
        assert np.max(np.abs(a[f] - b[f])) <= TOLERANCE * scale, (f, np.max(np.abs(a[f] - b[f])) / scale)


@pytest.mark.parametrize("exponent", [1.0, 2.0, 0.7])
def test_specialised_tick_equals_the_general_one(micado, exponent):
    """delta_s = 1 (|x|), 2 (x^2) and 0.7 (the general power, with a constant exponent) compiled in, and
    every shared leaf compiled in (the drive train's matrices known while tracing): the general tick's
    numbers to rounding."""
    model, params = micado
    params = merge(params, {"friction": {"stribeck_exponent": np.asarray(exponent)}})
    general = _run(model, params)
    _assert_close(general, _run(specialise(model, params), params))
    if exponent == 1.0:
        everything = specialise(model, params, only=None)
        assert len(everything.constants) > 20
        _assert_close(general, _run(everything, params))


def test_the_varying_leaves_stay_leaves(micado):
    """A leaf named varying is not compiled in: a lane with another value gets its own result, the
    general tick's for that value."""
    model, params = micado
    sm = specialise(model, params, varying={"friction": {"coulomb": None}}, only=None)
    paths = {c[0] for c in sm.constants}
    assert ("friction", "coulomb") not in paths and ("friction", "stiction") in paths
    assert ("friction", "stribeck_exponent") in paths
    other = merge(params, {"friction": {"coulomb": params["friction"]["coulomb"] * 1.5}})
    _assert_close(_run(model, other), _run(sm, other))
    # ... while a compiled-in leaf's run-time value is not read: the constant wins
    changed = merge(params, {"friction": {"stiction": params["friction"]["stiction"] * 1.5}})
    _assert_close(_run(model, params), _run(sm, changed))


def test_gradients_flow_through_the_leaves_that_stay():
    model, params = make_model(load_config("test_stand"), noise=False)
    sm = specialise(model, params)  # PAYING: the Stribeck exponents
    assert {c[0] for c in sm.constants} == set(PAYING)
    pp = {k: jnp.asarray(v) for k, v in profile_params(PROFILE).items()}

    def loss(m, coulomb):
        p = merge(params, {"friction": {"coulomb": coulomb}})
        tr = simulate(m, p, PROFILE, pp, jax.random.PRNGKey(0), 200)
        return jnp.mean(tr.bearing_error ** 2)

    fc = params["friction"]["coulomb"]
    g_general = jax.grad(lambda c: loss(model, c))(fc)
    g_special = jax.grad(lambda c: loss(sm, c))(fc)
    assert float(g_general) != 0.0
    assert float(g_special) == pytest.approx(float(g_general), rel=1e-8)


def _primitive_counts(model, params):
    pp = {k: jnp.asarray(v) for k, v in profile_params(PROFILE).items()}
    jaxpr = jax.make_jaxpr(lambda p: simulate(model, p, PROFILE, pp, jax.random.PRNGKey(0), 20, record=False))(params)
    counts = collections.Counter()

    def walk(jx):
        for eqn in jx.eqns:
            counts[eqn.primitive.name] += 1
            for sub in jax.extend.core.jaxprs_in_params(eqn.params):
                walk(sub)

    walk(jaxpr.jaxpr)
    return counts


def test_the_shortcut_is_taken_only_where_the_value_allows_it():
    """delta_s = 1 compiled in: no exp(delta_s log |x|) per Stribeck level (fewer exp); delta_s = 0.7
    compiled in: as many as the general tick."""
    model, params = make_model(load_config("test_stand"))
    general = _primitive_counts(model, params)["exp"]
    assert _primitive_counts(specialise(model, params), params)["exp"] < general
    p07 = merge(params, {"friction": {"stribeck_exponent": np.asarray(0.7)}})
    assert _primitive_counts(specialise(model, p07), p07)["exp"] == general


def test_constants_take_the_dtype_of_the_tree():
    model, params = make_model(load_config("test_stand"))
    p32 = cast_params(params, jnp.float32)
    sm = specialise(model, params, only=None)
    bound = bind_constants(sm, p32)
    assert bound["friction"]["stribeck_exponent"].dtype == np.float32 and bound["load"]["inertia"].dtype == np.float32
    assert bind_constants(model, p32) is p32  # no constants: the tree as it is
    pp = {k: jnp.asarray(v, jnp.float32) for k, v in profile_params(PROFILE).items()}
    tr = simulate(sm, p32, PROFILE, pp, jax.random.PRNGKey(0), 50)
    assert tr.bearing_error.dtype == jnp.float32 and bool(jnp.all(jnp.isfinite(tr.bearing_error)))
