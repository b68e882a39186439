"""Hidden-effect tests: test-stand runs with effects hidden in the plant (jaxsim.diagnosis.demo);
the oracle is the generator's truth, never a number the diagnosis produced.

Data are simulated once per session (one vmapped batch per scenario, one compilation),
and every diagnosis in the module shares one compilation of each candidate's fit.
"""

import json

import numpy as np
import pytest

from jaxsim.config import load_config
from jaxsim.diagnosis import Analysis
from jaxsim.diagnosis.demo import HIDDEN, PAIR, as_runs, scenarios, simulate_scenario
from jaxsim.effects import REGISTRY

CONFIG = load_config("test_stand")


@pytest.fixture(scope="module")
def data():
    cache = {}

    def get(name):
        if name not in cache:
            runs, truth = simulate_scenario(scenarios()[name], seed=1)
            cache[name] = (as_runs(runs), truth)
        return cache[name]

    return get


@pytest.fixture(scope="module")
def diagnosis(data):
    cache = {}

    def get(name):
        if name not in cache:
            runs, _ = data(name)
            cache[name] = Analysis(CONFIG, runs, [r.path.stem for r in runs], tracking=False).diagnose()
        return cache[name]

    return get


@pytest.mark.parametrize("effect", sorted(REGISTRY))
def test_each_registered_effect_is_named_first(effect, diagnosis):
    assert effect in HIDDEN, f"give {effect} a hidden magnitude in jaxsim.diagnosis.demo.HIDDEN"
    result = diagnosis(effect)
    assert result["missing"][:1] == [effect], json.dumps(result["candidates"], indent=1)
    assert result["missing"] == [effect]  # and nothing else is blamed
    first = result["candidates"][0]
    assert first["effect"] == effect and first["significant"]
    assert [c["effect"] for c in result["candidates"] if c["significant"]] == result["missing"]
    # The named effect fitted with the base brings every channel within 1.5x its noise floor.
    for channel, stats in result["fitted"].items():
        assert stats["rms"] <= 1.5 * stats["noise_floor"], (channel, result["fitted"])


def test_nothing_hidden_names_nothing_and_refits_the_friction(diagnosis, data):
    result = diagnosis("none")
    assert result["missing"] == []
    assert not any(c["significant"] for c in result["candidates"])
    truth = data("none")[1]["friction_true"]
    config = data("none")[1]["friction_config"]
    base = result["base_fit"]["params"]
    for key in ("coulomb", "stiction", "viscous"):
        assert abs(config[key] / truth[key] - 1) > 0.04  # the configuration is 5-10 % off
        assert base[f"friction.{key}"]["value"] == pytest.approx(truth[key], rel=0.02)


def test_two_hidden_effects_are_both_named(diagnosis):
    result = diagnosis("pair")
    assert sorted(result["missing"]) == sorted(PAIR), json.dumps(result["candidates"], indent=1)


def test_fit_with_the_named_effects_reaches_the_noise_floor(data, diagnosis):
    runs, truth = data("pair")
    named = diagnosis("pair")["missing"]
    analysis = Analysis(CONFIG, runs, [r.path.stem for r in runs], tracking=False)
    result, steps, _ = analysis.fit(named)
    floor = result["noise_floor"]
    assert set(result["after"]) == {"torque", "kinematic"}
    for channel, after in result["after"].items():
        assert after["rms"] <= 1.5 * floor[channel], (channel, result["after"], floor)
    width = truth["hidden_effects"]["backlash"]["width"]
    assert result["params"]["backlash.width"]["value"] == pytest.approx(width, rel=0.1)
    hidden = truth["hidden_effects"]["position_friction"]
    fitted = result["params"]["position_friction.coulomb_cos"]["value"]
    assert np.allclose(fitted, hidden["coulomb_cos"], atol=0.02)
    assert [s.label for s in steps] == ["nominal", "refit"] + [f"+ {n}" for n in named]


def test_noise_floor_is_the_residual_of_the_true_model(data):
    """The floor estimate against what a perfect model leaves: the replay at the generator's true
    parameters, on data with nothing hidden, leaves sensor noise only (coloured by the filters)."""
    runs, truth = data("none")
    analysis = Analysis(CONFIG, runs, [r.path.stem for r in runs], tracking=False)
    params = analysis.nominal
    params = params.replace(friction={**params["friction"],
                                      **{k: np.asarray(v) for k, v in truth["friction_true"].items()}})
    step = analysis.step("truth", params, tracking=False)
    assert set(step.stats) == {"torque", "kinematic"}
    for channel, stats in step.stats.items():
        assert stats.rms == pytest.approx(stats.noise_floor, rel=0.1), (channel, stats)


def test_the_true_model_replays_a_transmission_error_through_backlash_to_the_floor():
    """A kinematic offset in series with a mesh law: the transmission error shifts the spring side of the
    backlash's dead zone, and inside the gap nothing is transmitted. The replay at the generator's true
    parameters (friction, both effects) must leave only the noise. With the error applied as a force on the
    geometric twist, which pushed through the gap, the plant and the replay disagreed: 10x the floor."""
    hidden = {"transmission_error": {"amplitude": [1e-4, 0.0], "phase": [1.0, 0.0]},
              "backlash": {"width": 5e-5, "initial_contact": -1.0}}
    raw, truth = simulate_scenario(hidden, seed=3)
    runs = as_runs(raw)
    analysis = Analysis(CONFIG, runs, [r.path.stem for r in runs], tracking=False)
    params = analysis.nominal
    effects = {**params.effects, **{n: {**params.effects[n], **{k: np.asarray(v) for k, v in p.items()}}
                                    for n, p in truth["hidden_effects"].items()}}
    params = params.replace(effects=effects, friction={
        **params["friction"], **{k: np.asarray(v) for k, v in truth["friction_true"].items()}})
    stats = analysis.step("truth", params, tracking=False).stats
    for channel in ("torque", "kinematic"):
        assert stats[channel].rms <= 1.2 * stats[channel].noise_floor, (channel, stats[channel])


def test_demo_data_command_writes_runs_and_truth_apart(tmp_path, capsys):
    from jaxsim.cli import main
    from jaxsim.measurement import SPEC_COLUMNS, read_run

    assert main(["demo-data", str(tmp_path), "--scenario", "encoder_error", "--seed", "3"]) == 0
    out = tmp_path / "encoder_error"
    truth = json.loads((out / "truth.json").read_text())
    assert set(truth["hidden_effects"]) == {"encoder_error"}
    csvs = sorted(out.glob("*.csv"))
    assert len(csvs) == 6
    run = read_run(csvs[0])
    assert set(run.columns) <= set(SPEC_COLUMNS)  # no true angle or friction in the runs
    # The files hold the simulation (the diagnosis of the same data in memory is tested above).
    runs, _ = simulate_scenario(scenarios()["encoder_error"], seed=3)
    for path in csvs:
        back = read_run(path)
        for column, values in runs[path.stem].items():
            assert np.allclose(back.columns[column], values, rtol=1e-12, atol=1e-15), (path.name, column)
    capsys.readouterr()
    assert main(["compare", *map(str, csvs), "--config", "test_stand", "--json", "--no-tracking"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert set(result["channels"]) == {"torque", "kinematic"}
