"""What the campaign judges, against oracles that do not come from its own accumulators (issue 13).

- the support twist in steady sliding against T_f / k_S, with T_f the LuGre steady-state friction at the
  track's rate (jaxsim.trajectory, checked against ERFA elsewhere) from the configuration's values;
- every judged metric and budget term of results.nc against a recorded trace of the same scenario
  evaluated here with numpy, and the budget's decomposition on that trace;
- the graduation term against a cos(m theta) along the track, and a graduation error large enough to
  fail the requirement failing it (the metric can fail);
- the stratified estimate of a pass probability whose truth is known, and the bisection of the margins
  on a pass/fail boundary that is known.
"""

import dataclasses
import math

import jax
import numpy as np
import pytest
from conftest import run_campaign_from_text

from jaxsim import ARCSEC
from jaxsim.campaign import margins as margins_module
from jaxsim.campaign.results import strata_summary
from jaxsim.campaign.sampling import stratified_design
from jaxsim.campaign.scenarios import make_plan, profile_constants, scenario_inputs
from jaxsim.campaign.spec import CampaignError, parse_spec
from jaxsim.campaign.tracks import commanded_track
from jaxsim.config import load_config
from jaxsim.params import merge
from jaxsim.simulate import simulate
from jaxsim.trajectory import OMEGA_EARTH, field_rotation_rate

# Steady tracks (dec, ha at the exposure start): far from the zenith, rates of ~1e-4 rad/s, smooth sliding.
STEADY = """
name = "steady"
config = "micado"
sampling = "grid"
seed = 3
exposure = 4.0
pre_roll = 3.008
noise = false
lanes = 4
[space]
dec = { values = [-60.0, -70.0] }
ha = -2.0
support_stiffness = { values = [0.0, 1.0e8] }
"""


@pytest.fixture(scope="module")
def steady(tmp_path_factory):
    return run_campaign_from_text(tmp_path_factory, "steady", "steady.toml", STEADY)


def test_support_twist_is_the_friction_over_the_support_stiffness(steady):
    _, _, spec, result = steady
    ds = result.dataset
    f = load_config("micado").sections
    fc, fs, fv = (f["friction"][k].value for k in ("coulomb", "stiction", "viscous"))
    vs, k0 = f["friction"]["stribeck_velocity"].value, f["support"]["stiffness"].value
    for i in range(spec.n):
        design = {k: ds[k].values[i:i + 1] for k in ("dec", "ha", "pointing_error", "start_delay")}
        dec, ha0 = commanded_track(spec, {**design, "start_delay": design["start_delay"] + spec.pre_roll})
        omega = float(field_rotation_rate(dec, ha0 + OMEGA_EARTH * 0.5 * spec.exposure)[0])
        friction = fc + (fs - fc) * math.exp(-abs(omega) / vs) + fv * abs(omega)  # LuGre steady state, delta_s = 1
        k = float(ds["support_stiffness"].values[i]) or k0
        twist = -math.copysign(friction / k, omega) / ARCSEC
        # the loop holds the bearing on the track: the cryostat is off by the support's twist alone
        assert float(ds["cryostat_mean"].values[i]) == pytest.approx(twist, rel=2e-3)
        assert abs(twist) > 1.0  # arcsec: the offset the encoder cannot see
        assert float(ds["cryostat_rms"].values[i]) < 0.01 * abs(twist)  # steady: the rms about the mean is small
        assert float(ds["encoder_mean"].values[i]) == pytest.approx(0.0, abs=0.01 * abs(twist))
    soft = ds["support_stiffness"].values == 1.0e8
    ratio = ds["cryostat_mean"].values[soft] / ds["cryostat_mean"].values[~soft]
    assert ratio == pytest.approx(k0 / 1.0e8, rel=0.02)


# Everything at once, with effects: position friction, backlash, a friction step, a slew, a graduation error.
MIXED = """
name = "mixed"
config = "micado"
n = 4
seed = 5
exposure = 4.0
pre_roll = 3.008
lanes = 4
[space]
dec = { min = -40.0, max = -10.0 }
ha = { min = -1.0, max = 1.0 }
friction_factor = { min = 1.0, max = 3.0 }
friction_step = { min = 0.0, max = 0.5 }
slew_angle = { min = -2.0, max = 2.0 }
position_friction_amplitude_1 = { min = 0.0, max = 0.1 }
backlash_width = { min = 0.0, max = 20.0 }
encoder_graduation_error = { min = 0.5, max = 1.0 }
"encoder_error.order" = 20000.0
"""


@pytest.fixture(scope="module")
def mixed(tmp_path_factory):
    return run_campaign_from_text(tmp_path_factory, "mixed", "mixed.toml", MIXED)


def _recorded(spec, ids):
    plan = make_plan(spec)
    varying, pp_var, keys = scenario_inputs(plan, np.asarray(ids))
    pp_const = profile_constants(spec)

    def one(v, ppv, key):
        return simulate(plan.model, merge(plan.params, v), "field", {**pp_const, **ppv}, key, plan.n_pre + plan.n_exp)

    return plan, jax.vmap(one)(varying, pp_var, keys)


def test_results_equal_a_recorded_trace_evaluated_by_hand(mixed):
    _, _, spec, result = mixed
    ds = result.dataset
    plan, tr = _recorded(spec, range(spec.n))
    exp = slice(plan.n_pre, None)
    signals = {"cryostat": tr.instrument_error, "cold_structure": tr.cold_error, "servo": tr.servo_error,
               "support_twist": tr.support_twist, "graduation": tr.graduation_error,
               "cold_deflection": tr.cold_error - tr.instrument_error,
               "sensor_noise": tr.encoder_error - tr.servo_error}
    # the budget adds up, sample by sample, from the bodies' angles
    np.testing.assert_allclose(np.asarray(tr.servo_error + tr.graduation_error + tr.support_twist),
                               np.asarray(tr.instrument_error), rtol=0, atol=1e-15)
    tol = {"rel": 2e-3, "abs": 2e-4}  # separately compiled programs round differently; stick-slip amplifies it
    for i in range(spec.n):
        for name, x in signals.items():
            e = np.asarray(x[i, exp], np.float64) / ARCSEC
            std, ptv = float(np.std(e)), float(e.max() - e.min())
            key = name if name in ("cryostat", "cold_structure") else f"budget_{name}"
            assert float(ds[f"{key}_rms"].values[i]) == pytest.approx(std, **tol), (i, name)
            assert float(ds[f"{key}_ptv"].values[i]) == pytest.approx(ptv, **tol), (i, name)
            if key in ("cryostat", "cold_structure"):
                assert float(ds[f"{key}_mean"].values[i]) == pytest.approx(float(np.mean(e)), **tol)
        enc = np.asarray(tr.encoder_error[i, exp]) / ARCSEC
        assert float(ds["encoder_rms"].values[i]) == pytest.approx(float(np.sqrt(np.mean(enc**2))), **tol)
        cry = np.asarray(tr.instrument_error[i, exp]) / ARCSEC
        ratio = max(np.std(cry) / 2.0, (cry.max() - cry.min()) / 6.0)
        assert float(ds["requirement_ratio"].values[i]) == pytest.approx(ratio, **tol)
        assert bool(ds["passed"].values[i]) == (ratio <= 1.0 and int(ds["flags"].values[i]) == 0)
        # the settle time: the last pre-roll tick with |servo error| > 2 arcsec, from the end of the slew
        servo = np.abs(np.asarray(tr.servo_error[i, :plan.n_pre])) / ARCSEC
        late = np.nonzero(servo > 2.0)[0]
        slew = 1.875 * abs(float(ds["slew_angle"].values[i])) / float(ds["slew_rate"].values[i])
        settle = max((late[-1] + 1) * plan.model.dt - slew, 0.0) if late.size else 0.0
        assert float(ds["settle_time"].values[i]) == pytest.approx(settle, abs=2 * plan.model.dt)


def test_graduation_error_follows_the_track_and_can_fail_the_requirement(mixed, tmp_path_factory):
    _, _, spec, result = mixed
    ds = result.dataset
    plan, tr = _recorded(spec, range(spec.n))
    for i in range(spec.n):
        a = float(ds["encoder_graduation_error"].values[i])
        theta = np.asarray(tr.theta_ref[i], np.float64)  # the bearing is on the track to arcsec: m dtheta < 0.1 rad
        e = a * np.cos(20000.0 * theta[plan.n_pre:])
        assert float(ds["budget_graduation_rms"].values[i]) == pytest.approx(float(np.std(e)), rel=0.03)
    # A graduation error of 6 arcsec, which the loop servoes into the bearing, fails the requirement.
    text = MIXED.replace("encoder_graduation_error = { min = 0.5, max = 1.0 }", "encoder_graduation_error = 6.0") \
        .replace('name = "mixed"', 'name = "graduated"')
    _, _, _, bad = run_campaign_from_text(tmp_path_factory, "graduated", "graduated.toml", text)
    assert not bad.dataset["passed"].values.any()
    assert (bad.dataset["budget_graduation_rms"].values > 2.0).all()
    assert (bad.dataset["cryostat_rms"].values > 2.0).all()


# ------------------------------------------------------------------------------- strata, margins

STRATA = """
name = "strata"
sampling = "stratified"
pool = 65536
[space]
dec = { min = -80.0, max = 20.0 }
ha = { min = -3.0, max = 3.0 }
friction_factor = { min = 1.0, max = 4.0 }
[[strata]]
name = "near_zenith"
n = 300
where = { min_zenith_distance = { min = 1.5, max = 5.0 } }
[[strata]]
name = "high"
n = 300
where = { friction_factor = { min = 3.5 } }
[[strata]]
name = "rest"
n = 100
"""


class _Fake(dict):
    """The few Dataset columns strata_summary reads."""

    def __init__(self, plan, passed):
        n = plan.n
        cols = {"stratum": plan.stratum, "passed": passed, "simulated": np.ones(n, bool),
                "requirement_ratio": np.where(passed, 0.5, 2.0), "cryostat_rms": np.zeros(n),
                "cryostat_ptv": np.zeros(n), "cryostat_mean": np.zeros(n), "encoder_rms": np.zeros(n),
                "track_ptv": np.zeros(n), "peak_torque": np.zeros(n), "min_zenith_distance": np.zeros(n),
                "flags": np.zeros(n, np.int32), "flag_reason": np.array([""] * n, object), "scenario": np.arange(n)}
        super().__init__({k: _Col(v) for k, v in cols.items()})
        self.coords = {}


class _Col:
    def __init__(self, v):
        self.values = np.asarray(v)


def test_stratified_estimate_is_unbiased_where_the_truth_is_known():
    spec = parse_spec(_toml(STRATA), "strata.toml")
    plan = make_plan(spec)
    design = plan.design
    # Truth 1: pass iff friction_factor < 3 -- 2/3 of U(1, 4), whatever the sky.
    passed = design["friction_factor"] < 3.0
    rows, p, ci = strata_summary(plan, _Fake(plan, passed))
    assert passed.mean() < 0.5  # the design oversamples the high friction: the raw fraction is biased
    assert ci[0] <= 2 / 3 <= ci[1] and p == pytest.approx(2 / 3, abs=0.03)
    weights = {r["name"]: r["weight"] for r in rows}
    # friction_factor >= 3.5 is 1/6 of U(1, 4), less what the near-zenith stratum takes first
    assert weights["high"] == pytest.approx((1 - weights["near_zenith"]) / 6, rel=0.03)
    # Truth 2: pass iff the exposure stays 3 deg from the zenith: a plain Monte Carlo of the base distribution
    # (pseudo-random, not the pool's Sobol points), over the observable sky.
    from jaxsim.campaign.tracks import track_zenith_distances

    def exposure_zenith(d):
        shifted = {**d, "start_delay": d["start_delay"] + spec.pre_roll}  # the exposure alone
        return track_zenith_distances(spec, shifted, spec.exposure)[0]

    rng = np.random.default_rng(1)
    m = 1_000_000
    mc = {"dec": rng.uniform(-80, 20, m), "ha": rng.uniform(-3, 3, m), "pointing_error": np.zeros(m),
          "start_delay": np.zeros(m)}
    z = exposure_zenith(mc)
    z_all = track_zenith_distances(spec, mc, spec.pre_roll + spec.exposure)[0]
    truth = float(np.mean(z[z_all >= spec.zenith_limit] > 3.0))
    zd = exposure_zenith({k: design[k] for k in ("dec", "ha", "pointing_error", "start_delay")})
    _, p2, ci2 = strata_summary(plan, _Fake(plan, zd > 3.0))
    assert ci2[0] <= truth <= ci2[1] and p2 == pytest.approx(truth, abs=0.01)


def test_strata_are_filled_from_the_pool_and_weighed():
    spec = parse_spec(_toml(STRATA), "strata.toml")
    st = stratified_design(spec)
    assert st.weights.sum() == pytest.approx(1.0)
    assert list(np.bincount(st.stratum)) == [300, 300, 100]
    assert st.scenario_weight().sum() == pytest.approx(1.0)
    # a stratum the pool cannot fill is refused, with its name
    with pytest.raises(CampaignError, match="near_zenith"):
        stratified_design(parse_spec(_toml(STRATA.replace("pool = 65536", "pool = 8192")), "strata.toml"))
    # n from the command line scales the strata
    from jaxsim.campaign.spec import with_overrides

    small = with_overrides(spec, n=70)
    assert [s.n for s in small.strata] == [30, 30, 10]


@pytest.mark.parametrize("bad, message", [
    ('where = { nonsense = { min = 1.0 } }', "unknown quantity"),
    ('where = { friction_factor = 3.0 }', "must be { min"),
])
def test_strata_errors_name_the_key(bad, message):
    text = STRATA.replace('where = { friction_factor = { min = 3.5 } }', bad)
    with pytest.raises(CampaignError, match=message):
        parse_spec(_toml(text), "strata.toml")
    with pytest.raises(CampaignError, match="the last stratum takes the rest"):
        parse_spec(_toml(STRATA + 'where = { dec = { min = 0.0 } }\n'), "strata.toml")


def test_margin_bisection_finds_a_known_boundary(monkeypatch):
    spec = parse_spec(_toml(STRATA), "strata.toml")
    spec = dataclasses.replace(spec, margin_worst=1)
    plan = make_plan(spec)
    ids = np.arange(0, plan.n, 50)
    own_f = plan.design["friction_factor"][ids]
    f_star, k_star = 3.7, 2.2e8  # the boundary: passes iff friction factor < 3.7 and k_S > 2.2e8

    def passes(gain, k):
        return (own_f * gain < f_star) & (k > k_star)

    monkeypatch.setattr(margins_module, "_passes_at", lambda plan, ids, gain, k, sim: passes(gain, k))
    monkeypatch.setattr(margins_module, "_pair", lambda plan, ids, gain, k, own_k, sim:
                        (passes(gain, own_k), passes(np.ones(len(ids)), k)))
    found = margins_module.search_margins(plan, ids)
    f, k = found["failing_friction_factor"], found["required_support_stiffness"]
    ok = passes(np.ones(len(ids)), np.full(len(ids), 3e8))
    assert ok.any() and (~ok).any()
    # passing ones: the failing factor is f_star to the resolution; the needed k_S is k_star's (from above)
    assert f[ok] == pytest.approx(f_star, rel=0.04)
    assert (f[ok] >= f_star).all()
    assert k[ok] == pytest.approx(k_star, rel=0.08) and (k[ok] >= k_star).all()
    # failing ones (friction too high): the factor is f_star too, reached from above
    assert f[~ok] == pytest.approx(f_star, rel=0.04)
    # the campaign's own pass/fail given (as derot campaign does): the same search without the first batch
    known = margins_module.search_margins(plan, ids, passed=ok)
    for name, v in found.items():
        np.testing.assert_array_equal(known[name], v)


def _toml(text):
    import tomllib

    return tomllib.loads(text)
