"""Smoke test of benchmarks/campaign_bench.py (a script, not a test): main(argv) on a tiny campaign."""

import importlib.util
import json
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "campaign_bench.py"


def _load():
    spec = importlib.util.spec_from_file_location("campaign_bench", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_campaign_bench_main_runs_small(tmp_path, capsys):
    bench = _load()
    out = tmp_path / "bench.json"
    assert bench.main(["--n", "8", "--exposure", "1", "--quiet", "--numpy-batch", "8", "--numpy-ticks", "20",
                       "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "scenario-steps/s" in text and "numpy vectorised step" in text and "load average" in text
    assert "general tick" in text and "specialised tick" in text and "specialised / general" in text
    report = json.loads(out.read_text(encoding="utf-8"))
    c = report["campaign"]
    assert report["ticks"] == ["general", "specialised"] and set(report["runs"]) == {"general", "specialised"}
    # The same scenarios either way; the figures agree to the rounding the quantised loop amplifies (docs/model.md,
    # "Performance": ~1e-4 of the rms at most).
    g = report["runs"]["general"]
    assert g["n_simulated"] == c["n_simulated"]
    assert g["cryostat_rms_arcsec"]["p50"] == pytest.approx(c["cryostat_rms_arcsec"]["p50"], rel=1e-3)
    assert c["n_scenarios"] == 8 and c["scenario_steps"] == c["n_simulated"] * 11_000
    assert c["wall_s"] > 0 and c["scenario_steps_per_s"] > 0 and report["numpy"]["scenario_steps_per_s"] > 0
    assert report["ratio"] > 0 and not report["full_size"]
    # automatic lanes (the default sky sweep's): one block per device just wide enough for the 8 scenarios
    assert report["lanes"] == c["chunks"]["lanes"] and report["lanes"] * len(c["devices"]) in (8, 16)
