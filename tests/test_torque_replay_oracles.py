"""The torque replay against oracles that do not come from the replay: the current loop's law integrated
by scipy, and the noise-free demo runs' true inertia.

Two faults these tests pin: the torque sensor reads the plant's lagging torque at each tick's start, so the
samples lag the torque the motion follows (`channels.torque_sample_lead`); and the step after a run's last
sample must stay in that run (it took the next run's first velocity)."""

import numpy as np
import pytest
import scipy.integrate

from jaxsim import runtime
from jaxsim.config import load_config
from jaxsim.diagnosis import Analysis, demo
from jaxsim.diagnosis.channels import torque_sample_lead
from jaxsim.diagnosis.demo import as_runs, simulate_scenario


@pytest.mark.parametrize("tc", [2e-4, 5e-4, 2e-3])
def test_the_sample_lead_matches_the_current_loop_integrated(tc):
    """A ramp of held commands through the first-order current loop, integrated by scipy: the band-limited
    torque about each tick-start sample (the mean of the tick means on either side) is the sample plus the
    lead times the slope."""
    period, slope, n = 1e-3, 7.0, 40

    def command(t):
        return slope * period * np.floor(t / period + 1e-9)  # held over each tick

    sol = scipy.integrate.solve_ivp(lambda t, x: (command(t) - x) / tc, (0.0, n * period), [0.0],
                                    max_step=period / 200, rtol=1e-10, atol=1e-12, dense_output=True)
    ticks = np.arange(n) * period
    samples = sol.sol(ticks)[0]
    means = np.array([scipy.integrate.quad(lambda t: sol.sol(t)[0], t0, t0 + period, limit=200)[0] / period
                      for t0 in ticks[:-1]])
    k = np.arange(n // 2, n - 2)  # steady state: the loop has settled on the ramp
    band_limited = 0.5 * (means[k - 1] + means[k])
    lead = float(torque_sample_lead({"motor": {"torque_time_constant": tc}}, period))
    assert band_limited - samples[k] == pytest.approx(np.full(k.size, lead * slope), rel=2e-4)
    assert 0.0 < lead < 0.5 * period


@pytest.fixture(scope="module")
def noise_free_runs():
    runtime.apply(None)
    mp = pytest.MonkeyPatch()
    make = demo.make_model
    mp.setattr(demo, "make_model", lambda *a, **k: make(*a, **{**k, "noise": False}))
    try:
        runs, _ = simulate_scenario({}, seed=1, friction_off={})  # the six runs: fast_pos first
    finally:
        mp.undo()
    return Analysis(load_config("test_stand"), as_runs(runs), tracking=False)


def test_noise_free_runs_give_the_true_inertia(noise_free_runs):
    """Before the two fixes (the run-end step, the sample lead) the base refit gave 323.1 kg m^2 here (0.6 % low)."""
    _, sb = noise_free_runs._base_fit()
    assert float(sb.params["load"]["inertia"]) == pytest.approx(325.0, rel=1e-3)  # test_stand.toml


def test_a_runs_last_samples_are_not_disturbed(noise_free_runs):
    """At the true parameters the residual over the last analysed 0.3 s is as small as mid-run (it was 5e-3
    N m before the last step stayed in its run: the decimation filter rang the last sample's error back)."""
    a = noise_free_runs
    r = a.fitter.state(a.nominal).residuals["torque"][0]
    middle = np.sqrt(np.mean(r[500:1500] ** 2))
    assert middle < 1e-5  # N m, noise-free
    assert np.sqrt(np.mean(r[-30:] ** 2)) < 10 * middle
