"""Which channels a set of runs allows, and why the others are skipped (no JAX: the commands check
their input with it before any work starts).

Only `t` and `theta` are required by the measurement format; each channel needs more:

    torque     tau_motor                                  (per run)
    kinematic  tau_motor, theta_motor, a transmission     (theta_motor in every run: the replay's
                                                           motor side is one static structure)
    tracking   theta_ref                                  (per run)

A channel is formed from the runs that allow it; `skipped` says, for each channel left out of some
or all runs, why, naming the runs (and the runs it is formed from, where there are any).
"""

from __future__ import annotations

import dataclasses

from jaxsim.measurement import MeasurementError

CHANNELS = ("torque", "kinematic", "tracking")


class ChannelError(MeasurementError):
    """Runs whose columns allow no channel for what was asked (printed as one line, exit status 2)."""


@dataclasses.dataclass
class ChannelPlan:
    runs: dict[str, list[int]]  # channel -> indices of the runs it is formed from (channels formed only)
    skipped: dict[str, str]  # channel -> why it is left out (of some or all runs)
    names: list[str]
    tracking_off: bool = False  # theta_ref in some run, but the tracking channel not asked for

    def formed(self) -> list[str]:
        return [ch for ch in CHANNELS if self.runs.get(ch)]

    def missing(self) -> str:
        """What the runs lack for any channel, and how to mend it (the one-line error)."""
        which = ", ".join(self.names) if len(self.names) <= 3 else f"the {len(self.names)} runs"
        if self.tracking_off:
            return (f"no channel can be formed from {which} with --no-tracking: no tau_motor column (torque "
                    "channel) in any run; drop --no-tracking to use theta_ref (tracking channel), or add tau_motor")
        return (f"no channel can be formed from {which}: no tau_motor column (torque channel) and no theta_ref "
                "column (tracking channel) in any run; add one of them (shared/spec/measurement-format.md)")


def prepared_columns(prep) -> set[str]:
    """The optional columns a prepared run (`signals.Prepared`) has."""
    return {c for c, v in (("tau_motor", prep.tau), ("theta_motor", prep.theta_motor), ("theta_ref", prep.theta_ref))
            if v is not None}


def _runs(names: list[str], indices) -> str:
    listed = [names[i] for i in indices]
    return ("run " if len(listed) == 1 else "runs ") + ", ".join(listed)


def _reason(names: list[str], missing: list[int], column: str, formed: list[int]) -> str:
    text = f"no {column} column in {_runs(names, missing)}"
    if formed:
        text += f"; formed from {_runs(names, formed)}"
    return text


def plan_channels(columns: list, names: list[str], config_name: str, has_transmission: bool,
                  tracking: bool = True) -> ChannelPlan:
    """The channels runs with these `columns` (per run, anything supporting `in`) allow under a
    configuration with or without a transmission; `tracking` False: the tracking channel not asked for."""
    n = len(columns)
    runs: dict[str, list[int]] = {}
    skipped: dict[str, str] = {}
    with_tau = [i for i in range(n) if "tau_motor" in columns[i]]
    without_tau = [i for i in range(n) if i not in with_tau]
    runs["torque"] = with_tau
    if without_tau:
        skipped["torque"] = _reason(names, without_tau, "tau_motor", with_tau)

    no_motor = [i for i in range(n) if "theta_motor" not in columns[i]]
    if not has_transmission:
        skipped["kinematic"] = f"configuration {config_name} has no transmission (motor and bearing move as one body)"
    elif no_motor:
        skipped["kinematic"] = f"no theta_motor column in {_runs(names, no_motor)}" + \
            (" (the kinematic channel needs the motor encoder in every run)" if len(no_motor) < n else "")
    else:
        runs["kinematic"] = with_tau
        if without_tau:
            skipped["kinematic"] = _reason(names, without_tau, "tau_motor", with_tau)

    with_ref = [i for i in range(n) if "theta_ref" in columns[i]]
    if not tracking:
        runs["tracking"] = []
        skipped["tracking"] = "not asked for (--no-tracking)"
    else:
        runs["tracking"] = with_ref
        if len(with_ref) < n:
            skipped["tracking"] = _reason(names, [i for i in range(n) if i not in with_ref], "theta_ref", with_ref)
    return ChannelPlan({ch: r for ch, r in runs.items() if r}, skipped, list(names),
                       tracking_off=not tracking and bool(with_ref))
