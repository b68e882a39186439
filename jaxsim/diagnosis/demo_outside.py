"""Effects the library does not define, hidden by `derot demo-data` to rehearse what `diagnose` says
when none of its effects is the answer (docs/diagnosis.md, "An effect outside the library").

They are registered only while the demo simulates them (`outside`), never in `jaxsim.effects.REGISTRY`
otherwise: the diagnosis must not know them. A user who wants one writes it in an effect file of their
own (`--effect-file`), as the tutorial does.
"""

from __future__ import annotations

import contextlib
import math

import jax.numpy as jnp

from jaxsim.effects import REGISTRY, Effect, Param, register, unregister


class CableWrap(Effect):
    """The torque of a cable wrap (the instrument's cables and hoses coiled around the axis): a spring
    about the angle where it is relaxed, the same in both directions."""

    name = "demo_cable_wrap"
    summary = "cable-wrap torque -k (theta - theta_0) on the instrument (not a library effect)"
    parameters = {
        "stiffness": Param(0.0, "N m/rad", "torsional stiffness k of the wrap at the bearing", (0.0, math.inf)),
        "relaxed_angle": Param(0.0, "rad", "bearing angle theta_0 at which the wrap carries no torque"),
    }

    def force(self, p, ctx, params, mech):
        return -p["stiffness"] * (ctx.theta_gear - p["relaxed_angle"]) * mech.gear


DRAG_SIGN_VELOCITY = 1e-3  # rad/s: the drag's sign smoothed over a tenth of the demo's slowest runs (0.01 rad/s)


class ThermalDrift(Effect):
    """A drag torque that follows a temperature settling after the drive starts: A (1 - exp(-t / tau)),
    against the motion (a lubricant warming up or a heater near a seal)."""

    name = "demo_thermal_drift"
    summary = "drag that settles in time, A (1 - exp(-t/tau)) sign(v) (not a library effect)"
    parameters = {
        "amplitude": Param(0.0, "N m", "settled drag torque at the bearing", (0.0, math.inf)),
        "time_constant": Param(10.0, "s", "thermal time constant tau", (1e-3, math.inf)),
    }

    def force(self, p, ctx, params, mech):
        level = p["amplitude"] * (1.0 - jnp.exp(-ctx.t / p["time_constant"]))
        return -level * jnp.tanh(ctx.v / DRAG_SIGN_VELOCITY) * mech.gear


OUTSIDE = {e.name: e for e in (CableWrap(), ThermalDrift())}
# Hidden magnitudes: clear of the torque noise (about 10 N m at the bearing) on every run.
OUTSIDE_HIDDEN = {
    "demo_cable_wrap": {"stiffness": 12.0, "relaxed_angle": 0.3},
    "demo_thermal_drift": {"amplitude": 40.0, "time_constant": 8.0},
}


@contextlib.contextmanager
def outside(names):
    """The outside effects among `names` registered for the duration (unregistered after, however it ends)."""
    added = [register(OUTSIDE[n]) for n in names if n in OUTSIDE and n not in REGISTRY]
    try:
        yield
    finally:
        for e in added:
            unregister(e.name)
