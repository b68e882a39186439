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

N, PRE, EXP = 3, 0.5, 0.25  # scenarios, s, s (short: CI)


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("comp")
    policy = Policy(init_mlp(jax.random.PRNGKey(7), (8, 16, 1), last_scale=0.03), "tanh", "tanh",  # acts, not chaotic
                    {"env": {"ticks_per_step": 5, "pre_roll": 0.1, "scenario_seed": TRAIN_SEED}, "algo": "test"})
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
    assert result["scenarios"] == N
    assert set(result["compensators"]) == {"classical", "lugre", "random"}
    for c in result["compensators"].values():
        assert set(c["rms_arcsec"]) == {"p50", "p90", "max"} and 0 <= c["pass_fraction"] <= 1
    assert len(result["pairs"]) == 3
    for q in result["pairs"]:
        assert {"a", "b", "median_diff_arcsec", "ci95", "wilcoxon_p", "effect_size"} <= set(q)
        assert q["ci95"][0] <= q["median_diff_arcsec"] <= q["ci95"][1]
    for name in ("results.json", "scenarios.csv", "cdf.png", "paired_differences.png"):
        assert (out / name).stat().st_size > 0


def _scenario(ss, i):
    from jaxsim.campaign.scenarios import profile_constants

    scen = ss.inputs([i])
    params = merge(ss.constants.params, jax.tree_util.tree_map(lambda x: x[0], scen.varying))
    pp = {**profile_constants(ss.spec), **{k: v[0] for k, v in scen.profile_varying.items()}}
    return params, pp, scen.key[0]


@pytest.mark.parametrize("name,compensation", [("classical", "none"), ("lugre", "lugre")])
def test_classical_and_lugre_equal_plain_simulations(run, name, compensation):
    """Oracle: jaxsim.simulate.simulate of each scenario, rms and PtV over the exposure's ticks."""
    result, out, _ = run
    sets, ids = held_out_ids(N)
    ss = sets[compensation]
    n_pre, n_exp = round(PRE * 1000), round(EXP * 1000)
    rms, ptv = [], []
    for i in ids:
        params, pp, key = _scenario(ss, i)
        e = np.asarray(simulate(ss.model, params, "field", pp, key, n_pre + n_exp).encoder_error)[n_pre:] / ARCSEC
        rms.append(np.sqrt(np.mean(e**2)))
        ptv.append(e.max() - e.min())
    rows = np.genfromtxt(out / "scenarios.csv", delimiter=",", names=True)
    np.testing.assert_allclose(rows[f"{name}_rms_arcsec"], rms, rtol=1e-5)
    np.testing.assert_allclose(rows[f"{name}_ptv_arcsec"], ptv, rtol=1e-5)
    assert result["compensators"][name]["rms_arcsec"]["max"] == pytest.approx(max(rms), rel=1e-5)


def test_learned_compensator_equals_the_policy_acting_in_the_env(run):
    """Oracle: the gymnasium env (scenario seed 0 = the held-out set) with the policy acting from its engage time."""
    _, out, model = run
    policy = load_policy(model)
    _, ids = held_out_ids(N)
    engage = policy.meta["env"]["pre_roll"]
    env = DerotatorEnv(scenario_seed=0, n_scenarios=int(ids.max()) + 1, pre_roll=engage, exposure=PRE - engage + EXP)
    n_exp_steps = round(EXP / 0.005)
    rms = []
    for i in ids:
        obs, _ = env.reset(options={"scenario": int(i)})
        errs = []
        while True:
            a = float(apply_policy(policy.layers, policy.activation, policy.output, obs.astype(np.float64)))
            obs, _, term, trunc, info = env.step(np.array([a], np.float32))
            errs.append(info["error_rms_arcsec"])
            if term or trunc:
                break
        rms.append(np.sqrt(np.mean(np.square(errs[-n_exp_steps:]))))
    rows = np.genfromtxt(out / "scenarios.csv", delimiter=",", names=True)
    # The command and the env run the same loop (jaxsim.simulate.ClosedLoop, 5-tick steps) compiled into two
    # programs (lanes batched, ticks shared or per lane), which round the track differently at the ulp; the
    # closed loop with a policy in it amplifies that (a small policy here: a large random one is chaotic).
    np.testing.assert_allclose(rows["random_rms_arcsec"], rms, rtol=1e-4)
    assert not np.allclose(rows["random_rms_arcsec"], rows["classical_rms_arcsec"], rtol=1e-3)  # it acts


def test_models_trained_on_the_held_out_seed_are_refused(tmp_path, capsys):
    policy = Policy(init_mlp(jax.random.PRNGKey(0), (8, 4, 1)), "tanh", "tanh", {"env": {"scenario_seed": 0}})
    save_policy(tmp_path / "bad.npz", policy)
    assert main(["compensators", "--models", str(tmp_path / "bad.npz"), "--n", "2", "--pre-roll", "0.5",
                 "--exposure", "0.25"]) == 2
    assert "held-out" in capsys.readouterr().err


def test_a_compensator_ships_with_the_package():
    models = shipped_models()
    assert models, "no shipped checkpoint in jaxsim/rl/data"
    for m in models:
        p = load_policy(m)
        assert p.meta["command"].startswith("derot rl train") and p.meta["env"]["scenario_seed"] != 0
