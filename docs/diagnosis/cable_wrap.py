"""A cable wrap: the instrument's cables coiled around the axis act as a spring about the angle where
they hang relaxed. Not a derot effect; the tutorial in docs/diagnosis.md writes it, and
`derot fit ... --effect-file docs/diagnosis/cable_wrap.py --add cable_wrap` fits it."""

import math

from jaxsim.effects import Effect, Param, register


class CableWrap(Effect):
    name = "cable_wrap"
    summary = "cable-wrap torque -k (theta - theta_0) on the instrument"
    parameters = {
        "stiffness": Param(0.0, "N m/rad", "torsional stiffness k of the wrap, at the bearing", (0.0, math.inf)),
        "relaxed_angle": Param(0.0, "rad", "bearing angle theta_0 where the wrap carries no torque"),
    }

    def force(self, p, ctx, params, mech):  # generalised force on the bodies: a torque on the gear wheel
        return -p["stiffness"] * (ctx.theta_gear - p["relaxed_angle"]) * mech.gear


register(CableWrap())
