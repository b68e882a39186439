"""Shared test helpers.

- `config_text` / `write_config`: a custom configuration (the test stand with
  sections dropped and values overridden), written into a temporary directory,
  never into the repository.
- `open_loop`: the plant alone, `plant_substep` in a `lax.scan` with the motor
  torque command held and a polynomial reference theta0 + omega0 t + alpha t^2 / 2.

The suite runs in float64: `jaxsim.enable_x64()` below, before any test module computes.

The suite shares one JAX persistent compilation cache (.pytest_cache/jax-compilation in the
checkout, unless JAX_COMPILATION_CACHE_DIR is set): the two xdist workers and the `derot`
subprocesses of the CLI tests (which inherit the variable) load what another process compiled
instead of compiling the same closed loop again. A fresh clone starts with it empty; a test that
needs its own (tests/test_campaign_run.py, tests/test_campaign_scaleout.py) sets its own.
"""

from __future__ import annotations

import json
import math
import os
from functools import partial
from pathlib import Path

import jax
import jax.numpy as jnp
import pytest

import jaxsim
from jaxsim.config import load_config, parse_config
from jaxsim.effects import Effect, Param
from jaxsim.plant import Reference, make_integrator, plant_substep

# The shared compilation cache: in this process, and in the subprocesses through the environment.
os.environ.setdefault("JAX_COMPILATION_CACHE_DIR",
                      str(Path(__file__).resolve().parents[1] / ".pytest_cache" / "jax-compilation"))
jax.config.update("jax_compilation_cache_dir", os.environ["JAX_COMPILATION_CACHE_DIR"])

# The documented path for library users: float64 on before computing (importing jaxsim does not
# switch it on; make_model would, but many tests compute without a model).
jaxsim.enable_x64()

# Friction off entirely: no dry friction (g = 0), no viscous term, no micro-damping.
NO_FRICTION = {"coulomb": 0.0, "stiction": 0.0, "viscous": 0.0, "bristle_damping": 0.0}
# Ideal sensors: no quantisation (noise is switched off with make_model(noise=False)).
IDEAL_SENSORS = {"encoder_resolution": 0.0, "motor_encoder_counts": 0.0}


def config_text(overrides: dict | None = None, drop: tuple[str, ...] = (), name: str = "custom") -> str:
    """TOML text of the test-stand configuration with `drop`ped sections and overridden values.

    `overrides` maps section -> {key: value}; units come from the test stand."""
    base = load_config("test_stand")
    overrides = overrides or {}
    unknown = set(overrides) - set(base.sections)
    if unknown:
        raise KeyError(f"config_text: no section {sorted(unknown)} in the test stand")
    lines = [f'name = "{name}"', 'axis = "rotary"']
    for section, entries in base.sections.items():
        if section in drop:
            continue
        extra = set(overrides.get(section, {})) - set(entries)
        if extra:
            raise KeyError(f"config_text: no key {sorted(extra)} in [{section}]")
        lines.append(f"[{section}]")
        for key, entry in entries.items():
            value = float(overrides.get(section, {}).get(key, entry.value))
            lines.append(f'{key} = {{ value = {value!r}, unit = {json.dumps(entry.unit)}, source = "test" }}')
    return "\n".join(lines) + "\n"


def custom_config(overrides: dict | None = None, drop: tuple[str, ...] = (), name: str = "custom"):
    """The same configuration parsed from text (no file), for hypothesis bodies."""
    return parse_config(config_text(overrides, drop, name), f"{name} (test)")


@pytest.fixture(scope="session")
def write_config(tmp_path_factory):
    """write_config(overrides, drop=(), name=...) -> Config loaded from a TOML file in a temp dir."""
    directory = tmp_path_factory.mktemp("configs")
    counter = iter(range(10**9))

    def write(overrides=None, drop=(), name="custom"):
        path = directory / f"{name}_{next(counter)}.toml"
        path.write_text(config_text(overrides, drop, name), encoding="utf-8")
        return load_config(path)

    return write


def polynomial_reference(ref_poly, t) -> Reference:
    theta0, omega0, alpha = ref_poly
    return Reference(theta0 + omega0 * t + 0.5 * alpha * t * t, omega0 + alpha * t, alpha + 0.0 * t)


@partial(jax.jit, static_argnames=("model", "n_steps"))
def run_open_loop(model, params, state0, tau_command, n_steps: int, ref_poly=(0.0, 0.0, 0.0)):
    """States after each of `n_steps` substeps (leading axis) and the mean friction of each."""
    integ = make_integrator(model, params)
    dtype = integ.h.dtype
    ref_poly = tuple(jnp.asarray(x, dtype) for x in ref_poly)
    tau_command = jnp.asarray(tau_command, dtype)

    def step(state, k):
        t0 = k.astype(dtype) * integ.h
        r0 = polynomial_reference(ref_poly, t0)
        r1 = polynomial_reference(ref_poly, t0 + integ.h)
        new, friction = plant_substep(model, params, integ, state, tau_command, t0, r0, r1)
        return new, (new, friction)

    _, (states, friction) = jax.lax.scan(step, state0, jnp.arange(n_steps))
    return states, friction


@pytest.fixture(scope="session")
def open_loop():
    return run_open_loop


# A short closed-loop run shared by test_effects and test_batching: the same static arguments
# (equal Model, profile, n_ticks) reuse one compilation of the closed loop within a session.
SHORT_PROFILE = "constant"
SHORT_TICKS = 400


def all_effects_model(config=None, noise: bool = True):
    """The test stand with every registered effect compiled in, all at their defaults."""
    from jaxsim.effects import REGISTRY
    from jaxsim.model import make_model

    return make_model(config or load_config("test_stand"), effects={name: {} for name in sorted(REGISTRY)}, noise=noise)


UNBALANCE = "test_unbalance"


class Unbalance(Effect):
    """A user's effect outside the package: the gravity torque of an off-centre instrument mass,
    A sin(theta + phase) on the gear wheel (no shipped effect models it; tests/test_user_effect.py,
    tests/test_diagnosis_outside.py)."""

    name = UNBALANCE
    summary = "gravity torque of an off-centre instrument mass, A sin(theta + phase)"
    parameters = {
        "amplitude": Param(0.0, "N m", "m g r of the off-centre mass, at the bearing", (0.0, math.inf)),
        "phase": Param(0.0, "rad", "bearing angle at which the torque is largest, less pi/2"),
    }

    def force(self, p, ctx, params, mech):
        return p["amplitude"] * jnp.sin(ctx.theta_gear + p["phase"]) * mech.gear


def small_campaign(name: str, space: str) -> str:
    """A campaign file's text: micado, one sky position (dec -40 deg, ha -1 h), a grid over the [space] lines
    given, 0.5 s pre-roll + 2 s exposures, 2 lanes, no noise (a campaign small enough for a test)."""
    return (f'name = "{name}"\nconfig = "micado"\nsampling = "grid"\nexposure = 2.0\npre_roll = 0.5\nlanes = 2\n'
            f"noise = false\n[space]\ndec = -40.0\nha = -1.0\n{space}\n")


def run_campaign_from_text(tmp_path_factory, prefix: str, filename: str, text: str):
    """Write a campaign file into a fresh directory, run it in process into DIR/base: (directory, path, spec, result)."""
    from jaxsim.campaign import load_spec, run_campaign

    directory = tmp_path_factory.mktemp(prefix)
    path = directory / filename
    path.write_text(text, encoding="utf-8")
    spec = load_spec(path)
    return directory, path, spec, run_campaign(spec, directory / "base", quiet=True)
