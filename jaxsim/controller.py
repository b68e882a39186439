"""The classical cascaded controller (physics.md §6, seed 4.3.5 Fig. 57), discrete.

At each period T:

    position loop  (band encoder):  w_cmd = ff_v w_ref + Kp e + Ki_p int e      e = theta_ref - theta_enc
    velocity loop  (motor encoder): T_b = Kv (w_cmd - w_m) + Ki_v int (w_cmd - w_m)
                                          + ff_T J_ff alpha_ref + T_comp
    torque command:                 tau_cmd = sat(T_b / N, tau_max)

All gains are referred to the bearing (the velocity loop's motor-side gains are
Kv/N^2, Ki_v/N^2); w_m is the motor-encoder velocity (backward difference) divided
by N. Anti-windup by conditional integration: an integrator is frozen while the
torque is saturated and its error would push further into saturation. T_comp is
the optional model-based friction compensation (Olsson et al. 1998): the nominal
LuGre model driven by the reference velocity, its bristle state integrated here.
The torque loop itself (current loop) is the motor's first-order lag in the plant.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp

from .friction import BristleStep
from .params import as_params
from .plant import Measurement, Reference


class ControllerState(NamedTuple):
    integral_velocity: jnp.ndarray  # N m (bearing), integral term of the velocity loop
    integral_position: jnp.ndarray  # rad, integral of the position error
    motor_offset: jnp.ndarray  # previous motor-encoder offset, rad (motor shaft)
    omega_ref: jnp.ndarray  # previous reference velocity, rad/s
    z_hat: jnp.ndarray  # compensator bristle state, rad


def initial_controller_state(params: dict, ref: Reference) -> ControllerState:
    zero = jnp.zeros((), as_params(params).dtype)
    return ControllerState(zero, zero, zero, jnp.asarray(ref.omega, zero.dtype), zero)


def controller_step(model, params: dict, cstate: ControllerState, meas: Measurement, ref: Reference, ratio,
                    tau_extra=None):
    """One controller period. Returns (new state, saturated motor torque command in N m).

    `tau_extra` (N m at the motor shaft) is an external compensation torque added to the
    torque command before saturation (None: none) — the action of a learned compensator (envs/)."""
    c, derived = params["controller"], params["derived"]
    T = model.dt
    e = meas.position_error
    # Motor-encoder velocity, bearing-referred: the backward difference of N theta_ref
    # over the period is N times the mean reference velocity (to O(T^2)).
    omega_meas = 0.5 * (ref.omega + cstate.omega_ref) + (meas.motor_offset - cstate.motor_offset) / (ratio * T)
    omega_cmd = (c["velocity_feedforward"] * ref.omega + c["position_gain"] * e
                 + c["position_integral_gain"] * cstate.integral_position)
    ev = omega_cmd - omega_meas
    inertia = derived.feedforward_inertia
    torque = c["velocity_gain"] * ev + cstate.integral_velocity + c["torque_feedforward"] * inertia * ref.alpha
    z_hat = cstate.z_hat
    if model.compensation == "lugre":
        bristle = BristleStep(derived.compensator, cstate.z_hat, ref.omega, T)
        torque = torque + bristle.mean_torque(ref.omega)
        z_hat = bristle.next_z(ref.omega)
    if tau_extra is not None:
        torque = torque + tau_extra * ratio
    limit = params["motor"]["torque_max"] * ratio
    saturated = jnp.abs(torque) >= limit
    pushing = jnp.sign(ev) == jnp.sign(torque)
    hold = saturated & pushing
    integral_velocity = cstate.integral_velocity + jnp.where(hold, 0.0, c["velocity_integral_gain"] * ev * T)
    integral_position = cstate.integral_position + jnp.where(hold, 0.0, e * T)
    tau_cmd = jnp.clip(torque, -limit, limit) / ratio
    new = ControllerState(integral_velocity, integral_position, meas.motor_offset, jnp.asarray(ref.omega, e.dtype), z_hat)
    return new, tau_cmd
