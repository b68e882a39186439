"""An effect written by a user outside the package (conftest.Unbalance): registered, then simulated, fitted and
swept with no other change (issue 12: an effect is one file).

The effect is the gravity torque of an off-centre instrument mass, T = A sin(theta + phi) on the
gear wheel (instrument), which no shipped effect models. Oracles: the quasi-static torque balance
(the loop's integral must supply -T / N at the motor), the generator's truth for the fit, and a
direct simulation of each campaign scenario built by hand.
"""

import math

import jax
import numpy as np
import pytest
import xarray as xr
from conftest import UNBALANCE as NAME
from conftest import Unbalance, run_campaign_from_text, small_campaign

from jaxsim.campaign.layout import RESULTS
from jaxsim.config import load_config
from jaxsim.diagnosis import Analysis
from jaxsim.diagnosis.demo import as_runs, simulate_scenario
from jaxsim.effects import REGISTRY, register, unregister
from jaxsim.mechanics import build_mechanics
from jaxsim.metrics import window_stats
from jaxsim.model import make_model
from jaxsim.profiles import profile_params
from jaxsim.simulate import simulate
from jaxsim.trajectory import OMEGA_EARTH


@pytest.fixture(scope="module")
def unbalance():
    effect = register(Unbalance())
    yield effect
    unregister(effect.name)
    assert NAME not in REGISTRY


def test_simulated_torque_balances_the_unbalance(unbalance):
    """At a slow constant velocity the motor's extra torque is -T(theta) / N (quasi-static balance)."""
    config = load_config("test_stand")
    amplitude, phase = 150.0, 0.4  # N m, rad: below the test stand's Fc = 230 N m
    profile = profile_params("constant", velocity=0.02, ramp=1.0)
    key = jax.random.PRNGKey(0)
    n = 20_000  # 20 s: the bearing turns 0.4 rad, the torque changes by a third of its amplitude
    runs = {}
    for a in (0.0, amplitude):
        model, params = make_model(config, effects={NAME: {"amplitude": a, "phase": phase}}, noise=False)
        runs[a] = simulate(model, params, "constant", profile, key, n)
    assert model.effects == (NAME,)
    ratio = float(build_mechanics(model.structure, params).ratio)
    t = np.asarray(runs[0.0].t)
    late = t > 5.0
    extra = np.asarray(runs[amplitude].tau_command - runs[0.0].tau_command)[late]
    expected = -amplitude * np.sin(np.asarray(runs[amplitude].theta_ref)[late] + phase) / ratio
    assert np.abs(expected).max() > 0.5 * amplitude / ratio  # the check sees a large torque
    np.testing.assert_allclose(extra, expected, rtol=0, atol=0.02 * amplitude / ratio)


def test_fitted_from_runs_to_the_truth(unbalance):
    """Demo runs with the unbalance hidden; `fit` recovers amplitude and phase and brings the torque
    channel to its noise floor."""
    truth = {"amplitude": 60.0, "phase": 0.7}
    runs, _ = simulate_scenario({NAME: truth}, seed=3)
    analysis = Analysis(load_config("test_stand"), as_runs(runs), tracking=False)
    assert NAME in analysis.candidates
    result, steps, _ = analysis.fit([NAME])
    fitted = result["params"]
    assert fitted[f"{NAME}.amplitude"]["value"] == pytest.approx(60.0, rel=0.05)  # a polar pair of scalars
    assert fitted[f"{NAME}.phase"]["value"] == pytest.approx(0.7, abs=0.05)
    torque = result["after"]["torque"]
    assert torque["rms"] <= 1.5 * result["noise_floor"]["torque"]
    assert result["before"]["torque"]["rms"] > 3 * result["noise_floor"]["torque"]  # the fit had work to do


CAMPAIGN = small_campaign("unbalance", f'"{NAME}.amplitude" = {{ values = [0.0, 400.0] }}\n"{NAME}.phase" = 1.1')


def test_swept_by_its_parameter_path(unbalance, tmp_path_factory):
    """A campaign varies the user's effect by the parameter path; each scenario equals a direct simulation
    with the effect at that value."""
    directory, _, spec, _ = run_campaign_from_text(tmp_path_factory, "unbalance", "unbalance.toml", CAMPAIGN)
    ds = xr.open_dataset(directory / "base" / RESULTS)
    amplitudes = ds[f"{NAME}.amplitude"].values
    assert list(amplitudes) == [0.0, 400.0]
    assert ds[f"{NAME}.amplitude"].attrs["units"] == "N m"
    rms = []
    for s, a in enumerate(amplitudes):
        model, params = make_model(load_config("micado"), effects={NAME: {"amplitude": a, "phase": 1.1}},
                                   noise=False)
        assert model.effects == (NAME,)
        dec, ha = math.radians(-40.0), -1.0 * math.pi / 12 - OMEGA_EARTH * spec.pre_roll
        n_pre, n_exp = round(spec.pre_roll / model.dt), round(spec.exposure / model.dt)
        trace = simulate(model, params, "field", profile_params("field", dec=dec, ha=ha),
                         jax.random.fold_in(jax.random.PRNGKey(spec.seed), s), n_pre + n_exp)
        t = np.asarray(trace.t)
        ins = window_stats(t, np.asarray(trace.instrument_error), start=spec.pre_roll - 0.5 * model.dt)
        # arcsec: the batched campaign and this single run are compiled apart and round apart; the
        # loop's friction carries that to ~1e-6 arcsec in the mean, 1e-5 in the PtV (measured)
        assert float(ds["cryostat_mean"].values[s]) == pytest.approx(ins["mean"], abs=1e-5)
        assert float(ds["cryostat_ptv"].values[s]) == pytest.approx(ins["ptv"], abs=1e-4)  # arcsec
        rms.append(ins["rms"])
    assert rms[1] > rms[0] + 0.01  # arcsec: the swept torque is seen (support twist and tracking)
    ds.close()


def test_path_variables_are_checked(unbalance):
    from jaxsim.campaign.scenarios import make_plan
    from jaxsim.campaign.spec import CampaignError, parse_spec

    base = {"config": "micado", "n": 4}
    bad = {
        f"{NAME}.amplitude[0]": "is a number, not an array",
        "encoder_error.cos": "name one element",
        f"{NAME}.mass": "has no parameter 'mass'",
        "nonexistent.width": "no effect 'nonexistent'",
    }
    for key, message in bad.items():
        with pytest.raises(CampaignError, match=message):
            parse_spec({**base, "space": {key: 1.0}}, "t.toml")
    with pytest.raises(CampaignError, match=r"space.encoder_error.cos\[4\]: micado's encoder_error.cos has 4 elements"):
        make_plan(parse_spec({**base, "space": {"encoder_error.cos[4]": 1e-6}}, "t.toml"))  # the configured length
    with pytest.raises(CampaignError, match=r"outside the allowed \[0.0, inf\]"):
        parse_spec({**base, "space": {f"{NAME}.amplitude": -1.0}}, "t.toml")
    with pytest.raises(CampaignError, match="sets backlash.width as space.backlash_width does"):
        parse_spec({**base, "space": {"backlash_width": 5.0, "backlash.width": 1e-5}}, "t.toml")
    # a table per effect reads as its paths
    spec = parse_spec({**base, "space": {NAME: {"amplitude": {"min": 0.0, "max": 10.0}}}}, "t.toml")
    assert [a.name for a in spec.space] == [f"{NAME}.amplitude"]
    assert spec.variables()[-1] == f"{NAME}.amplitude"
