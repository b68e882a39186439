"""Every registered effect: bare plant at its defaults, a real change when active; and the
refusal of unknown effects and parameters (python-control `kwargs_test.py` style).

A new effect is picked up automatically: the tests are parametrised over REGISTRY, and an
effect without an entry in ACTIVE fails (it does not skip) until it gets one.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import SHORT_PROFILE, SHORT_TICKS, all_effects_model

from jaxsim import ARCSEC
from jaxsim.config import load_config
from jaxsim.effects import REGISTRY, register
from jaxsim.model import EffectError, effect_params, make_model, parse_effect_spec
from jaxsim.plant import Reference, initial_state, make_integrator, measure
from jaxsim.profiles import profile_params
from jaxsim.simulate import simulate

# One clearly active parameter set per registered effect (magnitudes as in the seed where it has one).
ACTIVE = {
    "position_friction": {"coulomb_cos": [0.3, 0.0, 0.0, 0.1], "stiction_sin": [0.0, 0.2, 0.0, 0.0],
                          "sector_coulomb": [1.0, 1.2, 0.9, 1.0, 1.1, 1.0, 0.8, 1.0]},
    "friction_asymmetry": {"coulomb": 0.2, "stiction": 0.1, "viscous": 0.2},
    "backlash": {"width": 9.7e-5},  # 20 arcsec (seed 6.3.3)
    "mesh_ripple": {"amplitude": [30.0, 10.0], "phase": [0.3, 0.0]},
    "motor_cogging": {"amplitude": [0.02, 0.005]},
    "encoder_error": {"cos": [2.0 * ARCSEC, 0.0, 0.0, 0.5 * ARCSEC], "sin": [0.0, 1.0 * ARCSEC, 0.0, 0.0]},
    "friction_scale": {"factor": 2.0},
    "harmonic_drive_friction": {"coulomb": 0.1, "viscous": 1e-3},
    "transmission_error": {"amplitude": [1.4e-4, 2e-5], "phase": [0.2, 0.0]},  # ~1 arcmin ptv at the HD output
    "random_friction": {"amplitude": 0.2, "correlation_length": 0.01, "seed": 3},
}
N_TICKS = SHORT_TICKS
PROFILE = SHORT_PROFILE
PROFILE_P = profile_params(PROFILE, velocity=0.02, ramp=0.1)
KEY = jax.random.PRNGKey(11)
NAMES = sorted(REGISTRY)


def _active(name):
    if name not in ACTIVE:
        pytest.fail(f"effect '{name}' is registered but tests/test_effects.py has no ACTIVE entry for it: "
                    "add a parameter set that switches it on")
    return ACTIVE[name]


@pytest.fixture(scope="module")
def stand():
    return load_config("test_stand")


@pytest.fixture(scope="module")
def bare_trace(stand):
    model, params = make_model(stand)
    return simulate(model, params, PROFILE, PROFILE_P, KEY, n_ticks=N_TICKS)


@pytest.fixture(scope="module")
def all_effects(stand):
    """A model with every registered effect compiled in (one compilation for all cases):
    an effect is switched on through its parameters only."""
    return all_effects_model(stand)


def _trace(model, params):
    return simulate(model, params, PROFILE, PROFILE_P, KEY, n_ticks=N_TICKS)


def _assert_same(trace, reference, what):
    for field in trace._fields:
        x, y = np.asarray(getattr(trace, field)), np.asarray(getattr(reference, field))
        scale = np.max(np.abs(y))
        np.testing.assert_allclose(x, y, rtol=1e-9, atol=1e-11 * scale, err_msg=f"{what} changed '{field}'")


def test_active_table_names_only_registered_effects():
    stale = sorted(set(ACTIVE) - set(REGISTRY))
    assert not stale, f"ACTIVE names effects that are not registered: {stale}"


def test_effects_at_defaults_leave_the_plant_unchanged(bare_trace, all_effects):
    """All registered effects compiled in, at their defaults: the bare plant's run, to round-off
    (the compiled graph differs, so bitwise equality is not expected)."""
    model, params = all_effects
    assert model.effects == tuple(NAMES)
    _assert_same(_trace(model, params), bare_trace, "the registered effects at their defaults")


@pytest.mark.parametrize("name", NAMES)
def test_active_effect_changes_the_plant(stand, bare_trace, all_effects, name):
    overrides = _active(name)
    model, params = all_effects
    params = dict(params, effects=dict(params["effects"], **{name: effect_params(name, overrides, model.structure)}))
    trace = _trace(model, params)
    assert np.all(np.isfinite(np.asarray(trace.bearing_error)))
    change = np.max(np.abs(np.asarray(trace.bearing_error) - np.asarray(bare_trace.bearing_error)))
    assert change > 1e-2 * ARCSEC, f"{name} with {overrides} moved the bearing by only {change / ARCSEC:.2e} arcsec"


@pytest.mark.parametrize("name", NAMES)
def test_effect_parameters_are_documented(name):
    effect = REGISTRY[name]
    assert effect.name == name
    assert effect.summary.strip()
    defaults = effect.default_params()
    assert set(defaults) == set(effect.parameters)
    for key, spec in effect.parameters.items():
        assert spec.unit.strip() and spec.meaning.strip(), f"{name}.{key} lacks a unit or a meaning"
        assert defaults[key].shape == np.shape(spec.default)
    assert set(_active(name)) <= set(effect.parameters)


def test_encoder_error_reads_its_fourier_series(stand):
    """The band encoder reading is off by sum_k a_k cos(k theta) + b_k sin(k theta) (written here)."""
    cos = np.array([2.0, 0.0, 0.3, 0.5]) * ARCSEC
    sin = np.array([0.0, 1.0, 0.0, -0.2]) * ARCSEC
    bare_model, bare_params = make_model(stand, noise=False)
    model, params = make_model(stand, effects={"encoder_error": {"cos": cos, "sin": sin}}, noise=False)
    params = params.replace(sensors=dict(params["sensors"], encoder_resolution=jnp.asarray(0.0)))
    bare_params = bare_params.replace(sensors=dict(bare_params["sensors"], encoder_resolution=jnp.asarray(0.0)))
    for theta in (0.0, 0.7, -2.0, 4.0):
        ref = Reference(jnp.asarray(theta), jnp.asarray(0.01), jnp.asarray(0.0))
        readings = []
        for m, p in ((bare_model, bare_params), (model, params)):
            meas = measure(m, p, make_integrator(m, p), initial_state(m, p), ref, 0.0, jnp.zeros(2))
            readings.append(float(meas.position_error))
        k = np.arange(1, 5)
        expected = np.sum(cos * np.cos(k * theta) + sin * np.sin(k * theta))
        assert readings[0] == 0.0
        assert -readings[1] == pytest.approx(expected, rel=1e-12, abs=1e-20)


# ------------------------------------------------------------ refusals


def test_unknown_effect_name_is_refused(stand):
    with pytest.raises(EffectError, match=r"unknown effect 'no_such_effect'.*backlash"):
        effect_params("no_such_effect")
    with pytest.raises(EffectError, match="no_such_effect"):
        make_model(stand, effects={"no_such_effect": {}})


@pytest.mark.parametrize("name", NAMES)
def test_unknown_effect_parameter_is_refused(stand, name):
    with pytest.raises(EffectError, match=rf"effect '{name}' has no parameter 'not_a_parameter'"):
        effect_params(name, {"not_a_parameter": 1.0})
    with pytest.raises(EffectError, match="not_a_parameter"):
        make_model(stand, effects={name: {"not_a_parameter": 1.0}})


def test_parameter_shape_is_checked():
    with pytest.raises(EffectError, match="'width' must be a number"):
        effect_params("backlash", {"width": [1e-5, 2e-5]})
    with pytest.raises(EffectError, match="'amplitude' must be a list"):
        effect_params("mesh_ripple", {"amplitude": 3.0})


@pytest.mark.parametrize("name, overrides, message", [
    ("backlash", {"width": -1e-5}, "width must be >= 0"),
    ("friction_scale", {"factor": -1.0}, ">= 0"),
    ("friction_scale", {"profile_time": [0.0, 1.0, 1.0], "profile_factor": [1.0, 2.0, 3.0]}, "strictly increasing"),
    ("friction_scale", {"profile_time": [0.0, 1.0], "profile_factor": [1.0, 2.0, 3.0]}, "same length"),
    ("mesh_ripple", {"amplitude": [1.0, 2.0, 3.0]}, "same length"),
    ("position_friction", {"coulomb_cos": [0.1, 0.0]}, "same length"),
    ("position_friction", {"sector_stiction": [1.0, -0.5]}, ">= 0"),
])
def test_non_physical_effect_parameters_are_refused(name, overrides, message):
    with pytest.raises(EffectError, match=message):
        effect_params(name, overrides)


def test_effect_needing_a_transmission_is_refused_on_direct_drive(write_config):
    direct = write_config(drop=("transmission", "support"))
    with pytest.raises(EffectError, match=r"'backlash' needs a \[transmission\]"):
        make_model(direct, effects={"backlash": {"width": 1e-5}})
    make_model(direct, effects={"mesh_ripple": {}, "encoder_error": {}})  # these need no transmission


def test_registry_refuses_a_duplicate_name():
    before = dict(REGISTRY)
    with pytest.raises(ValueError, match="already registered"):
        register(REGISTRY["backlash"])
    assert REGISTRY == before


def test_parse_effect_spec():
    assert parse_effect_spec("backlash") == ("backlash", {})
    assert parse_effect_spec("backlash:width=9.7e-5") == ("backlash", {"width": 9.7e-5})
    name, overrides = parse_effect_spec("position_friction:coulomb_cos=[0.1 0 0 0.2],stiction_sin=[0, 0.3, 0, 0]")
    assert name == "position_friction"
    assert overrides == {"coulomb_cos": [0.1, 0.0, 0.0, 0.2], "stiction_sin": [0.0, 0.3, 0.0, 0.0]}
    p = effect_params(name, overrides)
    np.testing.assert_array_equal(np.asarray(p["coulomb_cos"]), [0.1, 0.0, 0.0, 0.2])
    assert math.isclose(float(effect_params(*parse_effect_spec("friction_scale:factor=4"))["factor"]), 4.0)


@pytest.mark.parametrize("spec, message", [
    ("backlash:width", "expected key=value, got 'width'"),
    ("backlash:width=wide", "'width' has a non-numeric value 'wide'"),
    ("position_friction:coulomb_cos=[0.1 x]", "'coulomb_cos' has a non-numeric value"),
])
def test_parse_effect_spec_refuses_malformed_specs(spec, message):
    with pytest.raises(EffectError, match=message):
        parse_effect_spec(spec)


def test_parsed_spec_with_a_misspelt_parameter_is_refused():
    with pytest.raises(EffectError, match="has no parameter 'widht'.*width"):
        effect_params(*parse_effect_spec("backlash:widht=1e-5"))
