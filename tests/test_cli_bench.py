"""`derot bench`: the JSON report has the issue's shape; options are checked (tiny sizes here)."""

import json

import pytest

from jaxsim.bench import format_report, targets
from jaxsim.cli import main

TINY = ["--batches", "1,2", "--ticks", "20", "--repeat", "1", "--seconds", "0.02", "--error-batch", "2",
        "--error-ticks", "30", "--devices", "1"]  # 1: no XLA_FLAGS change in the test process


def test_bench_json_report(capsys):
    assert main(["bench", *TINY, "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    rows = report["results"]
    seen = {(r["impl"], r["dtype"], r["batch"]) for r in rows}
    for batch in (1, 2):
        for dtype in ("float64", "float32"):
            assert ("jax", dtype, batch) in seen and ("numpy-vectorised", dtype, batch) in seen
        assert ("numpy-loop", "float64", batch) in seen
    assert ("numpy-loop", "float32", 1) not in seen  # Python floats are float64
    for r in rows:
        assert r["scenario_steps_per_s"] > 0 and r["finite"]
        if r["impl"] == "jax":
            assert r["compile_s"] > 0 and r["devices"] >= 1
    assert report["machine"]["cores"] >= 1 and "xla_flags" in report["machine"]
    err = report["float32_error"]
    assert 0 <= err["max_abs_rms_difference_arcsec"] < 0.01  # float32 keeps arcsec-level errors (error state)
    assert report["targets"]["jax_float64_batch_10000"] is None  # not run at 10 000 here
    text = format_report(report)
    assert "float32 vs float64" in text and "numpy-loop" in text


def test_targets_are_judged_at_batch_10000():
    rows = [{"impl": "jax", "dtype": "float64", "batch": 10_000, "scenario_steps_per_s": 4e7},
            {"impl": "numpy-vectorised", "dtype": "float64", "batch": 10_000, "scenario_steps_per_s": 2e6}]
    t = targets(rows)
    assert t["rate_met"] and t["speedup_met"] and t["speedup_vs_numpy_vectorised"] == pytest.approx(20.0)


@pytest.mark.parametrize("bad", [["--batches", "0"], ["--batches", "a,b"], ["--ticks", "-3"]])
def test_bench_rejects_bad_numbers(bad):
    with pytest.raises(SystemExit) as exc:
        main(["bench", *bad])
    assert exc.value.code == 2


def test_bench_rejects_unknown_dtype(capsys):
    assert main(["bench", "--dtypes", "float16", "--devices", "1"]) == 2
    assert "float16" in capsys.readouterr().err
