"""Configurations: the shipped ones load and simulate; `derot config list/show`; bad files refused.

Every refusal must be a ConfigError whose message names the offending key, so a
user can find the line to fix.
"""

from __future__ import annotations

import json
import re

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import config_text

from jaxsim import ARCSEC
from jaxsim.cli import main
from jaxsim.config import SCHEMA, ConfigError, list_configs, load_config, parse_config
from jaxsim.model import make_model
from jaxsim.profiles import PROFILES, profile_params
from jaxsim.simulate import simulate

SHIPPED = ["emps", "micado", "micado_calibrated", "test_stand", "test_stand_calibrated"]


# --- shipped configurations ---------------------------------------------------------------

def test_the_shipped_configurations_are_listed():
    assert set(SHIPPED) <= set(list_configs())


@pytest.mark.parametrize("name", list_configs())
def test_every_shipped_configuration_loads_with_unit_and_source(name):
    config = load_config(name)
    assert config.name == name
    assert config.description
    for section, key, value, unit, source, _meaning in config.rows():
        spec = SCHEMA[section][key]
        assert unit == (spec.rotary_unit if config.axis == "rotary" else spec.linear_unit)
        assert np.isfinite(value)
        assert source.strip(), f"{section}.{key} has no source"
    model, params = make_model(config)
    assert model.structure.n_dof == 1 + sum(config.has(s) for s in ("transmission", "support", "cold_structure"))


def test_micado_and_emps_have_the_intended_structure():
    micado, emps = load_config("micado"), load_config("emps")
    assert micado.axis == "rotary"
    assert all(micado.has(s) for s in ("transmission", "support", "cold_structure"))  # 4 DOF
    assert micado.value("transmission", "pinion_teeth") == 17 and micado.value("transmission", "gear_teeth") == 471
    assert micado.value("friction", "stiction") == 1700.0  # seed Table 22
    assert emps.axis == "linear"
    assert not any(emps.has(s) for s in ("transmission", "support", "cold_structure"))  # 1 DOF, rigid
    assert emps.value("load", "inertia") == pytest.approx(95.11)
    assert emps.value("friction", "stiction") == emps.value("friction", "coulomb")  # no Stribeck identified
    assert emps.value("controller", "velocity_gain") == pytest.approx(243.45 * 35.15, rel=1e-3)


# --- derot config list / show ---------------------------------------------------------------

def test_config_list_prints_every_name_with_its_description(capsys):
    assert main(["config", "list"]) == 0
    out = capsys.readouterr().out
    lines = out.strip().splitlines()
    assert len(lines) == len(list_configs())
    for name in list_configs():
        line = next(line for line in lines if line.split()[0] == name)
        assert load_config(name).description in line


def test_config_show_prints_every_parameter_with_value_unit_source(capsys):
    assert main(["config", "show", "micado"]) == 0
    out = capsys.readouterr().out
    config = load_config("micado")
    rows = {line.split()[0]: line for line in out.splitlines() if line.split() and "." in line.split()[0]}
    for section, key, value, unit, source, _ in config.rows():
        line = rows[f"{section}.{key}"]
        assert unit in line and source in line
        assert float(line.split()[1]) == pytest.approx(value, rel=1e-9)
    assert "4 DOF" in out
    assert re.search(r"friction\.stiction\s+1700\s+N m\s+seed Table 22", out)


def test_config_show_json(capsys):
    assert main(["config", "show", "emps", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    config = load_config("emps")
    assert doc["name"] == "emps" and doc["axis"] == "linear"
    assert len(doc["parameters"]) == len(list(config.rows()))
    by_key = {f"{p['section']}.{p['key']}": p for p in doc["parameters"]}
    assert by_key["load.inertia"]["value"] == pytest.approx(95.11)
    assert by_key["load.inertia"]["unit"] == "kg"
    assert "95.1089" in by_key["load.inertia"]["source"]
    assert set(by_key["controller.position_gain"]) == {"section", "key", "value", "unit", "source", "meaning"}


def test_config_show_unknown_name_is_a_user_error(capsys):
    assert main(["config", "show", "no_such_derotator"]) == 2
    err = capsys.readouterr().err
    assert "no_such_derotator" in err and "test_stand" in err  # names the shipped ones


def test_config_help_texts(capsys):
    import argparse

    from jaxsim.commands import config as command

    parser = argparse.ArgumentParser()
    command.add_arguments(parser)
    actions = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    assert actions.help
    for name, sub in actions.choices.items():
        for action in sub._actions:
            assert action.help, f"derot config {name}: option {action.dest} has no help text"
    with pytest.raises(SystemExit):
        main(["config", "show", "--help"])
    out = capsys.readouterr().out
    assert "--json" in out and "TOML" in out


# --- a user's own TOML file where a name is accepted ------------------------------------------

def test_user_toml_file_is_accepted_where_a_name_is(tmp_path, capsys):
    path = tmp_path / "my_stand.toml"
    path.write_text(config_text({"load": {"inertia": 400.0}}, name="my_stand"), encoding="utf-8")
    config = load_config(path)
    assert config.name == "my_stand" and config.value("load", "inertia") == 400.0
    assert load_config(str(path)).value("load", "inertia") == 400.0
    assert main(["config", "show", str(path)]) == 0
    assert re.search(r"load\.inertia\s+400\s", capsys.readouterr().out)
    out = tmp_path / "run.csv"
    assert main(["simulate", "--config", str(path), "--profile", "constant", "--duration", "0.2",
                 "--out", str(out), "--quiet"]) == 0
    assert out.exists()


# --- refusals: each a ConfigError naming the key --------------------------------------------

def _edit(text: str, pattern: str, replacement: str) -> str:
    new, n = re.subn(pattern, replacement, text, count=1, flags=re.MULTILINE)
    assert n == 1, pattern
    return new


BASE = config_text()
BAD = {
    "unknown section": (BASE + '[gearbox]\nratio = { value = 3.0, unit = "1", source = "x" }\n', "gearbox"),
    "unknown key": (_edit(BASE, r"^\[load\]$", '[load]\nmass = { value = 3.0, unit = "kg", source = "x" }'),
                    "load.mass"),
    "missing key": (_edit(BASE, r"^coulomb = .*\n", ""), "friction.coulomb"),
    "missing section": (config_text(drop=("sensors",)), "sensors"),
    "missing required section with optional ones gone": (config_text(drop=("controller", "support")),
                                                        "controller"),
    "wrong unit": (_edit(BASE, r'^(inertia = \{ value = 325\.0, unit = )"kg m\^2"', r'\1"kg m2"'), "load.inertia"),
    "linear unit on a rotary axis": (_edit(BASE, r'^(damping = \{ value = 3860\.0, unit = )"N m s/rad"', r'\1"N s/m"'),
                                     "support.damping"),
    "non-numeric value": (_edit(BASE, r"^inertia = \{ value = 325\.0,", 'inertia = { value = "325",'), "load.inertia"),
    "boolean value": (_edit(BASE, r"^rate = \{ value = 1000\.0,", "rate = { value = true,"), "controller.rate"),
    "negative inertia": (config_text({"load": {"inertia": -325.0}}), "load.inertia"),
    "negative motor inertia": (config_text({"motor": {"inertia": -1e-4}}), "motor.inertia"),
    "zero support stiffness": (config_text({"support": {"stiffness": 0.0}}), "support.stiffness"),
    "zero mesh stiffness": (config_text({"transmission": {"stiffness": 0.0}}), "transmission.stiffness"),
    "Fs < Fc": (config_text({"friction": {"stiction": 100.0}}), "friction.stiction"),
    "not finite": (_edit(BASE, r"^inertia = \{ value = 325\.0,", "inertia = { value = nan,"), "load.inertia"),
    "fraction above 1": (config_text({"controller": {"velocity_feedforward": 1.5}}), "controller.velocity_feedforward"),
    "non-integer teeth": (config_text({"transmission": {"pinion_teeth": 12.5}}), "transmission.pinion_teeth"),
    "missing source": (_edit(BASE, r'^(inertia = \{ value = 325\.0, unit = "kg m\^2"), source = "test" \}',
                             r"\1 }"), "load.inertia"),
    "bad TOML": (_edit(BASE, r'^(inertia = \{ value = 325\.0, unit = "kg m\^2"),', r"\1"), "inertia"),
    "section as a plain value": (config_text(drop=("load",)).replace('axis = "rotary"\n', 'axis = "rotary"\nload = 325.0\n', 1),
                                 "load"),
    "unknown torque signal": (BASE.replace('axis = "rotary"\n', 'axis = "rotary"\ntorque_signal = "current"\n', 1),
                              "torque_signal"),
    "cold structure without support": (
        config_text(drop=("support",)) + "[cold_structure]\n"
        + "".join(f'{k} = {{ value = 1.0, unit = "{SCHEMA["cold_structure"][k].rotary_unit}", source = "x" }}\n'
                  for k in SCHEMA["cold_structure"]), "cold_structure"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_configuration_is_refused_naming_the_key(case, tmp_path):
    text, key = BAD[case]
    path = tmp_path / "bad.toml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(ConfigError) as info:
        load_config(path)
    message = str(info.value)
    assert key in message, message
    assert str(path) in message  # and the file


def test_bad_toml_message_quotes_the_line():
    text, _ = BAD["bad TOML"]
    with pytest.raises(ConfigError, match=r"not valid TOML.*line \d+: inertia = "):
        parse_config(text, "bad.toml")


def test_not_a_file_is_refused(tmp_path):
    with pytest.raises(ConfigError, match="directory"):
        load_config(tmp_path)
    binary = tmp_path / "binary.toml"
    binary.write_bytes(b"\xff\xfe\x00\x01")
    with pytest.raises(ConfigError, match="UTF-8"):
        load_config(binary)


def test_cli_reports_a_bad_file_as_one_line(tmp_path, capsys):
    path = tmp_path / "bad.toml"
    path.write_text(BAD["negative inertia"][0], encoding="utf-8")
    assert main(["config", "show", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert "load.inertia" in err and len(err.splitlines()) == 1


# --- micado and emps close the loop stably ----------------------------------------------------

def _run(name, profile, seconds, **profile_overrides):
    model, params = make_model(load_config(name))
    trace = simulate(model, params, profile, profile_params(profile, **profile_overrides),
                     jax.random.PRNGKey(0), n_ticks=int(round(seconds / model.dt)), record=True)
    return load_config(name), jax.tree_util.tree_map(np.asarray, trace)


def test_micado_tracks_the_sine_velocity_profile():
    config, tr = _run("micado", "sine-velocity", 6.0)  # the seed's test profile, 0..3 deg/s
    assert np.all(np.isfinite(tr.encoder_error)) and np.all(np.isfinite(tr.tau_command))
    assert np.max(np.abs(tr.encoder_error)) < 20 * ARCSEC  # start transient bounded
    late = tr.t >= 4.0
    assert np.sqrt(np.mean(tr.encoder_error[late] ** 2)) < 2 * ARCSEC  # the requirement, seed Table 2
    assert np.max(np.abs(tr.tau_command)) < config.value("motor", "torque_max")


def test_micado_tracks_a_slow_field_like_velocity():
    config, tr = _run("micado", "constant", 6.0, velocity=1e-4, ramp=1.0)  # ~1.4 x sidereal
    late = tr.t >= 4.0
    assert np.all(np.isfinite(tr.encoder_error))
    assert np.sqrt(np.mean(tr.encoder_error[late] ** 2)) < 0.5 * ARCSEC
    assert np.max(np.abs(tr.tau_command)) < config.value("motor", "torque_max")


def test_emps_reversal_is_stable():
    config, tr = _run("emps", "reversal", 5.0, amplitude=0.1, period=5.0)  # 0.126 m/s peak, like the data
    assert np.all(np.isfinite(tr.encoder_error))
    # No feed-forward: the error is ~ v/kp = 0.79 mm at the peak speed, and bounded.
    assert np.max(np.abs(tr.encoder_error[tr.t > 0.5])) < 1.0e-3
    assert np.max(np.abs(tr.tau_command)) <= config.value("motor", "torque_max") + 1e-9


def test_emps_follows_the_measured_closed_loop(monkeypatch):
    """Driven by the measured reference, the simulated error follows the measured one."""
    from shared_data import emps_csv

    data = emps_csv()  # fails, never skips, without the shared data
    t, theta, theta_ref, _ = np.loadtxt(data, delimiter=",", skiprows=1, max_rows=4000).T

    def measured_reference(p, tt):
        return jnp.interp(tt, p["t"], p["theta_ref"])

    monkeypatch.setitem(PROFILES, "emps-measured", (measured_reference, {}))
    model, params = make_model(load_config("emps"))
    trace = simulate(model, params, "emps-measured", {"t": jnp.asarray(t), "theta_ref": jnp.asarray(theta_ref)},
                     jax.random.PRNGKey(0), n_ticks=len(t), record=True)
    error_sim, error_meas = np.asarray(trace.encoder_error), theta_ref - theta
    rms_meas = np.sqrt(np.mean(error_meas**2))
    assert rms_meas > 1e-4  # the data move
    assert np.sqrt(np.mean((error_sim - error_meas) ** 2)) < 0.1 * rms_meas


# --- a configuration built on another (top-level `base`) ------------------------------------------

def test_calibrated_configurations_are_their_base_with_the_listed_changes():
    # Oracle: the base file's values and the derived file's own tables (read as plain TOML).
    import tomllib

    from jaxsim.config import _configs_dir

    for name, base in (("test_stand_calibrated", "test_stand"), ("micado_calibrated", "micado")):
        own = tomllib.loads((_configs_dir() / f"{name}.toml").read_text())
        derived, parent = load_config(name), load_config(base)
        assert derived.name == name and derived.description != parent.description
        for section, entries in parent.sections.items():
            for key, entry in entries.items():
                expected = own.get(section, {}).get(key, {}).get("value", entry.value)
                assert derived.value(section, key) == expected, (name, section, key)
        assert set(derived.effects) == set(own["effects"]) and not parent.effects
        for effect, table in own["effects"].items():
            for key, item in table.items():
                value = derived.effects[effect][key].value
                assert (list(value) if isinstance(value, tuple) else value) == item["value"]
                assert derived.effects[effect][key].source == item["source"]


def test_a_user_file_may_start_from_a_shipped_one_or_a_file_beside_it(tmp_path):
    (tmp_path / "a.toml").write_text('base = "test_stand"\nname = "a"\n'
                                     '[load]\ninertia = { value = 400.0, unit = "kg m^2", source = "mine" }\n'
                                     '[effects.backlash]\nwidth = { value = 1e-5, unit = "rad", source = "mine" }\n')
    (tmp_path / "b.toml").write_text('base = "a.toml"\n[effects.backlash]\n'
                                     'initial_contact = { value = -1.0, unit = "1", source = "b" }\n')
    b = load_config(tmp_path / "b.toml")
    assert b.name == "b"  # its own (the file name), not the base's
    assert b.value("load", "inertia") == 400.0 and b.value("motor", "inertia") == 2.05e-4
    assert b.effects["backlash"]["width"].value == 1e-5 and b.effects["backlash"]["initial_contact"].value == -1.0
    assert b.value("load", "inertia") == 400.0
    model, params = make_model(b)
    assert model.effects == ("backlash",) and float(params.effects["backlash"]["width"]) == 1e-5


@pytest.mark.parametrize("text, message", [
    ('base = "test_stnd"\n', "base 'test_stnd': no such configuration; did you mean 'test_stand'?"),
    ('base = 3\n', "top-level 'base' must name a configuration"),
    ('base = "loop.toml"\n', "loops"),
    ('base = "test_stand"\n[load]\ninertia = { value = -1.0, unit = "kg m^2", source = "x" }\n', "load.inertia"),
])
def test_a_bad_base_is_refused_naming_it(tmp_path, text, message):
    path = tmp_path / "loop.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=re.escape(message)):
        load_config(path)


def test_the_torque_signal_is_the_sensed_one_unless_said_and_is_inherited(tmp_path):
    """EMPS's force column is the current reference, taken at the sample instants; a fitted configuration
    written from it keeps that, and so does a file based on it."""
    assert load_config("test_stand").torque_signal == "sensed"
    assert load_config("emps").torque_signal == "instantaneous"
    (tmp_path / "mine.toml").write_text('base = "emps"\nname = "mine"\n', encoding="utf-8")
    assert load_config(tmp_path / "mine.toml").torque_signal == "instantaneous"
    from jaxsim.diagnosis.configio import fitted_config_text
    from jaxsim.model import make_model

    cfg = load_config("emps")
    _, params = make_model(cfg)
    (tmp_path / "fitted.toml").write_text(fitted_config_text(cfg, params, {}, [], "fitted", "refitted"), encoding="utf-8")
    assert load_config(tmp_path / "fitted.toml").torque_signal == "instantaneous"
