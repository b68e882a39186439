"""Beyond the library: an effect the library does not define is reported unexplained with the right
signature, and fitted from a file the user writes; a true library effect of a form the demo data do not
use is fitted home. Oracles: the generator's truth (jaxsim.diagnosis.demo, demo_outside)."""

import math
from pathlib import Path

import numpy as np
import pytest
from conftest import UNBALANCE, Unbalance

from jaxsim.config import load_config
from jaxsim.diagnosis import Analysis
from jaxsim.diagnosis.demo import HIDDEN, as_runs, scenarios, simulate_scenario
from jaxsim.diagnosis.demo_outside import OUTSIDE_HIDDEN
from jaxsim.effects import REGISTRY, register, unregister
from jaxsim.effects.user_files import load_effect_file, unload_effect_file

CONFIG = load_config("test_stand")
TUTORIAL_EFFECT = Path(__file__).resolve().parents[1] / "docs" / "diagnosis" / "cable_wrap.py"


@pytest.fixture(scope="module")
def cable_wrap_runs():
    runs, truth = simulate_scenario(scenarios()["cable_wrap"], seed=1)
    assert truth["outside_library"] == ["demo_cable_wrap"]
    assert "demo_cable_wrap" not in REGISTRY  # registered only while the demo simulated it
    return as_runs(runs), truth


def test_an_effect_outside_the_library_is_unexplained_not_blamed(cable_wrap_runs):
    runs, _ = cable_wrap_runs
    result = Analysis(CONFIG, runs, [r.path.stem for r in runs], tracking=False).diagnose()
    assert result["missing"] == []  # no library effect named for the cable wrap
    assert not any(c["significant"] for c in result["candidates"])
    torque = next(u for u in result["unexplained"] if u["channel"] == "torque")
    assert torque["rms_over_floor"] > 3  # the residual the library leaves
    shares = torque["signature"]["shares"]
    assert shares["angle_trend"] > 0.95  # a spring in the angle ...
    assert shares["direction"] < 0.3 and shares["velocity_sign"] < 0.1  # ... the same in both directions
    assert "spring-like" in torque["hint"] and "the same in both directions" in torque["hint"]
    for c in result["candidates"]:  # every candidate says whether its fit is physical, with standard errors
        assert set(c["stderr"]) == set(c["params"]) and isinstance(c["plausible"], bool)
        assert c["plausible"] or not c["significant"]


def test_the_users_effect_file_fits_it_home(cable_wrap_runs):
    """Every channel, the tracking one included, to its floor: the load inertia is refitted last on the
    tracking channel (the torque channel's is biased low by the band encoder's noise in its twice-differentiated
    angle), within 0.1 % of the truth; with the torque channel's inertia the tracking channel stayed at 1.24x."""
    runs, truth = cable_wrap_runs
    assert load_effect_file(TUTORIAL_EFFECT) == ["cable_wrap"]
    try:
        analysis = Analysis(CONFIG, runs, [r.path.stem for r in runs], tracking=True)
        result, steps, _ = analysis.fit(["cable_wrap"])
    finally:
        unload_effect_file(TUTORIAL_EFFECT)
    assert "cable_wrap" not in REGISTRY
    true = truth["hidden_effects"]["demo_cable_wrap"]
    assert result["params"]["cable_wrap.stiffness"]["value"] == pytest.approx(true["stiffness"], rel=0.03)
    assert result["params"]["cable_wrap.relaxed_angle"]["value"] == pytest.approx(true["relaxed_angle"], abs=0.02)
    for channel, stats in steps[-1].stats.items():
        assert stats.rms <= 1.3 * stats.noise_floor, (channel, stats)
    assert steps[1].stats["torque"].rms > 3 * steps[1].stats["torque"].noise_floor  # the refit alone did not
    inertia = result["inertia_on_tracking"]
    assert inertia["accepted"] and steps[-1].label == "inertia on tracking"
    assert inertia["value"] == pytest.approx(325.0, rel=1e-3)  # test_stand.toml's load inertia, the demo's truth
    assert result["params"]["load.inertia"]["fitted_on"] == "tracking"


def test_a_drag_that_follows_temperature_is_unexplained_not_blamed():
    """The thermal drag (demo_outside: A (1 - exp(-t / 8 s)) sign(v) on the gear, not through the support).
    harmonic_drive_friction (friction that does not load the support either) takes the kinematic channel to its
    floor but only by making the torque channel worse: it is not named, and both channels are described."""
    runs, truth = simulate_scenario(scenarios()["thermal_drift"], seed=1)
    assert truth["outside_library"] == ["demo_thermal_drift"]
    runs = as_runs(runs)
    result = Analysis(CONFIG, runs, [r.path.stem for r in runs], tracking=False).diagnose()
    assert result["missing"] == []
    hd = next(c for c in result["candidates"] if c["effect"] == "harmonic_drive_friction")
    assert hd["over_generic"] > 6 and "torque" in hd["worsens"]  # it would have been named on its channel alone
    w = hd["worsens"]["torque"]
    assert w["rms_over_floor_after"] > w["rms_over_floor_before"]
    torque = next(u for u in result["unexplained"] if u["channel"] == "torque")
    assert torque["signature"]["shares"]["direction_time"] > 0.9
    assert "drifts with time" in torque["hint"] and "direction of motion" in torque["hint"]


# Position-dependent friction in forms the demo data do not use: harmonics of other orders and phases, on the
# Coulomb and Stribeck levels together, alone and with backlash.
OTHER_FORM = {"coulomb_cos": [0.06, 0.0, 0.05, 0.0], "coulomb_sin": [0.0, 0.09, 0.0, 0.0],
              "stiction_cos": [0.0, 0.0, 0.07, 0.0], "stiction_sin": [0.1, 0.0, 0.0, 0.0]}
assert OTHER_FORM != HIDDEN["position_friction"] and set(OUTSIDE_HIDDEN).isdisjoint(REGISTRY)


def test_a_true_effect_of_another_form_fits_home_beside_another_effect():
    # (Alone it is named and fitted to 1.01x / 0.95x too: docs/diagnosis.md; beside backlash is the harder case.)
    hidden = {"position_friction": OTHER_FORM, "backlash": HIDDEN["backlash"]}
    runs, _ = simulate_scenario(hidden, seed=2)
    runs = as_runs(runs)
    result = Analysis(CONFIG, runs, [r.path.stem for r in runs], tracking=False).diagnose()
    assert sorted(result["missing"]) == sorted(hidden)
    for channel, stats in result["fitted"].items():
        assert stats["rms"] <= 1.3 * stats["noise_floor"], (channel, result["fitted"])
    assert result["unexplained"] == []
    fitted = next(c for c in result["candidates"] if c["effect"] == "position_friction")
    # The Coulomb harmonics (seen over whole revolutions) come back; the Stribeck ones, seen over the slow runs'
    # 0.06 rad only, are not identified and stay near neutral instead of wandering (plausible).
    np.testing.assert_allclose(fitted["params"]["coulomb_cos"], OTHER_FORM["coulomb_cos"], atol=0.01)
    np.testing.assert_allclose(fitted["params"]["coulomb_sin"], OTHER_FORM["coulomb_sin"], atol=0.01)
    assert fitted["plausible"]


def test_an_unbalance_is_unexplained_not_blamed():
    """An unbalance (conftest.Unbalance, on the gear, against the ground): the replay puts the whole torque
    through the bearing, so it also leaves the kinematic channel a support twist the model's friction does not
    make. random_friction explained 70 % of that small excess, 2 % of the whole, and was named; a named effect
    must now take a tenth of the excess over all channels."""
    register(Unbalance())
    try:  # -30 N m sin(theta - 0.7)
        runs, _ = simulate_scenario({UNBALANCE: {"amplitude": 30.0, "phase": math.pi - 0.7}}, seed=3)
    finally:
        unregister(UNBALANCE)
    runs = as_runs(runs)
    result = Analysis(CONFIG, runs, [r.path.stem for r in runs], tracking=False).diagnose()
    assert result["missing"] == []
    rf = next(c for c in result["candidates"] if c["effect"] == "random_friction")
    assert rf["excess_explained"] > 0.3 and rf["total_excess_explained"] < 0.1  # its own channel's, not the whole
    torque = next(u for u in result["unexplained"] if u["channel"] == "torque")
    assert torque["rms_over_floor"] > 3
    assert torque["signature"]["shares"]["angle_periodic"] > 0.9
    assert "periodic in the bearing angle" in torque["hint"] and "the same in both directions" in torque["hint"]
