"""Cross-check of two implementations of the closed-loop tick: jaxsim (JAX, vmap + scan)
against jaxsim.numpy_reference (plain numpy, vectorised and scalar loop), same noise.

Short runs of the full loop (quantised encoders, noise, controller, 4 substeps): the
running statistics and per-tick signals agree to ~1e-9 relative (in practice ~1e-13).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxsim import numpy_reference as nr
from jaxsim.config import load_config
from jaxsim.model import make_model
from jaxsim.profiles import profile_params
from jaxsim.simulate import initial_carry, run_ticks, tick_noise

N_TICKS = 300
RTOL = 1e-9
FIELDS = ("sum_error", "sum_error2", "max_error", "min_error", "max_abs_instrument_error", "max_abs_torque")

# Three scenarios per profile that differ in the profile parameters (the batch axis).
CASES = {
    "sine-velocity": [dict(velocity=v, period=2.0) for v in (0.01, 0.03, 0.0524)],
    "reversal": [dict(amplitude=a, period=0.5, phase=ph) for a, ph in ((1e-4, 0.0), (1e-3, -1.5707963), (1e-2, 0.3))],
    "chirp": [dict(f0=f, duration=1.0) for f in (1.0, 5.0, 10.0)],
    "constant": [dict(velocity=v, ramp=0.1) for v in (-0.01, 0.002, 0.02)],
}


def _noise(model, keys, n_ticks):
    """The standard normals jaxsim draws per tick, as (n_ticks, B, 2)."""
    ks = jnp.arange(n_ticks)
    per = jax.vmap(lambda key: jax.vmap(lambda k: tick_noise(model, key, k, jnp.float64))(ks))(keys)
    return np.asarray(per).transpose(1, 0, 2)


def _run_both(model, params, profile, cases, n_ticks=N_TICKS):
    pp = {k: jnp.asarray([c.get(k, v) for c in cases]) for k, v in profile_params(profile).items()}
    keys = jax.random.split(jax.random.PRNGKey(7), len(cases))

    def one(p, key):  # one compile for the Trace and the Summary (== simulate(record=False))
        carry, trace = run_ticks(model, params, profile, p, key, initial_carry(model, params, profile, p), 0,
                                 n_ticks, True)
        return trace, carry.summary

    trace, summary = jax.jit(jax.vmap(one))(pp, keys)
    noise = _noise(model, keys, n_ticks)
    out = nr.run_vectorised(model, params, profile, {k: np.asarray(v) for k, v in pp.items()}, n_ticks,
                            noise=noise, record=True)
    return pp, noise, trace, summary, out


def _close(got, want, rtol=RTOL):
    got, want = np.asarray(got, float), np.asarray(want, float)
    np.testing.assert_allclose(got, want, rtol=rtol, atol=rtol * (np.max(np.abs(want)) + 1e-300))


@pytest.mark.parametrize("profile", sorted(CASES))
def test_vectorised_numpy_matches_jax(profile):
    model, params = make_model(load_config("test_stand"))
    pp, noise, trace, summary, out = _run_both(model, params, profile, CASES[profile])
    for field in FIELDS:
        _close(out[field], getattr(summary, field))
    assert np.all(out["n"] == N_TICKS) and np.all(out["finite"]) and bool(jnp.all(summary.finite))
    # Per tick, not only the statistics (the arrays are (ticks, B) in numpy, (B, ticks) in JAX).
    _close(out["encoder_error"].T, trace.encoder_error)
    _close(out["bearing_error"].T, trace.bearing_error)
    _close(out["tau_command"].T, trace.tau_command)
    _close(out["friction"].T, trace.friction)
    # The loop is not trivially zero: the reference moves and the error is arcsec-level.
    assert float(jnp.max(jnp.abs(trace.encoder_error))) > 1e-9


@pytest.mark.parametrize("compensation", ["none", "lugre"])
def test_scalar_loop_matches_jax(compensation):
    model, params = make_model(load_config("test_stand"), compensation=compensation)
    cases = CASES["sine-velocity"][1:2]
    pp, noise, _, summary, out = _run_both(model, params, "sine-velocity", cases)
    loop = nr.run_loop(model, params, "sine-velocity", {k: float(v[0]) for k, v in pp.items()}, N_TICKS,
                       noise=noise[:, 0, :])
    for field in FIELDS:
        _close(loop[field], getattr(summary, field)[0])
        _close(out[field], getattr(summary, field))
    assert loop["n"] == N_TICKS and loop["finite"]


@pytest.mark.parametrize("drop", [("support",), ("transmission", "support")])
def test_other_structures_and_no_noise(write_config, drop):
    """2-DOF and 1-DOF drive trains, noise off, 2 substeps: the structure-generic code paths."""
    model, params = make_model(write_config(drop=drop), noise=False, substeps=2)
    cases = CASES["sine-velocity"]
    pp, _, trace, summary, out = _run_both(model, params, "sine-velocity", cases, n_ticks=200)
    for field in FIELDS:
        _close(out[field], getattr(summary, field))
    loop = nr.run_loop(model, params, "sine-velocity", {k: float(v[2]) for k, v in pp.items()}, 200)
    _close(loop["sum_error2"], summary.sum_error2[2])


def test_refuses_what_it_does_not_implement():
    model, params = make_model(load_config("test_stand"), effects={"backlash": {"width": 1e-5}})
    with pytest.raises(NotImplementedError, match="effects"):
        nr.prepare(model, params)
    model, params = make_model(load_config("test_stand"))
    with pytest.raises(NotImplementedError, match="profile"):
        nr.run_vectorised(model, params, "field", profile_params("field"), 3, rng=np.random.default_rng(0))
    with pytest.raises(ValueError, match="noise"):
        nr.run_vectorised(model, params, "reversal", profile_params("reversal"), 3)
