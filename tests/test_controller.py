"""The discrete cascade: its control law, saturation and anti-windup, compensation."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxsim import ARCSEC
from jaxsim.config import load_config
from jaxsim.controller import ControllerState, controller_step
from jaxsim.model import make_model
from jaxsim.plant import Measurement, Reference
from jaxsim.profiles import profile_params
from jaxsim.simulate import simulate


def _setup():
    model, params = make_model(load_config("test_stand"))
    c = {k: float(v) for k, v in params["controller"].items()}
    return model, params, c


def _state(integral_velocity=0.0):
    z = jnp.asarray(0.0)
    return ControllerState(jnp.asarray(integral_velocity), z, z, jnp.asarray(0.01), z)


def test_control_law_written_out():
    model, params, c = _setup()
    N = 160 * 148 / 12
    T = model.dt
    e, offset = 2e-6, 3e-4  # rad position error, rad motor-encoder offset since the last tick
    ref = Reference(jnp.asarray(0.3), jnp.asarray(0.01), jnp.asarray(1e-4))
    new, tau = controller_step(model, params, _state(50.0), Measurement(jnp.asarray(e), jnp.asarray(offset),
                                                                         jnp.asarray(0.0)), ref, jnp.asarray(N))
    omega_meas = 0.01 + offset / (N * T)  # bearing-referred motor-encoder velocity
    ev = (c["velocity_feedforward"] * 0.01 + c["position_gain"] * e) - omega_meas
    torque = (c["velocity_gain"] * ev + 50.0
              + c["torque_feedforward"] * float(params.derived.feedforward_inertia) * 1e-4)
    assert float(tau) == pytest.approx(torque / N, rel=1e-12)
    assert float(new.integral_velocity) == pytest.approx(50.0 + c["velocity_integral_gain"] * ev * T, rel=1e-12)


def test_saturation_and_conditional_integration():
    model, params, c = _setup()
    N = jnp.asarray(160 * 148 / 12)
    ref = Reference(jnp.asarray(0.0), jnp.asarray(0.0), jnp.asarray(0.0))
    big = Measurement(jnp.asarray(1e-2), jnp.asarray(0.0), jnp.asarray(0.0))  # 2000 arcsec behind
    new, tau = controller_step(model, params, _state(), big, ref, N)
    assert float(tau) == pytest.approx(float(params["motor"]["torque_max"]))  # clipped at +torque_max
    assert float(new.integral_velocity) == 0.0  # saturated and pushing further: integrator frozen
    back = Measurement(jnp.asarray(-1e-2), jnp.asarray(0.0), jnp.asarray(0.0))
    state = _state(integral_velocity=1e6)  # saturated positive, error now pulls back: integrate
    new, tau = controller_step(model, params, state, back, ref, N)
    assert float(new.integral_velocity) < 1e6


def test_torque_never_exceeds_the_motor_limit_in_closed_loop():
    model, params = make_model(load_config("test_stand"))
    params = {**params, "motor": {**params["motor"], "torque_max": jnp.asarray(0.2)}}  # below breakaway x2
    tr = simulate(model, params, "sine-velocity", profile_params("sine-velocity", velocity=0.05, period=20.0),
                  jax.random.PRNGKey(0), 8000)
    assert float(jnp.max(jnp.abs(tr.tau_command))) <= 0.2 + 1e-12
    assert float(jnp.max(jnp.abs(tr.tau_command))) == pytest.approx(0.2)  # it does saturate


def test_lugre_compensation_reduces_reversal_errors():
    """Model-based compensation (Olsson et al. 1998) with the true nominal model: the
    stick-slip error at velocity reversals drops (measured 5.5 -> 0.9 arcsec rms)."""
    rms = {}
    for comp in ("none", "lugre"):
        model, params = make_model(load_config("test_stand"), compensation=comp)
        tr = simulate(model, params, "reversal", profile_params("reversal", amplitude=0.005, period=10.0),
                      jax.random.PRNGKey(0), 20_000)
        e = np.asarray(tr.encoder_error)[6000:] / ARCSEC
        rms[comp] = float(np.sqrt(np.mean(e**2)))
    assert rms["lugre"] < rms["none"] / 3, rms
