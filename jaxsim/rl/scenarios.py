"""Scenario sets for the environment and the comparison, drawn from the campaign scenario space.

A `ScenarioSet` is a campaign plan (`jaxsim.campaign.scenarios.make_plan`: the Sobol design over
declination, hour angle and friction perturbations of a campaign spec, the analytic zenith and
altitude checks, one sensor-noise key per scenario) plus the per-lane inputs of the scenarios it
may simulate. Training draws from the plan of the spec with seed TRAIN_SEED; the comparison
(`derot compensators`) runs the plan with seed HELD_OUT_SEED (the default sky sweep's own seed):
a different Sobol scrambling and different noise keys, so no training scenario is evaluated.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from ..campaign.spec import VARIABLES, CampaignSpec, check_spec, load_spec, parse_spec
from .core import Constants, Scenario

TRAIN_SEED = 1  # campaign seed of the training scenarios (Sobol scrambling + noise keys)
TRAIN_SCENARIOS = 4096  # training scenarios drawn from
HELD_OUT_SEED = 0  # campaign seed of the held-out scenarios (the default sky sweep's)
# The environment's default scenario space: the sky and the friction draws of the campaign's base distribution
# before issue 13 widened it (friction factor 1-4, drifts and steps, slews, graduation errors), which the
# learned compensators were trained and compared on; their hard regimes are issue 17's.
ENV_SPACE = {
    "dec": {"min": -80.0, "max": 20.0}, "ha": {"min": -3.0, "max": 3.0},
    "coulomb_scale": {"min": 0.8, "max": 1.2}, "stiction_scale": {"min": 0.8, "max": 1.2},
    "position_friction_amplitude_1": {"min": 0.0, "max": 0.1}, "position_friction_phase_1": {"min": 0.0, "max": 360.0},
    "position_friction_amplitude_4": {"min": 0.0, "max": 0.1}, "position_friction_phase_4": {"min": 0.0, "max": 360.0},
    "backlash_width": {"min": 0.0, "max": 20.0}, "pointing_error": {"min": -1.0, "max": 1.0},
    "start_delay": {"min": 0.0, "max": 1.0},
}


def training_spec(campaign: str | Path | CampaignSpec | None = None, seed: int = TRAIN_SEED,
                  n: int = TRAIN_SCENARIOS, compensation: str | None = None) -> CampaignSpec:
    """The campaign spec (default: the sky sweep over ENV_SPACE) with the given seed and size (and compensation),
    sampled plainly (Sobol: a stratified campaign's base distribution, without its strata and margins)."""
    if campaign is None:
        spec = parse_spec({"name": "sky-sweep", "config": "micado", "sampling": "sobol", "space": ENV_SPACE},
                          "the environment's default scenario space")
    else:
        spec = campaign if isinstance(campaign, CampaignSpec) else load_spec(campaign)
    kw = {"seed": int(seed), "n": int(n), "sampling": "sobol" if spec.sampling == "stratified" else spec.sampling,
          "strata": (), "margin_worst": 0, "margin_regular": 0}
    if compensation is not None:
        kw["compensation"] = compensation
    return check_spec(dataclasses.replace(spec, **kw), "scenario set")


class ScenarioSet:
    """The scenarios of one campaign spec that are simulated (not flagged for the zenith/altitude limits)."""

    def __init__(self, spec: CampaignSpec):
        from ..campaign.scenarios import make_plan, profile_constants

        self.spec = spec
        self.plan = make_plan(spec)
        self.ids = np.nonzero(self.plan.simulate)[0]
        if not len(self.ids):
            raise ValueError(f"{spec.source}: no scenario of the space can be simulated")
        self.model = self.plan.model
        self.constants = Constants(self.plan.params, profile_constants(spec))

    def __len__(self) -> int:
        return len(self.ids)

    def inputs(self, ids, overrides: dict | None = None) -> Scenario:
        """Batched inputs (numpy leaves, leading axis len(ids)) of plan rows `ids`.

        `overrides` {variable: value} (campaign units, jaxsim.campaign.spec.VARIABLES) replace those
        variables of every row; the noise keys stay those of the rows."""
        from ..campaign.scenarios import scenario_inputs

        ids = np.atleast_1d(np.asarray(ids, np.int64))
        if ids.min() < 0 or ids.max() >= self.plan.n:
            raise ValueError(f"scenario index out of range [0, {self.plan.n})")
        plan = self.plan
        if overrides:
            design = {k: v.copy() for k, v in plan.design.items()}
            for name, value in overrides.items():
                if name not in VARIABLES:
                    raise ValueError(f"unknown scenario variable '{name}' (known: {', '.join(VARIABLES)})")
                var = VARIABLES[name]
                value = float(value)
                if not var.lower <= value <= var.upper:
                    raise ValueError(f"{name} = {value} {var.unit} outside [{var.lower}, {var.upper}]")
                design[name][ids] = value
            plan = dataclasses.replace(plan, design=design)
        varying, profile, keys = scenario_inputs(plan, ids)
        return Scenario(varying, profile, keys)
