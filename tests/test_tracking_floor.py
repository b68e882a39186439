"""The tracking channel against its noise floor, with the truth as the oracle (backlash demo).

The closed-loop replay of the measured reference at the true parameters must leave the measured
tracking error at its noise floor. The fit leaves backlash's `initial_contact` at 0 (centred: the effect
fits its width only), while the demo's runs start on the negative flank (-1): the replay places the
pinion from the data (`TrackingReplay.initial_contacts`), as the kinematic channel does. Without it the
fast run's residual is ~12x its floor (2.2e-7 against 1.8e-8 rad)."""

import numpy as np
import pytest

from jaxsim import runtime
from jaxsim.config import load_config
from jaxsim.diagnosis import Analysis, demo
from jaxsim.diagnosis.demo import as_runs, scenarios, simulate_scenario

RUNS = ("fast_pos", "slow_neg")  # a positive start crossing the whole gap, a negative one already in contact


def _true_params(analysis, truth, initial_contact):
    p = analysis.nominal
    hidden = {k: np.asarray(v) for k, v in truth["hidden_effects"]["backlash"].items()}
    hidden["initial_contact"] = np.asarray(initial_contact)
    return p.replace(friction={k: np.asarray(truth["friction_true"][k]) for k in p["friction"]},
                     effects={**p["effects"], "backlash": hidden})


def _analysis(noise: bool, monkeypatch, drop=()):
    runtime.apply(None)
    if not noise:
        make = demo.make_model
        monkeypatch.setattr(demo, "make_model", lambda *a, **k: make(*a, **{**k, "noise": False}))
    runs, truth = simulate_scenario(scenarios()["backlash"], seed=1)
    runs = {name: {c: v for c, v in runs[name].items() if c not in drop} for name in RUNS}
    return Analysis(load_config("test_stand"), as_runs(runs), tracking=True), truth


@pytest.fixture(scope="module")
def noisy():
    mp = pytest.MonkeyPatch()
    try:
        yield _analysis(True, mp)
    finally:
        mp.undo()


def test_true_parameters_reach_the_floor(noisy):
    a, truth = noisy
    p = _true_params(a, truth, 0.0)  # the value a fit leaves: the data must place the pinion
    contacts = a.tracking.initial_contacts(p)
    assert all(c is not None and abs(c - truth["hidden_effects"]["backlash"]["initial_contact"]) < 0.05
               for c in contacts), contacts
    s = a.step("truth", p, tracking=True).stats["tracking"]
    assert 1.5e-8 < s.noise_floor < 2.5e-8  # band encoder 4.8e-8 rms + 2.4e-8 steps, decimated 10x
    assert s.rms < 1.3 * s.noise_floor, (s.rms, s.noise_floor)


def test_noise_free_runs_have_a_small_floor(noisy, monkeypatch):
    a, truth = _analysis(False, monkeypatch)
    s = a.step("truth", _true_params(a, truth, 0.0), tracking=True).stats["tracking"]
    assert s.noise_floor < 0.1 * noisy[0].step("truth", _true_params(*noisy, -1.0), tracking=True).stats[
        "tracking"].noise_floor
    assert s.rms < 2e-9, s.rms  # the replay reproduces a noise-free run


def test_runs_without_torque_keep_the_parameters_contact(monkeypatch):
    a, truth = _analysis(True, monkeypatch, drop=("tau_motor",))
    assert a.tracking.initial_contacts(_true_params(a, truth, 0.0)) == [None, None]
