"""Bad input to the diagnosis commands: one clear line, exit status 2, nothing written;
[effects.NAME] tables in configurations."""

import pytest
from conftest import config_text

from jaxsim.cli import main
from jaxsim.config import ConfigError, load_config, parse_config
from jaxsim.model import make_model

GOOD = "t,theta,tau_motor\n0,0,0.1\n0.001,1e-6,0.1\n0.002,2e-6,0.1\n"


@pytest.mark.parametrize("text,needle", [
    ("", "empty file"),
    ("t,tau_motor\n0,1\n", "missing required column 'theta'"),
    ("t,theta\n0,0\n0.001,abc\n", "non-numeric"),
    ("t,theta\n0,0\n0.001,nan\n", "NaN/inf"),
    ("t,theta\n0,0\n0.001,1e-6\n0.001,2e-6\n", "not strictly increasing"),
    ("t,theta\n0,0\nt,theta\n", "duplicate header"),
    ("t,theta\n0,3.1\n0.001,3.14\n0.002,-3.14\n", "wrapped angle"),
    ("t,theta\n0,0\n0.001,0.3\n", "wrong units suspected"),
])
@pytest.mark.parametrize("command", ["compare", "diagnose", "fit"])
def test_malformed_runs_are_refused_in_one_line_and_nothing_is_written(tmp_path, capsys, text, needle, command):
    good = tmp_path / "good.csv"
    good.write_text(GOOD)
    bad = tmp_path / "bad.csv"
    bad.write_text(text)
    out = tmp_path / "out"
    extra = {"compare": ["--plots", str(out)], "diagnose": [], "fit": ["--out", str(out / "fit.toml")]}[command]
    assert main([command, str(good), str(bad), "--config", "test_stand", *extra]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and needle in err and str(bad) in err
    assert not out.exists()


def _with_effects(tmp_path, table: str):
    path = tmp_path / "fx.toml"
    path.write_text(config_text(name="fx") + table)
    return path


def test_effects_tables_are_compiled_in_and_merged(tmp_path):
    path = _with_effects(tmp_path, '[effects.backlash]\nwidth = { value = 9.7e-5, unit = "rad", source = "test" }\n'
                                   '[effects.encoder_error]\ncos = { value = [1e-6, 0, 0, 0], unit = "rad", source = "t" }\n')
    cfg = load_config(path)
    model, params = make_model(cfg)
    assert model.effects == ("backlash", "encoder_error")
    assert float(params["effects"]["backlash"]["width"]) == 9.7e-5
    assert list(params["effects"]["encoder_error"]["cos"]) == [1e-6, 0, 0, 0]
    model, params = make_model(cfg, effects={"backlash": {"initial_contact": -1.0}, "mesh_ripple": {}})
    assert model.effects == ("backlash", "encoder_error", "mesh_ripple")
    assert float(params["effects"]["backlash"]["width"]) == 9.7e-5  # kept from the file
    assert float(params["effects"]["backlash"]["initial_contact"]) == -1.0
    assert make_model(load_config("test_stand"))[0].effects == ()  # no table: as before


@pytest.mark.parametrize("table,needle", [
    ('[effects.nonsense]\nx = { value = 1, unit = "1", source = "t" }\n', "unknown effect"),
    ('[effects.backlash]\nwidht = { value = 1e-5, unit = "rad", source = "t" }\n', "unknown parameter"),
    ('[effects.backlash]\nwidth = { value = 1e-5, unit = "arcsec", source = "t" }\n', "unit 'arcsec'"),
    ('[effects.backlash]\nwidth = { value = -1e-5, unit = "rad", source = "t" }\n', "width must be >= 0"),
    ('[effects.backlash]\nwidth = { value = "big", unit = "rad", source = "t" }\n', "must be a number"),
    ('[effects.backlash]\nwidth = { value = 1e-5, unit = "rad", source = "" }\n', "empty source"),
])
def test_bad_effects_tables_are_refused(tmp_path, table, needle):
    with pytest.raises(ConfigError, match=needle):
        load_config(_with_effects(tmp_path, table))


def test_an_effect_needing_a_transmission_is_refused_without_one():
    text = config_text(name="direct", drop=("transmission",)) + \
        '[effects.backlash]\nwidth = { value = 1e-5, unit = "rad", source = "t" }\n'
    with pytest.raises(ConfigError, match="transmission"):
        parse_config(text, "direct")
