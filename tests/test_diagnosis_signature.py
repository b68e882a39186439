"""The signature of an unexplained residual (jaxsim.diagnosis.signature) on residuals built by hand:
the oracle is the term each residual was made of."""

import numpy as np
import pytest

from jaxsim.diagnosis.signature import RunResidual, best_generic, hint, signature

DT = 0.01  # s, the decimated rate
NOISE = 1.0  # residual noise, rms


def _runs(make, seed=0):
    """Runs like the demo plan's: +-0.3 rad/s over 22 s (the negative one back over the positive one's angles),
    +-0.01 rad/s over 5 s, and a reversal; residual = make(t, theta, v, a) + white noise."""
    rng = np.random.default_rng(seed)
    out = []
    for v0, duration in ((0.3, 22.0), (-0.3, 22.0), (0.01, 5.0), (-0.01, 5.0), (None, 12.0)):
        start = 6.6 if v0 == -0.3 else 0.0
        t = np.arange(0.0, duration, DT)
        if v0 is None:
            theta = 0.05 * np.sin(2 * np.pi * t / 6.0)
            v = 0.05 * 2 * np.pi / 6.0 * np.cos(2 * np.pi * t / 6.0)
            a = -0.05 * (2 * np.pi / 6.0) ** 2 * np.sin(2 * np.pi * t / 6.0)
        else:
            theta, v, a = start + v0 * t, np.full_like(t, v0), np.zeros_like(t)
        r = make(t, theta, v, a) + NOISE * rng.standard_normal(t.size)
        out.append(RunResidual(t, theta, v, a, r, DT))
    return out


def _signature(runs):
    floor = sum(r.residual.size for r in runs) * NOISE**2
    n = float(sum(r.residual.size for r in runs))
    return signature(runs, "rotary", floor, n)


CASES = {
    # name: (residual, the group that must lead, a phrase of the hint)
    "spring": (lambda t, th, v, a: -12.0 * (th - 0.3), "angle_trend", "spring-like"),
    "unbalance": (lambda t, th, v, a: 8.0 * np.sin(th + 0.7), "angle_periodic", "periodic in the bearing angle"),
    "friction_level": (lambda t, th, v, a: 6.0 * np.tanh(v / 1e-3), "velocity_sign", "against the motion"),
    "position_friction": (lambda t, th, v, a: 5.0 * np.sign(v) * np.cos(2 * th), "direction", "changes sign"),
    "inertia": (lambda t, th, v, a: 300.0 * a, "acceleration", "acceleration"),
    "vibration": (lambda t, th, v, a: 4.0 * np.sin(2 * np.pi * 3.7 * t), "time_lines", "3.7 Hz"),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_the_term_a_residual_is_made_of_leads_its_signature(case):
    make, group, phrase = CASES[case]
    sig = _signature(_runs(make))
    assert best_generic(sig)[0] == group, sig["scores"]
    assert sig["shares"][group] > 0.9, sig["shares"]
    assert phrase in hint("torque", sig, "rotary")


def test_a_spectral_line_is_found_at_its_frequency():
    sig = _signature(_runs(lambda t, th, v, a: 4.0 * np.sin(2 * np.pi * 3.7 * t) + 3.0 * np.cos(2 * np.pi * 11.3 * t)))
    assert sorted(round(f, 1) for f in sig["lines_hz"][:2]) == [3.7, 11.3]


def test_a_spring_is_repeatable_and_the_same_in_both_directions():
    sig = _signature(_runs(CASES["spring"][0]))
    assert sig["shares"]["repeatability"] > 0.8
    assert sig["shares"]["direction"] < 0.3
    assert "the same in both directions" in hint("torque", sig, "rotary")


def test_noise_alone_has_no_signature():
    sig = _signature(_runs(lambda t, th, v, a: 0.0 * t))
    assert sig["excess_fraction"] < 0.05
    assert best_generic(sig)[1] < 10  # no generic term is worth its parameters
    assert "follows none" in hint("torque", sig, "rotary")


def test_a_random_walk_is_not_repeatable_at_the_same_angle():
    rng = np.random.default_rng(3)
    walks = {}

    def walk(t, th, v, a):
        key = (t.size, float(v[0]))
        walks.setdefault(key, np.cumsum(rng.standard_normal(t.size)) * 0.5)
        return walks[key]

    sig = _signature(_runs(walk))
    assert sig["shares"]["repeatability"] < 0.5
