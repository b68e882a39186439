"""`Derotator-v0`: one exposure of the closed-loop MICADO derotator on a field-rotation track.

    import gymnasium, envs
    env = gymnasium.make("Derotator-v0")
    obs, info = env.reset(seed=0)                       # a scenario drawn from the training set
    obs, info = env.reset(options={"scenario": 17})     # or fixed: a plan row, and/or variables
    obs, info = env.reset(options={"scenario": 17, "variables": {"dec": -40.0, "stiction_scale": 1.2}})

## Description

The classical cascaded controller (jaxsim.controller) tracks the preset field-rotation track of a
scenario of the environment's scenario space (jaxsim.rl.scenarios.ENV_SPACE: declination, hour angle,
friction levels x0.8-1.2 and a friction factor x1-4.8, drifts and steps of the friction within the
episode, angle harmonics and a random fine-scale friction field over the raceway angle, mesh backlash,
velocity-loop gains, pointing error and start delay), drawn evenly from its regimes (REGIMES:
stick_slip, near_zenith, rate_reversal, friction_change, easy_sky; docs/rl.md gives the classical and
LuGre figures on each). On reset the loop runs alone from rest for `pre_roll` s (default 10 s, the
campaign's: the start transient and a slew are not what the requirement judges); the episode is the
following `exposure` s, during which the agent adds a compensation torque to the classical torque
command, before saturation. The LuGre compensator of `compensation="lugre"` keeps the configuration's
nominal friction: the plant's friction departs from it in every scenario. The plant stays float64
(jaxsim.simulate.ClosedLoop); observations and actions are float32.

## Decision rate

One step = `ticks_per_step` controller periods (default 5 x 1 ms: 200 Hz decisions); the action is
held over them. Default episode: 10 s pre-roll, then 10 s = 2000 steps (time limit registered as
`max_episode_steps=2000`; the env also truncates when its exposure is over).

## Action space

`Box(-1, 1, (1,), float32)`: torque a x action_torque, N m at the motor shaft, with action_torque =
2 Fs / N = twice the nominal bearing stiction over the total gear ratio (micado: 2 x 1700 N m / 4432.9
= 0.767 N m; the motor's limit is 2 N m).

## Observation space

`Box(low, high, (9,), float32)`: only what a real derotator measures (band encoder, motor encoder, torque
command, torque sensor) and the reference, each quantity divided by its unit, clipped to +-10 (sin/cos in
[-1, 1]):

| # | quantity | unit (micado value) |
|---|---|---|
| 0 | position error theta_ref - band encoder | error_scale = 0.1 arcsec (4.85e-7 rad) |
| 1 | velocity error omega_ref - motor-encoder velocity / N | Kp x error_scale = 9.7e-6 rad/s |
| 2 | reference velocity omega_ref | 1e-4 rad/s (field-rotation rates: ~1e-4) |
| 3 | reference acceleration alpha_ref | 1e-7 rad/s^2 |
| 4, 5 | sin, cos of the bearing angle (encoder; 0 at the track's start) | 1 |
| 6 | motor-encoder velocity (motor shaft) | N x 1e-4 rad/s = 0.443 rad/s |
| 7 | classical torque command (command less the action's torque, motor shaft) | Fs / N = 0.3835 N m |
| 8 | torque sensor: the measured motor torque, motor shaft | Fs / N = 0.3835 N m |

All are taken at the last controller tick of the step.

## Reward

What the requirement names, on a signal the policy does not observe (privileged: training only): the
cryostat error c = theta_ref - the cryostat's angle against the ground, support twist included (what
`derot campaign` judges). With the running statistics of c over the episode's ticks so far (M2 about
the running mean, PtV) and h(x^2) = x^2 up to x = 1, 2x - 1 beyond,
f = h(M2 / (N (2 arcsec)^2)) + h((PtV / 6 arcsec)^2), N the episode's ticks, a step's reward is
-2000 (f_after - f_before) - 0.001 a^2: the return telescopes to
-2000 [h((std_c / 2 arcsec)^2) + h((PtV_c / 6 arcsec)^2)] - 0.001 sum a^2, the requirement's rms about
the exposure mean and PtV in its own units (1 each at its limit). -1e6 if the simulation goes
non-finite. `info` carries `error_rms_arcsec` (the encoder error's rms over the step) and the cryostat
error's `cryostat_std_arcsec` and `cryostat_ptv_arcsec` over the episode so far.

## Episode end

Terminated: non-finite state or |e| > 3600 arcsec. Truncated: the exposure is over (and the
registered TimeLimit).

## Starting state, scenarios

Each reset draws a plan row uniformly from the simulated scenarios (zenith / altitude limits
respected) of the training set: the scenario space (`campaign`, default the regimes above, their
conditions taken over the episode's window) with seed `scenario_seed` (default 1; the held-out
comparison uses seed 0) and `n_scenarios` (4096) rows, spread evenly over the regimes.
`options={"scenario": i}` fixes the row, `options={"variables": {...}}` overrides scenario
variables (campaign units, jaxsim.campaign.spec.VARIABLES). `info` carries the scenario index, its
regime and its design row.

## Rendering

`render_mode="rgb_array"`: the encoder error of the episode so far against time (arcsec), with the
+-2 arcsec requirement lines, as an RGB array.

## Version history

- v0: initial version (issue 6); issue 17: the reward judges the cryostat (privileged), the torque sensor
  is observed, the scenarios are the hard regimes, the pre-roll is the campaign's 10 s.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from jaxsim import ARCSEC
from jaxsim.rl import core
from jaxsim.rl.scenarios import TRAIN_SCENARIOS, TRAIN_SEED, ScenarioSet, training_spec

EPISODE_STEPS = core.default_episode_steps()  # 2000 on micado (jaxsim.rl.core)


def build_env_parts(campaign, scenario_seed, n_scenarios, ticks_per_step, pre_roll, exposure, error_scale_arcsec,
                    action_penalty, compensation):
    """What a single and the vector env share: the scenario set, the env spec, the observation/reward
    scales and the single-env action and observation spaces."""
    scenarios = ScenarioSet(training_spec(campaign, scenario_seed, n_scenarios, compensation, pre_roll, exposure))
    env_spec = core.make_env_spec(scenarios.model, ticks_per_step, pre_roll, exposure)
    scales = core.make_scales(env_spec, scenarios.constants.params, error_scale_arcsec, action_penalty)
    action_space = spaces.Box(-1.0, 1.0, (1,), np.float32)
    observation_space = spaces.Box(core.OBS_LOW, core.OBS_HIGH, dtype=np.float32)
    return scenarios, env_spec, scales, action_space, observation_space


class DerotatorEnv(gym.Env):
    metadata = {"render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(self, render_mode: str | None = None, campaign=None, scenario_seed: int = TRAIN_SEED,
                 n_scenarios: int = TRAIN_SCENARIOS, ticks_per_step: int = core.TICKS_PER_STEP,
                 pre_roll: float = core.PRE_ROLL, exposure: float = core.EXPOSURE,
                 error_scale_arcsec: float = core.ERROR_SCALE_ARCSEC, action_penalty: float = core.ACTION_PENALTY,
                 compensation: str = "none"):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        self.render_mode = render_mode
        (self.scenarios, self.env_spec, self.scales, self.action_space,
         self.observation_space) = build_env_parts(campaign, scenario_seed, n_scenarios, ticks_per_step, pre_roll,
                                                   exposure, error_scale_arcsec, action_penalty, compensation)
        self._state = None
        self._scenario = None
        self._errors: list[float] = []

    # -- gymnasium API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        index, scenario, row = draw_scenario(self.scenarios, self.np_random, options)
        self._scenario = scenario
        self._state, obs = core.batched_reset(self.env_spec, self.scales, self.scenarios.constants, scenario)
        obs = np.asarray(obs, np.float32)[0]
        self._errors = []
        self._info = {"scenario": index, "regime": str(self.scenarios.regime(index)[0]), "design": row}
        return obs, dict(self._info)

    def step(self, action):
        if self._state is None:
            raise RuntimeError("reset() before step()")
        a = np.asarray(action, np.float64).reshape(1)
        self._state, obs, reward, terminated, e2 = core.batched_step(self.env_spec, self.scales,
                                                                     self.scenarios.constants, self._scenario,
                                                                     self._state, a)
        obs, reward, terminated, e2, step = _get(obs, reward, terminated, e2, self._state.step)
        rms = float(np.sqrt(e2[0])) / ARCSEC
        self._errors.append(rms)
        truncated = bool(step[0] >= self.env_spec.episode_steps)
        std, ptv = (float(x[0]) / ARCSEC for x in _get(*core.judge_stats(self._state.judge)))
        info = {"scenario": self._info["scenario"], "error_rms_arcsec": rms, "cryostat_std_arcsec": std,
                "cryostat_ptv_arcsec": ptv}
        return obs[0], float(reward[0]), bool(terminated[0]), truncated, info

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        return render_errors(np.asarray(self._errors), self.env_spec)


def _get(*arrays):
    import jax

    return jax.device_get(arrays)


def draw_scenario(scenarios: ScenarioSet, rng: np.random.Generator, options: dict | None):
    """(plan row index, batched inputs of one scenario, its design row) for a reset."""
    options = dict(options or {})
    unknown = sorted(set(options) - {"scenario", "variables"})
    if unknown:
        raise ValueError(f"unknown reset option '{unknown[0]}' (known: scenario, variables)")
    if options.get("scenario") is not None:
        index = int(options["scenario"])
        if index not in set(scenarios.ids.tolist()):
            raise ValueError(f"scenario {index} is not a simulated row of the scenario set (0..{scenarios.plan.n - 1}, "
                             "zenith/altitude-flagged rows excluded)")
    else:
        index = int(scenarios.ids[rng.integers(len(scenarios.ids))])
    variables = options.get("variables") or {}
    scenario = scenarios.inputs([index], variables)
    row = {k: float(v[index]) for k, v in scenarios.plan.design.items()}
    row.update({k: float(v) for k, v in variables.items()})
    return index, scenario, row


def render_errors(errors_arcsec: np.ndarray, env_spec) -> np.ndarray:
    """RGB array (H, W, 3) uint8: per-step rms encoder error against time."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6, 3), dpi=80)
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    t = np.arange(1, len(errors_arcsec) + 1) * env_spec.ticks_per_step * env_spec.model.dt
    ax.plot(t, errors_arcsec, lw=1)
    ax.axhline(2.0, color="r", ls="--", lw=0.8)
    ax.set_xlabel("time in the exposure (s)")
    ax.set_ylabel("step rms error (arcsec)")
    if len(errors_arcsec) and np.all(errors_arcsec > 0):
        ax.set_yscale("log")
    fig.tight_layout()
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[..., :3].copy()


__all__ = ["DerotatorEnv", "EPISODE_STEPS", "build_env_parts", "draw_scenario", "render_errors"]
