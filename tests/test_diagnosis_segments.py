"""Where the model fails, sharply: the residual cut at the change points of its level and variance
(`jaxsim.diagnosis.segments`), the worst segments ranked by excess over the noise floor
(`views.worst_segments`), printed and plotted by `derot compare`.

Oracles are the synthetic truth: the times at which a pulse, a burst of variance or a level step
was put into white noise (generated at 1 kHz and decimated as a measured run is, so the edges are
smeared as they would be), that pure white noise and a stationary periodic residual hold no change,
and, closed loop, the times of an external torque pulse hidden in simulated test-stand runs.
"""

import math

import jax.numpy as jnp
import numpy as np
import pytest

from jaxsim.commands.diagnosis_common import worst_segment_lines
from jaxsim.config import load_config
from jaxsim.diagnosis import Analysis
from jaxsim.diagnosis.demo import as_runs, simulate_scenario
from jaxsim.diagnosis.plots import plot_channel
from jaxsim.diagnosis.segments import segment
from jaxsim.diagnosis.signals import decimate, noise_floor
from jaxsim.diagnosis.views import ChannelSamples, worst_segments
from jaxsim.effects import REGISTRY, Effect, Param, register, unregister

RAW_HZ, Q = 1000.0, 10  # generated at 1 kHz, decimated to 100 Hz like a measured run
DT = Q / RAW_HZ
EDGE_TOL = 0.020  # s
# White noise of unit rms at 1 kHz keeps sqrt(50 / 500) of its rms in the decimated band's flat level.
FLOOR = math.sqrt(0.1)


def decimated(duration: float, extra, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(t, residual) at 100 Hz: unit white noise at 1 kHz plus extra(t, rng), decimated."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(round(duration * RAW_HZ))) / RAW_HZ
    x = rng.normal(0.0, 1.0, t.size) + extra(t, rng)
    return t[::Q][: len(decimate(np.zeros(t.size), Q))], decimate(x, Q)


def samples(t, r, run="synthetic.csv", channel="torque") -> ChannelSamples:
    return ChannelSamples(run, channel, t, np.zeros_like(t), np.ones_like(t), r, DT, a=np.zeros_like(t))


def window(t, t0, t1):
    return ((t >= t0) & (t < t1)).astype(float)


def assert_edges(seg: dict, t0: float, t1: float):
    assert abs(seg["t_start"] - t0) <= EDGE_TOL and abs(seg["t_end"] - t1) <= EDGE_TOL, \
        (seg["t_start"], seg["t_end"], t0, t1)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_white_noise_is_one_segment_at_the_floor(seed):
    t, r = decimated(600.0, lambda t, rng: 0.0, seed)
    seg = segment(r, DT)
    assert seg.bounds.tolist() == [0, r.size]
    (only,) = worst_segments([samples(t, r)])
    assert not only["significant"]
    assert only["excess_over_floor"] == pytest.approx(1.0, abs=0.15)  # decimated: the band's edge rolls off


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_50_ms_pulse_is_the_worst_segment_to_20_ms(seed):
    t0, t1 = 12.340, 12.390
    t, r = decimated(60.0, lambda t, rng: 8 * FLOOR * window(t, t0, t1), seed)
    worst = worst_segments([samples(t, r)])
    assert_edges(worst[0], t0, t1)
    assert worst[0]["significant"] and worst[0]["excess_over_floor"] > 4
    assert all(not s["significant"] for s in worst[1:])  # the noise around it is at the floor


def test_a_0_2_s_burst_of_variance_is_the_worst_segment():
    """The edges of a change of variance are less sharp than a level's: a burst's samples near its edges
    may be small by chance (in one of these seeds its first six are within 3x the floor), and the
    decimation's anti-alias filter spreads each one over +-2 samples. Over ten seeds: the median edge
    error within 20 ms, none beyond 70 ms."""
    t0, t1 = 20.000, 20.200
    errors = []
    for seed in range(10):
        t, r = decimated(60.0, lambda t, rng: 5.0 * rng.normal(0.0, 1.0, t.size) * window(t, t0, t1), seed)
        worst = worst_segments([samples(t, r)])
        assert worst[0]["significant"]
        assert 3 < worst[0]["excess_over_floor"] < 8  # the burst's rms is sqrt(1 + 5^2) = 5.1 floors
        errors += [abs(worst[0]["t_start"] - t0), abs(worst[0]["t_end"] - t1)]
    assert np.median(errors) <= EDGE_TOL and max(errors) <= 0.070, errors


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_level_step_lasting_minutes(seed):
    t0, t1 = 123.450, 345.670
    t, r = decimated(600.0, lambda t, rng: 2 * FLOOR * window(t, t0, t1), seed)
    seg = segment(r, DT)
    assert seg.bounds.size == 4  # three segments: before, the step, after
    worst = worst_segments([samples(t, r)])
    assert_edges(worst[0], t0, t1)
    assert worst[0]["mean"] == pytest.approx(2 * FLOOR, rel=0.05)


@pytest.mark.parametrize("period", [5.0, 20.0])
def test_a_stationary_periodic_residual_is_not_chopped(period):
    """The residual of a missing angle-periodic friction on a constant-velocity run (at 0.3 rad/s a
    revolution takes 21 s): correlated, but nothing in it changes."""
    t, r = decimated(600.0, lambda t, rng: 5 * FLOOR * np.sin(2 * np.pi * t / period), 0)
    seg = segment(r, DT)
    assert seg.bounds.size - 1 <= 3
    assert seg.tau > 10  # counted as correlated


def test_a_pulse_in_a_periodic_residual_is_found():
    t0, t1 = 100.000, 100.050
    t, r = decimated(600.0, lambda t, rng: 5 * FLOOR * np.sin(2 * np.pi * t / 5.0) + 12 * FLOOR * window(t, t0, t1), 0)
    worst = worst_segments([samples(t, r)])
    assert_edges(worst[0], t0, t1)


def test_segments_rank_across_runs_and_channels_by_excess():
    """Two runs, two channels of different units: the ranking compares rms over each run's floor."""
    t, a = decimated(60.0, lambda t, rng: 10 * FLOOR * window(t, 30.0, 30.05), 0)
    _, b = decimated(60.0, lambda t, rng: 5 * FLOOR * window(t, 10.0, 10.5), 1)
    worst = worst_segments([samples(t, 1e-3 * a, "a.csv", "torque"), samples(t, 1e-7 * b, "b.csv", "kinematic")])
    assert [(s["run"], s["channel"]) for s in worst[:2]] == [("a.csv", "torque"), ("b.csv", "kinematic")]
    assert_edges(worst[0], 30.0, 30.05)
    assert_edges(worst[1], 10.0, 10.5)
    assert worst[0]["noise_floor"] == pytest.approx(noise_floor(1e-3 * a, DT))


def test_every_event_of_a_300_000_sample_residual_is_cut():
    """A channel of 8 runs x 6 minutes at 100 Hz: a pulse, a burst and a step in it, one run of 300 000 samples
    (its time: benchmarks/diagnose_bench.py)."""
    n = 300_000
    rng = np.random.default_rng(5)
    t = np.arange(n) * DT
    r = rng.normal(0.0, 1.0, n) + 6 * window(t, 1000.0, 1000.05) + 2 * window(t, 2000.0, 2600.0) \
        + rng.normal(0.0, 5.0, n) * window(t, 500.0, 500.2)
    seg = segment(r, DT)
    cuts = t[seg.bounds[1:-1]]
    for edge, tol in ((500.0, 0.05), (500.2, 0.05), (1000.0, EDGE_TOL), (1000.05, EDGE_TOL), (2000.0, EDGE_TOL),
                      (2600.0, EDGE_TOL)):
        assert np.min(np.abs(cuts - edge)) <= tol, edge
    assert cuts.size == 6


def test_printed_to_the_ms_with_units_and_excess():
    seg = {"run": "runs/fast_pos.csv", "channel": "torque", "t_start": 12.335, "t_end": 12.395, "rms": 0.0123,
           "mean": 0.01, "noise_floor": 0.0016, "excess_over_floor": 7.6875, "significant": True,
           "angle_range": [0.1, 0.2], "velocity_range": [0.29, 0.31], "acceleration_range": [-0.5, 0.5]}
    (line,) = worst_segment_lines([seg], {"torque": "N m"}, "rotary")
    assert "fast_pos.csv" in line and "t 12.335-12.395 s (60 ms)" in line
    assert "rms 0.01230 N m" in line and "7.69x floor" in line and "rad/s^2" in line


# -- closed loop: an external torque pulse hidden in simulated test-stand runs ---------------------
NAME = "test_torque_pulse"
PULSE = (3.000, 3.050)  # s, in every run
# N m at the bearing: 21 mN m at the motor (ratio ~1900), 4 x the torque noise (5 mN m at 1 kHz) and
# about 12 x its floor in the 40 Hz band.
AMPLITUDE = 40.0


class TorquePulse(Effect):
    name = NAME
    summary = "an external torque on the instrument between two times"
    parameters = {
        "amplitude": Param(0.0, "N m", "torque at the bearing"),
        "start": Param(0.0, "s", "when it starts"),
        "end": Param(0.0, "s", "when it ends"),
    }

    def force(self, p, ctx, params, mech):
        on = jnp.where((ctx.t >= p["start"]) & (ctx.t < p["end"]), 1.0, 0.0)
        return p["amplitude"] * on * mech.gear


@pytest.fixture(scope="module")
def pulse_compared():
    effect = register(TorquePulse())
    try:
        # The plant's friction as configured: the pulse is the model's only failure.
        runs, _ = simulate_scenario({NAME: {"amplitude": AMPLITUDE, "start": PULSE[0], "end": PULSE[1]}}, seed=4,
                                    friction_off={})
        analysis = Analysis(load_config("test_stand"), as_runs(runs), tracking=False)
        report, step = analysis.compare()
    finally:
        unregister(effect.name)
    assert NAME not in REGISTRY
    return report, step


def test_a_hidden_torque_pulse_is_each_runs_worst_torque_segment(pulse_compared):
    report, step = pulse_compared
    worst = report["worst_segments"]
    assert worst[0]["channel"] == "torque"
    assert_edges(worst[0], *PULSE)
    assert worst[0]["excess_over_floor"] > 5
    for s in step.samples["torque"]:
        mine = worst_segments([s], n=1)[0]
        assert_edges(mine, *PULSE)
        assert mine["significant"]
    assert set(worst[0]) == {"run", "channel", "t_start", "t_end", "rms", "mean", "noise_floor",
                             "excess_over_floor", "significant", "angle_range", "velocity_range",
                             "acceleration_range"}
    lo, hi = worst[0]["acceleration_range"]
    assert lo <= hi


def test_the_plot_shades_the_worst_segments(pulse_compared, tmp_path):
    report, step = pulse_compared
    path = plot_channel(step, "torque", "N m", "rotary", tmp_path / "torque.png", segments=report["worst_segments"])
    assert path.stat().st_size > 10_000
