"""The seed's test-stand reproductions: Stribeck identification, positioning, friction x4."""

import json

import pytest

from jaxsim.cli import main
from jaxsim.reproduce import module
from jaxsim.reproduce.stribeck import TABLE_23


def test_stribeck_identified_back_to_table_23_within_2_percent(tmp_path):
    result = module("stribeck").run(tmp_path, quick=True)
    assert (tmp_path / "stribeck.png").stat().st_size > 10_000
    fitted = {row.quantity.split(" ")[0]: row for row in result.rows}
    for key, seed_value in TABLE_23.items():
        row = fitted[key]
        assert row.seed == seed_value
        assert row.ours == pytest.approx(seed_value, rel=0.02)  # the 2 %


def test_positioning_json_holds_the_seed_the_nominal_and_the_calibrated_stand(tmp_path, capsys):
    # The oracle is the seed's measurement (6.3.3): 1.4 arcsec rms after a ~20 arcsec start peak; the
    # calibrated stand must land in the bands around it, the nominal model (100x better) must not.
    assert main(["reproduce", "positioning", "--json", "--out", str(tmp_path)]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["name"] == "positioning" and doc["reference"].startswith("seed 6.3.3")
    assert doc["seed"] == {"rms_arcsec": 1.4, "start_peak_arcsec": 20.0, "source": doc["reference"]}
    nominal, calibrated = doc["nominal"], doc["calibrated"]
    assert 0.9 <= calibrated["rms_arcsec"] <= 2.0
    assert 10.0 <= calibrated["start_peak_arcsec"] <= 30.0
    assert nominal["rms_arcsec"] < 0.1 and nominal["start_peak_arcsec"] < 5.0  # the gap the issue names
    assert nominal["ptv_arcsec"] <= 6.0  # the nominal stand meets the requirement
    # What closes the gap, by ablation: the start peak goes with the calibrated gains, not with the backlash.
    ablations = doc["ablations"]
    assert ablations["with test_stand's gains"]["start_peak_arcsec"] < 5.0
    assert ablations["without the backlash"]["start_peak_arcsec"] > 10.0
    assert ablations["without the random friction"]["rms_arcsec"] < calibrated["rms_arcsec"]
    # The nominal gains with the effects off are the nominal model again (the effects are neutral there).
    same = ablations["with test_stand's gains, no effect (= nominal)"]
    assert same["rms_arcsec"] == pytest.approx(nominal["rms_arcsec"], rel=1e-3)
    assert doc["calibrated_realisations"]["n"] == 8
    assert (tmp_path / "positioning.png").stat().st_size > 10_000


def test_reproduce_command_writes_figure_and_markdown(tmp_path, capsys):
    md = tmp_path / "page.md"
    assert main(["reproduce", "friction-x4", "--quick", "--out", str(tmp_path / "figs"), "--markdown", str(md)]) == 0
    out = capsys.readouterr().out
    assert "friction x4" in out and "arcsec" in out
    text = md.read_text()
    result = module("friction-x4").run(tmp_path / "again", quick=True)
    levels = [row for row in result.rows if row.tolerance.startswith("<=")]
    assert len(levels) == 8 and all(row.passed for row in levels)  # the seed: "keeping the position error"
    assert "![friction-x4](figs/friction_x4.png)" in text
    assert (tmp_path / "figs" / "friction_x4.png").exists()
