"""`derot compensators`: the batched held-out evaluation against independent single-scenario runs."""

import json

import jax
import numpy as np
import pytest

from envs.derotator import DerotatorEnv
from jaxsim import ARCSEC
from jaxsim.cli import main
from jaxsim.params import merge
from jaxsim.rl.compare import held_out_ids, shipped_models
from jaxsim.rl.policies import Policy, apply_policy, init_mlp, load_policy, save_policy
from jaxsim.rl.scenarios import TRAIN_SEED
from jaxsim.simulate import simulate

N, PRE, EXP = 1, 0.5, 0.25  # scenarios per regime, s, s (short: CI)
REGIMES = 5


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("comp")
    policy = Policy(init_mlp(jax.random.PRNGKey(7), (9, 16, 1), last_scale=0.03), "tanh", "tanh",  # acts, not chaotic
                    {"env": {"ticks_per_step": 5, "pre_roll": PRE, "scenario_seed": TRAIN_SEED}, "algo": "test"})
    model = tmp / "random.npz"
    save_policy(model, policy)
    out = tmp / "out"
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = main(["compensators", "--models", str(model), "--n", str(N), "--pre-roll", str(PRE), "--exposure", str(EXP),
                   "--out", str(out), "--json", "--lanes", "2"])
    assert rc == 0
    return json.loads(buf.getvalue()), out, model


def test_json_schema_and_files(run):
    result, out, _ = run
    assert result["scenarios"] == N * REGIMES
    names = {"classical", "lugre", "lugre_exact", "random"}
    assert set(result["compensators"]) == names and "lugre_exact" in result["oracle"]
    for c in result["compensators"].values():
        assert set(c["rms_arcsec"]) == {"p50", "p90", "max"} and 0 <= c["pass_fraction"] <= 1
    # against the classical controller (3) and the nominal LuGre compensator (2)
    assert {(q["a"], q["b"]) for q in result["pairs"]} == {("lugre", "classical"), ("lugre_exact", "classical"),
                                                          ("random", "classical"), ("lugre_exact", "lugre"),
                                                          ("random", "lugre")}
    for q in result["pairs"]:
        assert {"a", "b", "median_diff_arcsec", "ci95", "wilcoxon_p", "effect_size", "ptv"} <= set(q)
        assert q["ci95"][0] <= q["median_diff_arcsec"] <= q["ci95"][1]
    assert set(result["regimes"]) == {"stick_slip", "near_zenith", "rate_reversal", "friction_change", "easy_sky"}
    for reg in result["regimes"].values():
        assert reg["n"] == N and set(reg["compensators"]) == names and len(reg["pairs"]) == 5
        for c in reg["compensators"].values():
            assert {"rms_arcsec", "ptv_arcsec", "pass_fraction"} <= set(c)
    assert set(result["verdict"]) == {"random"}
    assert set(result["verdict"]["random"]) == {"hard_regimes_won", "hard_regimes_lost", "easy_sky_lost_to",
                                                "meets_target"}
    for name in ("results.json", "scenarios.csv", "cdf.png", "paired_differences.png"):
        assert (out / name).stat().st_size > 0


def _scenario(ss, i):
    from jaxsim.campaign.scenarios import profile_constants

    scen = ss.inputs([i])
    params = merge(ss.constants.params, jax.tree_util.tree_map(lambda x: x[0], scen.varying))
    pp = {**profile_constants(ss.spec), **{k: v[0] for k, v in scen.profile_varying.items()}}
    return params, pp, scen.key[0]


def _exact(params):
    """The oracle's compensator built from the scenario's merged parameters: its Fc, Fs, Fv times the friction
    factor of the friction_scale effect, the rest of the nominal curve (independent of scenarios.exact_compensator,
    which works on the design rows)."""
    from jaxsim.params import Derived

    fr, factor = params["friction"], float(params["effects"]["friction_scale"]["factor"])
    comp = dict(params["derived"].compensator)
    comp.update({k: float(fr[k]) * factor for k in ("coulomb", "stiction", "viscous")})
    return params.replace(derived=Derived(params["derived"].feedforward_inertia, comp))


@pytest.mark.parametrize("name,compensation", [("classical", "none"), ("lugre", "lugre"), ("lugre_exact", "lugre")])
def test_classical_and_lugre_equal_plain_simulations(run, name, compensation):
    """Oracle: jaxsim.simulate.simulate of each scenario; the cryostat error's (Trace.instrument_error) std about
    its mean and its PtV over the exposure's ticks."""
    result, out, _ = run
    sets, ids = held_out_ids(N, pre_roll=PRE, exposure=EXP)
    ss = sets[compensation]
    n_pre, n_exp = round(PRE * 1000), round(EXP * 1000)
    rms, ptv = [], []
    for i in ids:
        params, pp, key = _scenario(ss, i)
        if name == "lugre_exact":
            params = _exact(params)
        c = np.asarray(simulate(ss.model, params, "field", pp, key, n_pre + n_exp).instrument_error)[n_pre:] / ARCSEC
        rms.append(c.std())
        ptv.append(c.max() - c.min())
    rows = np.genfromtxt(out / "scenarios.csv", delimiter=",", names=True)
    np.testing.assert_allclose(rows[f"{name}_rms_arcsec"], rms, rtol=1e-5)
    np.testing.assert_allclose(rows[f"{name}_ptv_arcsec"], ptv, rtol=1e-5)
    assert result["compensators"][name]["rms_arcsec"]["max"] == pytest.approx(max(rms), rel=1e-5)


def test_the_oracle_differs_from_the_nominal_compensator(run):
    """The plant's LuGre levels depart from the nominal compensator's in every scenario (friction factor, level
    scales), so the oracle bound is not the nominal LuGre compensator under another name."""
    _, out, _ = run
    rows = np.genfromtxt(out / "scenarios.csv", delimiter=",", names=True)
    assert not np.allclose(rows["lugre_exact_ptv_arcsec"], rows["lugre_ptv_arcsec"], rtol=1e-6)


def test_learned_compensator_equals_the_policy_acting_in_the_env(run):
    """Oracle: the gymnasium env on the held-out plan (scenario seed 0, the same spec: the same rows) with the policy
    acting from the exposure's start, as the command engages it; the env's cryostat statistics over its episode."""
    _, out, model = run
    policy = load_policy(model)
    sets, ids = held_out_ids(N, pre_roll=PRE, exposure=EXP)
    env = DerotatorEnv(scenario_seed=0, n_scenarios=sets["none"].plan.n, pre_roll=PRE, exposure=EXP)
    assert env.scenarios.spec == sets["none"].spec
    rms, ptv = [], []
    for i in ids:
        obs, _ = env.reset(options={"scenario": int(i)})
        while True:
            a = float(apply_policy(policy.layers, policy.activation, policy.output, obs.astype(np.float64)))
            obs, _, term, trunc, info = env.step(np.array([a], np.float32))
            if term or trunc:
                break
        rms.append(info["cryostat_std_arcsec"])
        ptv.append(info["cryostat_ptv_arcsec"])
    rows = np.genfromtxt(out / "scenarios.csv", delimiter=",", names=True)
    # The command and the env run the same loop (jaxsim.simulate.ClosedLoop, 5-tick steps) compiled into two
    # programs (lanes batched, ticks shared or per lane), which round the track differently at the ulp; the
    # closed loop with a policy in it amplifies that (a small policy here: a large random one is chaotic).
    np.testing.assert_allclose(rows["random_rms_arcsec"], rms, rtol=1e-4)
    np.testing.assert_allclose(rows["random_ptv_arcsec"], ptv, rtol=1e-4)
    assert not np.allclose(rows["random_rms_arcsec"], rows["classical_rms_arcsec"], rtol=1e-3)  # it acts


def test_models_trained_on_the_held_out_seed_are_refused(tmp_path, capsys):
    policy = Policy(init_mlp(jax.random.PRNGKey(0), (9, 4, 1)), "tanh", "tanh", {"env": {"scenario_seed": 0}})
    save_policy(tmp_path / "bad.npz", policy)
    assert main(["compensators", "--models", str(tmp_path / "bad.npz"), "--n", "2", "--pre-roll", "0.5",
                 "--exposure", "0.25"]) == 2
    assert "held-out" in capsys.readouterr().err


def test_a_checkpoint_of_another_observation_width_is_refused(tmp_path, capsys):
    policy = Policy(init_mlp(jax.random.PRNGKey(0), (8, 4, 1)), "tanh", "tanh", {"env": {"scenario_seed": 1}})
    save_policy(tmp_path / "old.npz", policy)
    assert main(["compensators", "--models", str(tmp_path / "old.npz"), "--n", "1", "--pre-roll", "0.5",
                 "--exposure", "0.25"]) == 2
    err = capsys.readouterr().err
    assert "8 observation columns" in err and "retrain" in err and "Traceback" not in err


def test_a_compensator_ships_with_the_package():
    models = shipped_models()
    assert models, "no shipped checkpoint in jaxsim/rl/data"
    for m in models:
        p = load_policy(m)
        assert p.meta["command"].startswith("derot rl train") and p.meta["env"]["scenario_seed"] != 0


def _pair(a, b, diff, p):
    return {"a": a, "b": b, "median_diff_arcsec": diff, "wilcoxon_p": p}


@pytest.mark.parametrize(("easy", "weak", "meets", "lost_to"), [
    ((-0.01, 0.5), (-0.2, 1e-4), True, []),            # wins the hard regimes; on the easy sky no significant change
    ((+0.05, 1e-3), (-0.2, 1e-4), False, ["classical"]),  # wins the hard regimes but loses on the easy sky
    ((-0.01, 0.5), (-0.2, 0.02), False, []),           # one hard regime not significant at 0.01
    ((-0.01, 0.5), (+0.1, 1e-5), False, []),           # one hard regime lost against the LuGre compensator
])
def test_the_verdict_is_the_issues_target(easy, weak, meets, lost_to):
    from jaxsim.rl.compare import verdict

    hard = {r: [_pair("m", "classical", -0.3, 1e-6), _pair("m", "lugre", -0.25, 1e-6)]
            for r in ("stick_slip", "near_zenith", "rate_reversal")}
    hard["friction_change"] = [_pair("m", "classical", -0.3, 1e-6), _pair("m", "lugre", *weak)]
    regimes = {r: {"pairs": [_pair("lugre", "classical", 0.0, 0.9), *q]} for r, q in hard.items()}
    regimes["easy_sky"] = {"pairs": [_pair("m", "classical", *easy), _pair("m", "lugre", -0.01, 0.5)]}
    v = verdict({"regimes": regimes}, ["m"])["m"]
    assert v["meets_target"] is meets and v["easy_sky_lost_to"] == lost_to
    assert ("friction_change" in v["hard_regimes_won"]) is (weak[0] < 0 and weak[1] < 0.01)
    assert ("friction_change" in v["hard_regimes_lost"]) is (weak[0] > 0)
