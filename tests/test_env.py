"""Derotator-v0: the checkers, units against the plain closed loop, determinism, options, the vector env."""

import warnings

import gymnasium
import jax
import numpy as np
import pytest

import envs
from envs.derotator import DerotatorEnv
from envs.vector import DerotatorVectorEnv, SB3VecEnv
from jaxsim import ARCSEC
from jaxsim.campaign.scenarios import profile_constants
from jaxsim.mechanics import build_mechanics
from jaxsim.params import merge
from jaxsim.rl import core
from jaxsim.simulate import simulate

# 20 steps of 5 ms after one decision from rest: the episode end is reached in the tests, and the 10 s default pre-roll
# (which amplifies the rounding differences of two compiled programs on a stick-slipping scenario) is not run
SHORT = {"exposure": 0.1, "pre_roll": 0.005, "n_scenarios": 512}


@pytest.fixture(scope="module")
def env():
    return DerotatorEnv(render_mode="rgb_array", **SHORT)


def test_gymnasium_checker_passes_without_warnings():
    from gymnasium.utils.env_checker import check_env

    e = gymnasium.make("Derotator-v0", render_mode="rgb_array")
    assert e.spec.max_episode_steps == 2000  # 10 s exposure / (5 ticks x 1 ms)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(e.unwrapped)


def test_sb3_checker_passes_without_warnings(env):
    from stable_baselines3.common.env_checker import check_env

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env, warn=True)


def test_spaces_are_float32_and_documented(env):
    assert env.action_space.dtype == np.float32 and env.action_space.shape == (1,)
    assert np.all(env.action_space.low == -1) and np.all(env.action_space.high == 1)
    assert env.observation_space.dtype == np.float32 and env.observation_space.shape == (len(core.OBSERVATION),)
    for name, _, _ in core.OBSERVATION:
        assert name.replace("_", " ").split()[0] in envs.derotator.__doc__.lower() or name in envs.derotator.__doc__


def test_action_unit_is_twice_the_stiction_over_the_ratio(env):
    # micado: Fs = 1700 N m (nominal bearing stiction, configs/micado.toml), N = 160 x 471/17 = 4432.9
    ratio = 160 * 471 / 17
    assert float(env.scales.action_torque) == pytest.approx(2 * 1700.0 / ratio, rel=1e-12)


def _huber(x2):
    return x2 if x2 <= 1 else 2 * np.sqrt(x2) - 1


def test_zero_action_reproduces_the_plain_closed_loop_and_the_reward_formula(env):
    """Oracle: jaxsim.simulate.simulate (run_ticks) on the same campaign scenario, noise key and track; the reward
    from its cryostat error (Trace.instrument_error) by two-pass numpy statistics over the episode's ticks so far."""
    # Seed 5's scenario: the env and simulate agree on its cryostat error to 1e-10 (the same loop compiled into two
    # programs; a stick-slipping scenario amplifies their rounding, and the reward is a difference of objectives).
    obs0, info = env.reset(seed=5)
    ss = env.scenarios
    scen = ss.inputs([info["scenario"]])
    params = merge(ss.constants.params, jax.tree_util.tree_map(lambda x: x[0], scen.varying))
    pp = {**profile_constants(ss.spec), **{k: v[0] for k, v in scen.profile_varying.items()}}
    k, n_steps = env.env_spec.ticks_per_step, 6
    n_pre = env.env_spec.pre_roll_ticks
    n_total = k * env.env_spec.episode_steps  # the episode's ticks
    tr = simulate(ss.model, params, "field", pp, scen.key[0], n_pre + k * n_steps)
    e = np.asarray(tr.encoder_error)
    c = np.asarray(tr.instrument_error)[n_pre:]  # the cryostat error over the episode, rad
    err = 0.1 * ARCSEC
    assert obs0[0] == pytest.approx(np.clip(e[n_pre - 1] / err, -10, 10), rel=1e-6)

    def f(m):  # the objective after m ticks: the requirement's units, 2 arcsec rms and 6 arcsec PtV
        x = c[:m]
        m2 = np.sum((x - x.mean()) ** 2)
        return _huber(m2 / (n_total * (2 * ARCSEC) ** 2)) + _huber(((x.max() - x.min()) / (6 * ARCSEC)) ** 2)

    previous = 0.0
    for j in range(n_steps):
        obs, r, term, trunc, step_info = env.step(np.zeros(1, np.float32))
        window = e[n_pre + j * k:n_pre + (j + 1) * k]
        now = f((j + 1) * k)
        assert r == pytest.approx(-env.env_spec.episode_steps * (now - previous), rel=1e-6, abs=1e-12)
        previous = now
        x = c[:(j + 1) * k]
        assert step_info["cryostat_std_arcsec"] == pytest.approx(x.std() / ARCSEC, rel=1e-6)
        assert step_info["cryostat_ptv_arcsec"] == pytest.approx((x.max() - x.min()) / ARCSEC, rel=1e-6)
        assert step_info["error_rms_arcsec"] == pytest.approx(np.sqrt(np.mean(window**2)) / ARCSEC, rel=1e-9)
        assert obs[0] == pytest.approx(np.clip(window[-1] / err, -10, 10), rel=1e-6)
        last = n_pre + (j + 1) * k - 1
        assert obs[2] == pytest.approx(np.asarray(tr.omega_ref)[last] / 1e-4, rel=1e-6)  # omega_ref / 1e-4 rad/s
        torque = float(env.scales.torque)
        assert obs[7] == pytest.approx(np.clip(np.asarray(tr.tau_command)[last] / torque, -10, 10), rel=1e-5)
        assert obs[8] == pytest.approx(np.clip(np.asarray(tr.tau_measured)[last] / torque, -10, 10), rel=1e-5)
        assert not term and not trunc


def test_the_return_telescopes_to_the_requirement_figures(env):
    """Over a whole (short) episode the rewards add up to -steps [h((std/2)^2) + h((PtV/6)^2)] - penalty sum a^2,
    std and PtV of the cryostat error over the episode's ticks (the oracle: simulate's trace of the same scenario
    for the zero action)."""
    _, info = env.reset(seed=5)
    ss = env.scenarios
    scen = ss.inputs([info["scenario"]])
    params = merge(ss.constants.params, jax.tree_util.tree_map(lambda x: x[0], scen.varying))
    pp = {**profile_constants(ss.spec), **{k: v[0] for k, v in scen.profile_varying.items()}}
    n_pre, steps = env.env_spec.pre_roll_ticks, env.env_spec.episode_steps
    tr = simulate(ss.model, params, "field", pp, scen.key[0], n_pre + 5 * steps)
    c = np.asarray(tr.instrument_error)[n_pre:] / ARCSEC
    total = 0.0
    while True:
        _, r, term, trunc, _ = env.step(np.zeros(1, np.float32))
        total += r
        if term or trunc:
            break
    expected = -steps * (_huber((c.std() / 2) ** 2) + _huber(((c.max() - c.min()) / 6) ** 2))
    assert total == pytest.approx(expected, rel=1e-6)
    assert total < 0


def test_env_steps_and_the_campaign_loop_give_the_same_trajectory(env):
    """One scenario through the environment's 5-tick steps and through `simulate` (the campaign's road,
    16-tick chunks, anchored at the same ticks): the same references at every step end and the same
    instrument angle, to the rounding of the absolute track angle (the same arithmetic, compiled into other
    kernels). The oracle is the campaign's loop, called once."""
    env.reset(seed=5)
    ss = env.scenarios
    scen = env._scenario
    params, pp = core.scenario_params(ss.constants, jax.tree_util.tree_map(lambda x: x[0], scen))
    k, n_pre, n_steps = env.env_spec.ticks_per_step, env.env_spec.pre_roll_ticks, 19  # 100 ticks: 6 anchors
    tr = simulate(ss.model, params, "field", pp, scen.key[0], n_pre + k * n_steps + 1)
    gear = np.asarray(build_mechanics(ss.model.structure, params).gear)  # instrument angle = gear . q
    state = env._state
    for j in range(n_steps):
        state, *_ = core.batched_step(env.env_spec, env.scales, ss.constants, scen, state, np.zeros(1))
        tick = n_pre + (j + 1) * k  # the next tick of the env's state
        ref = state.carry.ref
        # The track is F(t) - F(0) with F ~ 1 rad: its rounding is ~1e-16 rad, which the interpolated alpha
        # (second differences over 16 ms) amplifies to ~1e-12 rad/s^2.
        assert float(ref.theta[0]) == pytest.approx(float(tr.theta_ref[tick]), rel=0, abs=1e-15)
        assert float(ref.omega[0]) == pytest.approx(float(tr.omega_ref[tick]), rel=1e-8)
        assert float(ref.alpha[0]) == pytest.approx(float(tr.alpha_ref[tick]), rel=0, abs=1e-11)
        instrument = -float(np.asarray(state.carry.plant.dq)[0] @ gear)
        assert instrument == pytest.approx(float(tr.instrument_error[tick]), rel=0, abs=1e-15)  # rad


def test_action_adds_its_torque_before_saturation(env):
    """One step with action a from the same state: the first tick's command rises by a Fs/N exactly."""
    env.reset(seed=4)
    state = env._state
    a = 0.25
    out = {}
    for act in (0.0, a):
        st, *_ = core.batched_step(env.env_spec, env.scales, env.scenarios.constants, env._scenario, state,
                                   np.array([act]))
        out[act] = float(st.row.tau_classical[0]) + act * float(env.scales.action_torque)
    # the classical part of the last tick differs (the loop reacts), so check the first tick directly
    from jaxsim.simulate import ClosedLoop, tick_noise

    params, pp = core.scenario_params(env.scenarios.constants, jax.tree_util.tree_map(lambda x: x[0], env._scenario))
    loop = ClosedLoop(env.scenarios.model, params, "field", pp)
    carry = jax.tree_util.tree_map(lambda x: x[0], state.carry)
    k = int(state.tick[0])
    noise = tick_noise(env.scenarios.model, env._scenario.key[0], k, np.float64)
    taus = [float(loop.tick(carry, k, noise, True, np.float64(x * float(env.scales.action_torque)))[1].tau_command)
            for x in (0.0, a)]
    assert taus[1] - taus[0] == pytest.approx(a * 2 * 1700.0 / (160 * 471 / 17), rel=1e-9)
    assert abs(taus[1]) < 2.0  # below the motor's 2 N m limit: unsaturated


def test_same_seed_same_episode_other_seed_other_scenario():
    a, b = DerotatorEnv(**SHORT), DerotatorEnv(**SHORT)
    oa, ia = a.reset(seed=11)
    ob, ib = b.reset(seed=11)
    assert ia["scenario"] == ib["scenario"] and np.array_equal(oa, ob)
    acts = np.random.default_rng(0).uniform(-1, 1, (8, 1)).astype(np.float32)
    for x in acts:
        ra, rb = a.step(x), b.step(x)
        assert np.array_equal(ra[0], rb[0]) and ra[1] == rb[1]
    draws = {a.reset(seed=s)[1]["scenario"] for s in range(8)}
    assert len(draws) > 1


def test_options_fix_the_scenario_and_variables(env):
    _, info = env.reset(options={"scenario": 17})
    assert info["scenario"] == 17
    _, info2 = env.reset(seed=99, options={"scenario": 17, "variables": {"stiction_scale": 1.15, "dec": -40.0}})
    assert info2["scenario"] == 17 and info2["design"]["stiction_scale"] == 1.15 and info2["design"]["dec"] == -40.0
    with pytest.raises(ValueError, match="unknown reset option"):
        env.reset(options={"scenrio": 1})
    with pytest.raises(ValueError, match="unknown scenario variable"):
        env.reset(options={"variables": {"declination": 1.0}})
    with pytest.raises(TypeError):
        DerotatorEnv(exposur=1.0)


def test_episode_truncates_at_the_exposure_end_and_render(env):
    env.reset(seed=0)
    steps = 0
    while True:
        _, _, term, trunc, _ = env.step(np.zeros(1, np.float32))
        steps += 1
        if term or trunc:
            break
    assert trunc and not term and steps == 20  # 0.1 s / 5 ms
    img = env.render()
    assert img.dtype == np.uint8 and img.ndim == 3 and img.shape[2] == 3 and img.std() > 0


def test_vector_env_equals_a_loop_of_single_envs_across_an_autoreset():
    n = 2  # the lane count of the other vector tests: one compilation
    vec = DerotatorVectorEnv(n, **SHORT)
    single = DerotatorEnv(**SHORT)
    acts = np.random.default_rng(1).uniform(-1, 1, (23, n, 1)).astype(np.float32)
    obs, info = vec.reset(seed=5)
    v_obs, v_rew, v_final = [obs], [], None
    for t in range(23):
        obs, r, term, trunc, inf = vec.step(acts[t])
        v_rew.append(r)
        if t == 19:
            assert trunc.all() and not term.any() and inf["_final_obs"].all()
            v_final = inf["final_obs"]
        v_obs.append(obs)
    for i in range(n):
        o, si = single.reset(seed=5 + i)
        assert si["scenario"] == info["scenario"][i]
        np.testing.assert_allclose(o, v_obs[0][i], rtol=1e-6, atol=1e-6)
        for t in range(23):
            o, r, term, trunc, _ = single.step(acts[t, i])
            np.testing.assert_allclose(r, v_rew[t][i], rtol=1e-6, atol=1e-12)  # a difference of two objectives
            if t == 19:
                assert trunc
                np.testing.assert_allclose(o, v_final[i], rtol=1e-6, atol=1e-6)
                # the lane's generator continues as the single env's does after its reset(): no seed
                o, _ = single.reset()
            np.testing.assert_allclose(o, v_obs[t + 1][i], rtol=1e-6, atol=1e-6)


def test_sb3_adapter_reports_terminal_observations():
    sb = SB3VecEnv(DerotatorVectorEnv(2, **SHORT))
    sb.seed(0)
    obs = sb.reset()
    assert obs.shape == (2, len(core.OBSERVATION)) and obs.dtype == np.float32
    for _ in range(20):
        obs, rew, done, infos = sb.step(np.zeros((2, 1), np.float32))
        assert rew.shape == (2,) and len(infos) == 2
    assert done.all() and all("terminal_observation" in i and i["TimeLimit.truncated"] for i in infos)


def test_the_scenario_space_fills_each_regime_with_scenarios_that_meet_its_condition():
    """The strata of jaxsim.rl.scenarios.REGIMES: n/5 simulated scenarios each, and each scenario where it
    belongs: stick_slip has the low velocity gains; near_zenith transits 1.5-4 deg from the zenith (the plan's
    analytic zenith distance); the easy sky has neither."""
    from jaxsim.rl.scenarios import REGIMES, ScenarioSet, training_spec

    ss = ScenarioSet(training_spec(n=40))
    regime = ss.regime(ss.ids)
    names = [r[0] for r in REGIMES]
    assert {r: int(np.sum(regime == r)) for r in names} == dict.fromkeys(names, 8)
    gains = np.asarray(ss.plan.design["velocity_gain_scale"])[ss.ids]
    zenith = np.asarray(ss.plan.min_zenith_distance)[ss.ids]
    assert np.all(gains[regime == "stick_slip"] <= 0.35)
    assert np.all((zenith[regime == "near_zenith"] >= 1.5) & (zenith[regime == "near_zenith"] <= 4.0))
    easy = regime == "easy_sky"
    assert np.all(gains[easy] == 1.0) and not np.any((zenith[easy] >= 1.5) & (zenith[easy] <= 4.0))
