"""The plant integrator against an independent Radau reference (tests/oracles/radau_reference.py).

Segment: test_stand, `reversal` profile (0.01 rad, 10 s period), 10 s closed loop at
1 kHz, noise and encoder quantisation off; velocity reversals at 2.5 s and 7.5 s,
each followed by a stick phase. The oracle is the same closed loop with the plant
written again as continuous-time ODEs in absolute coordinates and integrated by
scipy Radau (rtol 1e-10), restarted at every controller tick. Why closed loop and
why ideal sensors: the oracle module's docstring. Accuracy study vs substeps:
docs/integration-accuracy.md.

Tolerances: the issue's, bearing-angle error < 0.01 arcsec and friction error < 1 %
of Fs, at the documented ACCURATE_SUBSTEPS = 16 (measured 0.0056 arcsec, 0.29 %);
the configuration's default (4 substeps, 4x cheaper; measured 0.071 arcsec, 2.3 %)
is held to 2x its measured error so a regression shows.
"""

import numpy as np
import pytest
from oracles import radau_reference as oracle

from jaxsim.simulate import simulate
from jaxsim.specialise import specialise

ARCSEC = oracle.ARCSEC

ACCURATE_SUBSTEPS = 16  # the documented substep count that meets the issue's numbers
ISSUE_ANGLE_TOL = 0.01 * ARCSEC  # rad (issue: < 0.01 arcsec)
ISSUE_FRICTION_TOL = 0.01  # of Fs (issue: < 1 %)
DEFAULT_ANGLE_TOL = 0.15 * ARCSEC  # rad, default 4 substeps (measured 0.071 arcsec)
DEFAULT_FRICTION_TOL = 0.05  # of Fs, default 4 substeps (measured 2.3 %)


@pytest.fixture(scope="module")
def reference():
    return oracle.segment_reference()


@pytest.fixture(scope="module")
def run():
    """JAX run of the segment at `substeps` (None: the configuration's default), cached."""
    import jax

    cache = {}

    def get(substeps=None):
        if substeps not in cache:
            model, params, profile_p, n_ticks = oracle.segment(substeps)
            trace = simulate(model, params, oracle.PROFILE, profile_p, jax.random.PRNGKey(0), n_ticks)
            cache[substeps] = (model.substeps, float(params["friction"]["stiction"]), trace)
        return cache[substeps]

    return get


def test_segment_reverses_and_sticks(reference):
    """The segment exercises what the issue asks for: reversal, stick, bristles in range."""
    _, params, _, _ = oracle.segment()
    friction = params["friction"]
    t, v = reference.t, reference.velocity
    for t_rev in (oracle.PERIOD / 4, 3 * oracle.PERIOD / 4):
        near = (t > t_rev - 0.2) & (t < t_rev + 0.6)
        assert np.any(v[near] > 0) and np.any(v[near] < 0), "the bearing velocity crosses zero"
        slow = np.abs(v[near]) < float(friction["microdamping_velocity"])  # 1e-4 rad/s, 1.6 % of peak
        runs = np.diff(np.flatnonzero(np.diff(np.concatenate([[0], slow.astype(int), [0]]))))[::2]
        assert runs.max() * 1e-3 >= 0.1, "a stick phase of at least 100 ms"
    # Bristles in their linear (pre-sliding) range: deflection below breakaway, sigma0 |z| < Fs.
    assert np.max(np.abs(reference.z)) * float(friction["bristle_stiffness"]) < float(friction["stiction"])


def test_issue_acceptance_at_the_documented_substeps(reference, run):
    substeps, fs, trace = run(ACCURATE_SUBSTEPS)
    angle, friction = oracle.errors(trace, reference, substeps)
    assert angle < ISSUE_ANGLE_TOL, f"bearing angle {angle / ARCSEC:.3g} arcsec off Radau at {substeps} substeps"
    assert friction < ISSUE_FRICTION_TOL * fs, f"friction {100 * friction / fs:.3g} % of Fs off Radau"


def test_the_specialised_tick_meets_the_issue_as_the_general_one_does(reference, run):
    """The tick with the Stribeck exponent compiled in (jaxsim.specialise: |x| for |x|^1): the same
    errors against Radau at the documented substeps, to rounding."""
    import jax

    substeps, fs, general = run(ACCURATE_SUBSTEPS)
    model, params, profile_p, n_ticks = oracle.segment(ACCURATE_SUBSTEPS)
    sm = specialise(model, params)
    assert sm.constants and float(params["friction"]["stribeck_exponent"]) == 1.0
    trace = simulate(sm, params, oracle.PROFILE, profile_p, jax.random.PRNGKey(0), n_ticks)
    angle, friction = oracle.errors(trace, reference, substeps)
    assert angle < ISSUE_ANGLE_TOL, f"bearing angle {angle / ARCSEC:.3g} arcsec off Radau at {substeps} substeps"
    assert friction < ISSUE_FRICTION_TOL * fs, f"friction {100 * friction / fs:.3g} % of Fs off Radau"
    angle_g, friction_g = oracle.errors(general, reference, substeps)
    assert abs(angle - angle_g) < 1e-6 * ISSUE_ANGLE_TOL and abs(friction - friction_g) < 1e-6 * ISSUE_FRICTION_TOL * fs


def test_default_substeps_accuracy(reference, run):
    substeps, fs, trace = run()
    angle, friction = oracle.errors(trace, reference, substeps)
    assert angle < DEFAULT_ANGLE_TOL, f"bearing angle {angle / ARCSEC:.3g} arcsec off Radau at {substeps} substeps"
    assert friction < DEFAULT_FRICTION_TOL * fs, f"friction {100 * friction / fs:.3g} % of Fs off Radau"


def test_plant_converges_to_radau_at_second_order(reference, run):
    """Twice the substeps, a quarter of the error (measured 0.30x from 4 to 8, 0.27x from 8 to 16)."""
    errors = {}
    for substeps in (4, 8, 16):
        s, _, trace = run(substeps)
        errors[s] = oracle.errors(trace, reference, s)[0]
    assert errors[8] < 0.4 * errors[4] and errors[16] < 0.4 * errors[8], {k: v / ARCSEC for k, v in errors.items()}
