"""The real case: the EMPS benchmark data against the published IDIM-LS results
(shared/data/emps/README.md: 4.08 % rigid Coulomb + viscous + offset, 3.11 % with
direction-dependent friction)."""

import json

import pytest
from shared_data import emps_csv

from jaxsim.cli import main

EMPS = emps_csv()
PUBLISHED_RIGID = 0.0408
PUBLISHED_ASYMMETRIC = 0.0311


def _json(capsys):
    return json.loads(capsys.readouterr().out)


def test_compare_json_has_the_channels_the_columns_allow(capsys, tmp_path):
    assert main(["compare", str(EMPS), "--config", "emps", "--json", "--plots", str(tmp_path)]) == 0
    rep = _json(capsys)
    assert rep["config"] == "emps" and rep["runs"] == [str(EMPS)]
    assert set(rep["channels"]) == {"torque", "tracking"}  # no motor encoder, no transmission: no kinematic channel
    torque = rep["channels"]["torque"]
    assert torque["unit"] == "N" and set(torque) == {"unit", "rms", "relative_error", "noise_floor"}
    # The shipped configuration has the published M, Fv, Fc but no offset (-3.16 N): worse than 4.08 %.
    assert torque["relative_error"] > PUBLISHED_RIGID
    assert 0 < torque["noise_floor"] < torque["rms"]
    seg = rep["worst_segments"][0]
    assert set(seg) == {"run", "channel", "t_start", "t_end", "rms", "mean", "noise_floor", "excess_over_floor",
                        "significant", "angle_range", "velocity_range", "acceleration_range"}
    assert seg["excess_over_floor"] == pytest.approx(seg["rms"] / seg["noise_floor"])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["compare_torque.png", "compare_tracking.png"]


def test_rigid_model_with_offset_is_near_the_published_error(capsys, tmp_path):
    out = tmp_path / "rigid.toml"
    # A Coulomb asymmetry is a force offset while the axis moves: M q'' + Fv q' + Fc sgn(q') + offset.
    assert main(["fit", str(EMPS), "--config", "emps", "--add", "friction_asymmetry:coulomb", "--out", str(out),
                 "--json", "--no-tracking"]) == 0
    result = _json(capsys)
    assert result["after"]["torque"]["relative_error"] == pytest.approx(PUBLISHED_RIGID, abs=0.005)
    p = result["params"]
    assert p["load.inertia"]["value"] == pytest.approx(95.11, rel=0.01)
    assert p["friction.viscous"]["value"] == pytest.approx(203.5, rel=0.03)
    offset = p["friction.coulomb"]["value"] * p["friction_asymmetry.coulomb"]["value"]
    assert offset == pytest.approx(-3.16, abs=0.4)


def test_diagnose_names_direction_dependent_friction(capsys):
    assert main(["diagnose", str(EMPS), "--config", "emps", "--json", "--no-tracking"]) == 0
    result = _json(capsys)
    assert result["missing"][:1] == ["friction_asymmetry"]
    assert result["candidates"][0]["effect"] == "friction_asymmetry"
    assert result["candidates"][0]["channel"] == "torque"
    # Physically impossible fits are not named (the axis's whole friction is about 20 N): position_friction's
    # Stribeck harmonics would make the level vanish, and nothing else is named beside the asymmetry.
    by_name = {c["effect"]: c for c in result["candidates"]}
    assert not by_name["position_friction"]["plausible"] and not by_name["position_friction"]["significant"]
    assert "would vanish" in by_name["position_friction"]["implausible"]
    assert result["missing"] == ["friction_asymmetry"]
    for c in result["candidates"]:
        assert set(c["stderr"]) == set(c["params"])
        assert c["plausible"] or not c["significant"]


def test_fit_with_asymmetry_reaches_the_published_error_and_the_config_is_usable(capsys, tmp_path):
    out = tmp_path / "emps_fit.toml"
    assert main(["fit", str(EMPS), "--config", "emps", "--add", "friction_asymmetry", "--out", str(out), "--json",
                 "--no-tracking", "--plot", str(tmp_path / "steps.png")]) == 0
    result = _json(capsys)
    after = result["after"]["torque"]["relative_error"]
    assert after == pytest.approx(PUBLISHED_ASYMMETRIC, abs=0.005)
    assert after < result["before"]["torque"]["relative_error"]
    p = result["params"]
    fv, a = p["friction.viscous"]["value"], p["friction_asymmetry.viscous"]["value"]
    assert fv * (1 + a) == pytest.approx(166.7, rel=0.08)  # published Fv+
    assert fv * (1 - a) == pytest.approx(240.4, rel=0.08)  # published Fv-
    assert (tmp_path / "steps.png").stat().st_size > 0
    # The fitted configuration is a configuration: compare with it shows the error fallen.
    assert main(["compare", str(EMPS), "--config", str(out), "--json", "--no-tracking"]) == 0
    again = _json(capsys)
    assert again["channels"]["torque"]["relative_error"] == pytest.approx(after, rel=1e-6)
    assert main(["diagnose", str(EMPS), "--config", str(out), "--json", "--no-tracking"]) == 0
    assert "friction_asymmetry" not in _json(capsys)["missing"]
