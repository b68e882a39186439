"""The seed's test-stand reproductions: Stribeck identification, positioning, friction x4."""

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


def test_positioning_meets_the_requirement_without_hidden_effects(tmp_path):
    result = module("positioning").run(tmp_path, quick=True)
    rows = {row.quantity: row for row in result.rows}
    rms = rows["rms after the transient (default, no effect)"]
    assert rms.ours <= 2.0  # seed Table 2 requirement; the seed measured 1.4 arcsec rms
    assert rows["PtV after the transient (default, no effect)"].ours <= 6.0
    assert rows["rms after the transient (backlash)"].seed == 1.4
    assert (tmp_path / "positioning.png").exists()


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
