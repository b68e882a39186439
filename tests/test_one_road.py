"""The pieces of issue 12's "one road for each thing" that the end-to-end tests do not pin down:
the typed parameter tree, effect parameter bounds, one mesh law, campaign path variables'
checks, and the closed loop's reference schedule for runs split anywhere."""

import math
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxsim.campaign.scenarios import make_plan, scenario_inputs
from jaxsim.campaign.spec import CampaignError, parse_spec
from jaxsim.config import load_config
from jaxsim.effects import Active, Effect, Param, register, unregister
from jaxsim.mechanics import bearing_referred_inertia
from jaxsim.model import EffectError, cast_params, effect_params, make_model
from jaxsim.params import Params, as_params, merge
from jaxsim.profiles import profile_params
from jaxsim.simulate import ClosedLoop


def test_params_keep_sections_effects_and_derived_apart():
    model, params = make_model(load_config("test_stand"), effects={"backlash": {"width": 1e-5}})
    assert isinstance(params, Params) and params.dtype == jnp.float64
    assert "feedforward_inertia" not in params["controller"] and "compensator" not in params.sections
    assert set(params.sections) == set(load_config("test_stand").sections)
    # the derived inertia is the bearing-referred inertia of the configuration (jaxsim.mechanics)
    assert float(params.derived.feedforward_inertia) == float(bearing_referred_inertia(model.structure, params))
    assert float(params.derived.compensator["coulomb"]) == 230.0  # configs/test_stand.toml
    assert cast_params(params, jnp.float32).dtype == jnp.float32
    with pytest.raises(TypeError):
        params["friction"] = {}  # variants by replace(), not assignment


def test_merge_and_as_params_give_a_params_back():
    _, params = make_model(load_config("test_stand"))
    lane = merge(params, {"friction": {"coulomb": jnp.asarray(300.0)}, "effects": {}})
    assert isinstance(lane, Params) and float(lane["friction"]["coulomb"]) == 300.0
    assert lane["friction"]["stiction"] is params["friction"]["stiction"] and lane["motor"] is params["motor"]
    assert float(params["friction"]["coulomb"]) == 230.0  # the shared tree is not changed
    back = as_params({**params, "sensors": {**params["sensors"], "encoder_noise": jnp.asarray(0.0)}})
    assert isinstance(back, Params) and float(back["sensors"]["encoder_noise"]) == 0.0
    assert back.derived is params.derived
    leaves_a, tree_a = jax.tree_util.tree_flatten(params)
    leaves_b, tree_b = jax.tree_util.tree_flatten(as_params(dict(params)))
    assert tree_a == tree_b and all(a is b for a, b in zip(leaves_a, leaves_b, strict=True))
    with pytest.raises(TypeError, match="make_model"):
        as_params({"friction": {}})


def test_effect_parameters_outside_their_bounds_are_refused():
    with pytest.raises(EffectError, match=r"friction_asymmetry.*'coulomb' must lie in \[-1, 1\]"):
        effect_params("friction_asymmetry", {"coulomb": 1.5})
    with pytest.raises(EffectError, match=r"must be >= 0"):  # the effect's own check speaks first
        effect_params("friction_scale", {"profile_time": [0.0, 1.0], "profile_factor": [1.0, -0.5]})
    assert Param([0.0, 1.0], "1", "a list default").default == (0.0, 1.0)


class _Gap(Effect):
    name = "test_second_mesh_law"
    summary = "a second mesh law, for the refusal"
    parameters = {"width": Param(0.0, "rad", "play", (0.0, math.inf))}

    def replay_mesh(self, p, mech, mesh):
        return mesh.t_mesh / mesh.k_mesh


def test_two_mesh_laws_are_refused():
    register(_Gap())
    try:
        model, params = make_model(load_config("test_stand"), effects={"backlash": {}, _Gap.name: {}})
        active = Active(model, params)
        assert active.with_hook("replay_mesh") == ("backlash", _Gap.name)
        with pytest.raises(EffectError, match="at most one"):
            active.replay_mesh(None, None)
    finally:
        unregister(_Gap.name)


def test_path_variables_given_twice_or_twice_set_are_refused():
    base = {"config": "micado", "n": 4}
    with pytest.raises(CampaignError, match=r"space.backlash.width is given twice"):
        parse_spec({**base, "space": {"backlash.width": 1e-5, "backlash": {"width": 2e-5}}}, "t.toml")
    with pytest.raises(CampaignError, match="sets position_friction.coulomb_cos as space.position_friction_amplitude_1"):
        parse_spec({**base, "space": {"position_friction_amplitude_1": 0.05, "position_friction.coulomb_cos[2]": 0.1}},
                   "t.toml")
    spec = parse_spec({**base, "space": {"encoder_error.cos[0]": 1e-6, "encoder_error.cos[1]": 2e-6}}, "t.toml")
    assert [a.name for a in spec.space] == ["encoder_error.cos[0]", "encoder_error.cos[1]"]  # two elements: fine


class _Band(Effect):
    name = "test_band"
    summary = "two parameters with a rule between them, for Effect.check on swept scenarios"
    parameters = {"low": Param(0.0, "N m", "lower level"), "high": Param(0.0, "N m", "upper level")}

    def check(self, p):
        return "low must not exceed high" if p["low"] > p["high"] else None


def test_swept_scenarios_pass_through_the_effects_own_check():
    register(_Band())
    try:
        ok = parse_spec({"config": "micado", "n": 8, "space": {
            "test_band.low": {"min": 0.0, "max": 1.0}, "test_band.high": 2.0}}, "t.toml")
        assert _Band.name in make_plan(ok).model.effects
        bad = parse_spec({"config": "micado", "n": 8, "space": {
            "test_band.low": {"min": 0.0, "max": 3.0}, "test_band.high": 2.0}}, "t.toml")
        with pytest.raises(CampaignError, match=r"space.test_band.high, space.test_band.low: scenario \d+: "
                                                r"effect 'test_band': low must not exceed high"):
            make_plan(bad)
    finally:
        unregister(_Band.name)


def test_named_variables_reach_an_effect_a_path_variable_compiles_in():
    spec = parse_spec({"config": "micado", "n": 4, "space": {
        "backlash.width": {"min": 1e-5, "max": 5e-5}, "backlash_contact": {"values": [-1.0, 1.0]},
        "encoder_error.cos[1]": 2e-6}}, "t.toml")
    plan = make_plan(spec)
    assert set(plan.model.effects) == {"backlash", "encoder_error"}
    varying, _, _ = scenario_inputs(plan, np.arange(4))
    np.testing.assert_array_equal(varying["effects"]["backlash"]["width"], plan.design["backlash.width"])
    np.testing.assert_array_equal(varying["effects"]["backlash"]["initial_contact"], plan.design["backlash_contact"])
    np.testing.assert_array_equal(varying["effects"]["encoder_error"]["cos"],
                                  np.tile([0.0, 2e-6, 0.0, 0.0], (4, 1)))


def test_a_run_split_anywhere_follows_one_reference_schedule():
    """Calls of 7, 33 (two whole chunks off the anchors), 7 and 33 ticks against one call of 80: the same
    references and states, to the rounding of the absolute track angle (two call lengths besides the
    whole: three compilations)."""
    model, params = make_model(load_config("micado"), noise=False)
    pp = profile_params("field", dec=-0.5, ha=-0.4)
    key = jax.random.PRNGKey(0)

    @partial(jax.jit, static_argnames=("n",))
    def run(carry, first, n):
        return ClosedLoop(model, params, "field", pp).run(key, carry, first, n, True)

    start = jax.jit(lambda: ClosedLoop(model, params, "field", pp).initial())()
    _, whole = run(start, 0, 80)
    carry, parts, first = start, [], 0
    for n in (7, 33, 7, 33):
        carry, trace = run(carry, first, n)
        parts.append(trace)
        first += n
    split = jax.tree_util.tree_map(lambda *x: np.concatenate(x), *parts)
    np.testing.assert_allclose(split.theta_ref, whole.theta_ref, rtol=0, atol=1e-15)
    np.testing.assert_allclose(split.omega_ref, whole.omega_ref, rtol=1e-9)
    np.testing.assert_allclose(split.instrument_error, whole.instrument_error, rtol=0, atol=1e-15)
    # both are the exact track, interpolated between anchors, to rounding
    exact = jax.vmap(lambda t: ClosedLoop(model, params, "field", pp).reference(t))(jnp.arange(80) * model.dt)
    np.testing.assert_allclose(whole.theta_ref, exact.theta, rtol=0, atol=1e-15)


def test_velocity_gain_scale_scales_both_velocity_gains_and_keeps_the_pi_corner():
    """Oracle: configs/micado.toml's Kv = 6.0e5 N m s/rad and Ki = 6.0e6 N m/rad, times the drawn factor."""
    spec = parse_spec({"config": "micado", "n": 4, "space": {"velocity_gain_scale": {"values": [0.25, 0.5, 2.0]}}},
                      "t.toml")
    plan = make_plan(spec)
    varying, _, _ = scenario_inputs(plan, np.arange(4))
    scale = np.asarray(plan.design["velocity_gain_scale"])
    np.testing.assert_allclose(varying["controller"]["velocity_gain"], 6.0e5 * scale, rtol=1e-12)
    np.testing.assert_allclose(varying["controller"]["velocity_integral_gain"], 6.0e6 * scale, rtol=1e-12)
