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
TRAIN_SCENARIOS = 4096  # training scenarios drawn from (spread evenly over the regimes)
HELD_OUT_SEED = 0  # campaign seed of the held-out scenarios (the default sky sweep's)

# The environment's default scenario space (issue 17): the sky and friction the classical controller meets,
# widened towards where it struggles, and friction that the LuGre compensator's nominal model does not know
# (the friction factor up to x4.8, drifts and steps, angle harmonics, a random fine-scale field over the
# raceway angle). Its regimes (REGIMES) sample the hard cases densely, each scenario in the first that holds.
ENV_SPACE = {
    "dec": {"min": -80.0, "max": 20.0}, "ha": {"min": -3.0, "max": 3.0},
    "coulomb_scale": {"min": 0.8, "max": 1.2}, "stiction_scale": {"min": 0.8, "max": 1.2},
    "friction_factor": {"min": 1.0, "max": 4.8},  # the seed's test stand went to 4x; issue 17's x4.8
    "friction_drift": {"min": -0.3, "max": 0.3},  # over the exposure (assumption)
    "friction_step": {"values": [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.5, 1.0, -0.3, -0.5]},  # mid-exposure (assumption)
    "position_friction_amplitude_1": {"min": 0.0, "max": 0.1}, "position_friction_phase_1": {"min": 0.0, "max": 360.0},
    "position_friction_amplitude_4": {"min": 0.0, "max": 0.1}, "position_friction_phase_4": {"min": 0.0, "max": 360.0},
    "random_friction.amplitude": {"min": 0.0, "max": 0.1},  # rms of the fine-scale level variation (assumption)
    "random_friction.correlation_length": {"min": 0.0031, "max": 0.03},  # rad (the table resolves 3.1e-3)
    "random_friction.seed": {"min": 0.0, "max": 1.0e6},  # a realisation per scenario
    "velocity_gain_scale": {"values": [0.2, 0.25, 0.3, 0.35] + [1.0] * 12},  # the stick_slip regime's draws
    "backlash_width": {"min": 0.0, "max": 20.0}, "anti_backlash": {"values": [0.0, 1.0]},
    "pointing_error": {"min": -1.0, "max": 1.0}, "start_delay": {"min": 0.0, "max": 1.0},
}
# name, where (campaign strata conditions over the episode's track), meaning. The last takes the rest.
REGIMES: tuple[tuple[str, dict, str], ...] = (
    ("stick_slip", {"velocity_gain_scale": {"max": 0.5}},
     "velocity gains x0.2-0.35, near the steepest Stribeck slope (Kv = 3.3 x (Fs - Fc) / vs nominal)"),
    ("near_zenith", {"min_zenith_distance": {"min": 1.5, "max": 4.0}}, "transits 1.5-4 deg from the zenith"),
    ("rate_reversal", {"min_abs_field_rate": {"max": 1e-5}},
     "the field rate reverses (or falls below 1e-5 rad/s) in the exposure: the support twist reverses"),
    ("friction_change", {"friction_change": {"min": 0.25}}, "the friction steps or drifts by >= 25 % in the exposure"),
    ("easy_sky", {}, "the rest of the space"),
)
MAX_POOL = 2**20  # candidates a stratified scenario set may draw to fill its regimes
ENV_PRE_ROLL = 10.0  # s: the campaign's, so that the environment's exposure is judged as a campaign's


def regime_names(spec: CampaignSpec) -> list[str]:
    """The regimes (strata) of a scenario-set spec; one, "all", without strata."""
    return [st.name for st in spec.strata] or ["all"]


def training_spec(campaign: str | Path | CampaignSpec | None = None, seed: int = TRAIN_SEED,
                  n: int = TRAIN_SCENARIOS, compensation: str | None = None, pre_roll: float | None = None,
                  exposure: float | None = None) -> CampaignSpec:
    """The scenario-set spec: by default ENV_SPACE stratified into REGIMES (n spread evenly over them), else
    the campaign's (a stratified campaign keeps its strata, n spread evenly; margins off), with the given
    seed, size, compensation and the exposure window (s) over which the regimes' conditions are taken."""
    if campaign is None:
        per = max(1, -(-int(n) // len(REGIMES)))
        strata = [{"name": name, "n": per, **({"where": where} if where else {})} for name, where, _ in REGIMES]
        spec = parse_spec({"name": "env-regimes", "config": "micado", "sampling": "stratified", "space": ENV_SPACE,
                           "strata": strata, "pool": 65536, "pre_roll": ENV_PRE_ROLL if pre_roll is None else pre_roll,
                           "exposure": 120.0 if exposure is None else exposure},
                          "the environment's default scenario space")
    else:
        spec = campaign if isinstance(campaign, CampaignSpec) else load_spec(campaign)
    kw = {"seed": int(seed), "margin_worst": 0, "margin_regular": 0}
    if pre_roll is not None:
        kw["pre_roll"] = float(pre_roll)
    if exposure is not None:
        kw["exposure"] = float(exposure)
    if spec.sampling == "stratified":
        per = max(1, -(-int(n) // len(spec.strata)))
        kw["strata"] = tuple(dataclasses.replace(st, n=per) for st in spec.strata)
        kw["n"] = per * len(spec.strata)
    else:
        kw["n"] = int(n)
    if compensation is not None:
        kw["compensation"] = compensation
    return check_spec(dataclasses.replace(spec, **kw), "scenario set")


def exact_compensator(plan, varying: dict) -> dict:
    """The LuGre compensator's friction set to each scenario's own LuGre levels (the oracle bound): the
    configuration's curve with the scenario's Fc, Fs, Fv, times its friction factor (effect friction_scale).
    What it does not know: the angle harmonics, the random fine-scale field, the drift and the step."""
    comp = dict(plan.params["derived"].compensator)
    fr = varying["friction"]
    factor = np.asarray(varying["effects"].get("friction_scale", {}).get("factor", 1.0), np.float64)
    lanes = len(np.atleast_1d(fr["coulomb"]))
    out = {k: np.broadcast_to(np.asarray(v, np.float64), (lanes,) + np.shape(v)).copy() for k, v in comp.items()}
    for k in ("coulomb", "stiction", "viscous"):
        out[k] = np.asarray(fr[k], np.float64) * factor
    return out


class ScenarioSet:
    """The scenarios of one campaign spec that are simulated (not flagged for the zenith/altitude limits)."""

    def __init__(self, spec: CampaignSpec):
        from ..campaign.runner import campaign_model
        from ..campaign.scenarios import make_plan, profile_constants
        from ..campaign.spec import CampaignError
        from ..specialise import leaf_paths

        while True:  # a stratified set's pool grows until its rarest regime fills (short windows: near_zenith)
            try:
                self.plan = make_plan(spec)
                break
            except CampaignError as exc:
                if spec.sampling != "stratified" or "raise pool" not in str(exc) or spec.pool >= MAX_POOL:
                    raise
                spec = dataclasses.replace(spec, pool=min(MAX_POOL, 4 * spec.pool))
        self.spec = spec
        self.ids = np.nonzero(self.plan.simulate)[0]
        if not len(self.ids):
            raise ValueError(f"{spec.source}: no scenario of the space can be simulated")
        self.constants = Constants(self.plan.params, profile_constants(spec))
        # The campaign's tick (spec.tick: the shared parameters that pay compiled in, jaxsim.specialise), less
        # the compensator's levels, which `inputs(exact=True)` makes per scenario.
        varying = [*leaf_paths(self.inputs(self.ids[:1]).varying), ("derived", "compensator")]
        self.model = campaign_model(self.plan, varying)

    def __len__(self) -> int:
        return len(self.ids)

    def regime(self, ids) -> np.ndarray:
        """The regime (stratum) name of plan rows `ids`."""
        names = np.array(regime_names(self.spec), dtype=object)
        return names[np.asarray(self.plan.stratum)[np.atleast_1d(ids)]]

    def inputs(self, ids, overrides: dict | None = None, exact: bool = False) -> Scenario:
        """Batched inputs (numpy leaves, leading axis len(ids)) of plan rows `ids`.

        `overrides` {variable: value} (campaign units, jaxsim.campaign.spec.VARIABLES) replace those
        variables of every row; the noise keys stay those of the rows. `exact`: the LuGre compensator
        takes each scenario's own levels (`exact_compensator`, the oracle bound)."""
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
        if exact:
            varying = {**varying, "derived": {"compensator": exact_compensator(plan, varying)}}
        return Scenario(varying, profile, keys)
