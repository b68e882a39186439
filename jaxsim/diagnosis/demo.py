"""Test-stand runs with hidden effects: data to rehearse (and test) the diagnosis loop on.

A *scenario* is a set of runs of the test stand in closed loop with one or two
effects hidden in the plant, sensor noise as configured (band encoder 0.01 arcsec
rms and its 0.005 arcsec step, 20-bit motor encoder, torque noise 5 mN m), and
the friction 5-10 % off the configuration's values, so that a diagnosis must
refit the friction before it may blame an effect. The truth (the configuration,
the true friction, the hidden effects and their parameters) is written to
`truth.json` beside the runs, never into them.

The runs (1 kHz, `RUN_PLAN`):
- `fast_pos`, `fast_neg`: constant +-0.3 rad/s for 23 s, more than a full
  revolution after the 1 s ramp. 0.3 rad/s is 17 deg/s, above the derotator's
  3 deg/s: at the stand's field-rotation rates a revolution takes hours, and
  angle-periodic effects (friction over angle, band-encoder errors) need the
  whole circle. The speeds are documented here and in docs/diagnosis.md.
- `slow_pos`, `slow_neg`: constant +-0.01 rad/s for 6 s (the Stribeck region,
  the motor cogging at 19 Hz inside the analysis band).
- `reversal`: theta = 0.05 rad sin(2 pi t / 6 s) from rest, 12 s: reversals
  (backlash, stiction).
- `sine`: the seed's sine-velocity positioning profile, peak 2.5e-3 rad/s
  (0.145 deg/s), period 12 s, 12 s.

All runs are simulated as one batch (`jax.vmap`) with the measured-reference table
profile (`jaxsim.diagnosis.tracking`), so the closed loop compiles once for every
scenario.
"""

from __future__ import annotations

from functools import partial
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from jaxsim.config import load_config
from jaxsim.effects import REGISTRY
from jaxsim.files import write_json
from jaxsim.measurement import SPEC_COLUMNS, UNITS_ROTARY, Run, trace_columns, write_run
from jaxsim.model import make_model
from jaxsim.profiles import PROFILES, evaluate, profile_params
from jaxsim.simulate import initial_carry, run_ticks

from .demo_outside import OUTSIDE_HIDDEN, outside
from .tracking import PROFILE, reference_profile

RATE_HZ = 1000.0
# name -> (profile, parameters, duration s)
RUN_PLAN = {
    "fast_pos": ("constant", {"velocity": 0.3, "ramp": 1.0}, 23.0),
    "fast_neg": ("constant", {"velocity": -0.3, "ramp": 1.0}, 23.0),
    "slow_pos": ("constant", {"velocity": 0.01, "ramp": 1.0}, 6.0),
    "slow_neg": ("constant", {"velocity": -0.01, "ramp": 1.0}, 6.0),
    "reversal": ("reversal", {"amplitude": 0.05, "period": 6.0, "phase": -np.pi / 2}, 12.0),
    "sine": ("sine-velocity", {"velocity": 2.5e-3, "period": 12.0}, 12.0),
}
# The friction of the plant against the configuration's (5-10 % off: the diagnosis must refit it).
FRICTION_OFF = {"coulomb": 1.08, "stiction": 0.94, "viscous": 1.06}
# Hidden-effect magnitudes per registered effect: physical, and clear of the noise.
HIDDEN = {
    "position_friction": {"coulomb_cos": [0.0, 0.08, 0.0, 0.12], "coulomb_sin": [0.1, 0.0, 0.0, 0.0]},
    "friction_asymmetry": {"coulomb": 0.08, "viscous": 0.1},
    "backlash": {"width": 9.7e-5, "initial_contact": -1.0},
    "mesh_ripple": {"amplitude": [15.0, 0.0], "phase": [0.5, 0.0]},
    "motor_cogging": {"amplitude": [0.02, 0.0], "phase": [0.3, 0.0]},
    "encoder_error": {"cos": [2.4e-6, 0.0, 0.0, 0.0], "sin": [0.0, 1.5e-6, 0.0, 0.0]},
    "friction_scale": {"profile_time": [0.0, 23.0], "profile_factor": [1.0, 1.3]},
    # The calibrated stand's HD friction (test_stand_calibrated) with a small viscous part: 0.03 N m on the fast runs
    # (0.3 rad/s at the bearing, 592 rad/s at the motor).
    "harmonic_drive_friction": {"coulomb": 0.088, "viscous": 5e-5},
    "transmission_error": {"amplitude": [1.45e-4, 0.0], "phase": [0.4, 0.0]},  # ~1 arcmin ptv at the HD output
    # A field the diagnosis's harmonics resolve (random_friction.DIAGNOSIS_HARMONICS at l = 0.15 rad), 47 % of its
    # variance beyond position_friction's 4 harmonics.
    "random_friction": {"amplitude": 0.1, "correlation_length": 0.15, "seed": 5},
}
PAIR = ("position_friction", "backlash")


def scenarios() -> dict[str, dict]:
    """The default scenarios: none, one per registered effect with a HIDDEN entry, and a pair."""
    out = {"none": {}}
    for name in sorted(REGISTRY):
        if name in HIDDEN:
            out[name] = {name: HIDDEN[name]}
    out["pair"] = {n: HIDDEN[n] for n in PAIR}
    # Effects the library does not define (jaxsim.diagnosis.demo_outside): the diagnosis must say so.
    for name, hidden in OUTSIDE_HIDDEN.items():
        out[name.removeprefix("demo_")] = {name: hidden}
    return out


def _reference_tables(rate_hz: float, plan: dict):
    n_max = int(round(max(d for _, _, d in plan.values()) * rate_hz))
    tables, lengths = [], []
    size = 1 << int(np.ceil(np.log2(n_max + 2)))
    for profile, pp, duration in plan.values():
        n = int(round(duration * rate_hz))
        t = np.arange(n_max) / rate_hz
        ref = evaluate(PROFILES[profile][0], profile_params(profile, **pp), jnp.asarray(t))
        theta = np.asarray(ref.theta)
        table = reference_profile(t, theta)
        pad = size - table["theta"].shape[0]
        table = {k: (jnp.concatenate([v, jnp.full(pad, v[-1])]) if v.ndim else v) for k, v in table.items()}
        tables.append(table)
        lengths.append(n)
    batch = {k: jnp.stack([tb[k] for tb in tables]) for k in tables[0]}
    return batch, lengths, n_max


@partial(jax.jit, static_argnames=("model", "n_ticks"))
def _simulate_batch(model, params, profile_p, keys, n_ticks: int):
    def one(pp, key):
        carry = initial_carry(model, params, PROFILE, pp)
        _, trace = run_ticks(model, params, PROFILE, pp, key, carry, 0, n_ticks, True)
        return trace

    return jax.vmap(one)(profile_p, keys)


def simulate_scenario(hidden: dict[str, dict], seed: int = 0, config: str = "test_stand",
                      friction_off: dict | None = None, plan: dict | None = None) -> tuple[dict[str, dict], dict]:
    """Runs {name: columns} and the truth of one scenario; `plan`: the runs, as RUN_PLAN (its default)."""
    with outside(hidden):
        return _simulate_scenario(hidden, seed, config, friction_off, RUN_PLAN if plan is None else plan)


def _simulate_scenario(hidden, seed, config, friction_off, plan):
    cfg = load_config(config)
    if cfg.effects:
        raise ValueError(f"demo data are made from a configuration without effects; {config} has {list(cfg.effects)}")
    effects = {name: {} for name in sorted(REGISTRY)}  # all compiled in: one compilation for every scenario
    for name, ov in hidden.items():
        effects[name] = ov
    model, params = make_model(cfg, effects=effects, noise=True)
    factors = FRICTION_OFF if friction_off is None else friction_off
    params = params.replace(friction={k: v * factors.get(k, 1.0) for k, v in params["friction"].items()})
    if model.dt != 1.0 / RATE_HZ:
        raise ValueError(f"demo data need a {RATE_HZ:g} Hz controller")
    batch, lengths, n_max = _reference_tables(RATE_HZ, plan)
    keys = jax.random.split(jax.random.PRNGKey(seed), len(plan))
    traces = _simulate_batch(model, params, batch, keys, n_max)
    runs = {}
    for i, name in enumerate(plan):
        tr = jax.tree_util.tree_map(lambda x, i=i: np.asarray(x[i]), traces)
        cols = trace_columns(tr)
        # Only what a test stand measures: the simulation's true angles and friction stay out of the runs.
        runs[name] = {k: cols[k][: lengths[i]] for k in SPEC_COLUMNS}
    truth = {
        "config": cfg.name,
        "hidden_effects": {n: {k: np.asarray(v).tolist() for k, v in params["effects"][n].items()} for n in hidden},
        "outside_library": [n for n in hidden if n in OUTSIDE_HIDDEN],
        "friction_true": {k: float(v) for k, v in params["friction"].items()},
        "friction_config": {k: e.value for k, e in cfg.sections["friction"].items()},
        "seed": seed,
        "runs": {n: {"profile": p, "params": pp, "duration_s": d} for n, (p, pp, d) in plan.items()},
    }
    return runs, truth


def write_scenario(outdir: str | Path, hidden: dict[str, dict], seed: int = 0, config: str = "test_stand") -> dict:
    """Write the runs of one scenario (RUN.csv + RUN.json each) and truth.json; returns the truth."""
    outdir = Path(outdir)
    runs, truth = simulate_scenario(hidden, seed, config)
    for name, cols in runs.items():
        profile, pp, duration = RUN_PLAN[name]
        sidecar = {"config": config, "description": f"derot demo-data: {name} ({profile} {pp}, {duration:g} s), "
                                                    "hidden effects in truth.json",
                   "sign_convention": "counter-clockwise positive", "axis": "rotary",
                   "units": {c: UNITS_ROTARY[c] for c in cols}, "source": "simulation (derot demo-data)"}
        write_run(outdir / f"{name}.csv", cols, sidecar, comments=["derot demo-data (truth in truth.json)"])
    write_json(outdir / "truth.json", truth)
    return truth


def as_runs(runs: dict[str, dict]) -> list[Run]:
    """In-memory `Run`s of simulated columns (as `read_run` would give them back)."""
    return [Run(Path(f"{name}.csv"), cols, {"axis": "rotary", "config": "test_stand"}, 1) for name, cols in runs.items()]
