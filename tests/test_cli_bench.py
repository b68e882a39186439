"""`derot bench`: the JSON report has the issue's shape; options are checked (tiny sizes here)."""

import json

import pytest

from jaxsim.bench import cpu_description, cpu_line, format_report, targets
from jaxsim.cli import main

TINY = ["--batches", "2", "--ticks", "20", "--repeat", "1", "--seconds", "0.02", "--error-batch", "2",
        "--error-ticks", "30", "--devices", "1"]  # 1: no XLA_FLAGS change in the test process


def test_bench_json_report(capsys):
    assert main(["bench", *TINY, "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    rows = report["results"]
    seen = {(r["impl"], r["dtype"], r["batch"]) for r in rows}
    for batch in (2,):  # one batch size: every (impl, dtype) compiles its own program
        for dtype in ("float64", "float32"):
            assert {("jax", dtype, batch), ("jax-specialised", dtype, batch), ("numpy-vectorised", dtype, batch)} <= seen
        assert ("numpy-loop", "float64", batch) in seen
    assert ("numpy-loop", "float32", 2) not in seen  # Python floats are float64
    for r in rows:
        assert r["scenario_steps_per_s"] > 0 and r["finite"]
        if r["impl"] in ("jax", "jax-specialised"):
            assert r["compile_s"] > 0 and r["devices"] >= 1
    assert report["machine"]["cores"] >= 1 and "xla_flags" in report["machine"]
    err = report["float32_error"]
    assert 0 <= err["max_abs_rms_difference_arcsec"] < 0.01  # float32 keeps arcsec-level errors (error state)
    assert report["targets"]["jax_float64_batch_10000"] is None  # not run at 10 000 here
    text = format_report(report)
    assert "float32 vs float64" in text and "numpy-loop" in text and "jax-spec" in text
    assert cpu_line(report["machine"]) in text  # the CPU and its vector extensions beside the figures


# Excerpts of /proc/cpuinfo as Linux writes them (one processor entry; flags shortened).
EPYC = """processor\t: 0
vendor_id\t: AuthenticAMD
model name\t: AMD EPYC 7B13 64-Core Processor
flags\t\t: fpu vme sse sse2 ssse3 fma cx16 sse4_1 sse4_2 popcnt aes xsave avx f16c rdrand avx2 bmi2
"""
XEON = """processor\t: 0
model name\t: Intel(R) Xeon(R) Platinum 8375C CPU @ 2.90GHz
flags\t\t: fpu sse4_2 avx fma avx2 avx512f avx512dq avx512cd avx512bw avx512vl
processor\t: 1
model name\t: Intel(R) Xeon(R) Platinum 8375C CPU @ 2.90GHz
flags\t\t: fpu sse4_2 avx fma avx2 avx512f avx512dq avx512cd avx512bw avx512vl
"""
GRAVITON = """processor\t: 0
BogoMIPS\t: 243.75
Features\t: fp asimd evtstrm aes pmull sha1 sha2 crc32 atomics fphp asimdhp cpuid sve sve2
CPU implementer\t: 0x41
"""


def test_the_cpu_is_described_with_its_vector_extensions():
    epyc = cpu_description(EPYC)
    assert epyc == {"cpu": "AMD EPYC 7B13 64-Core Processor", "vector_extensions": ["SSE4.2", "AVX", "AVX2", "FMA"]}
    assert cpu_line(epyc) == "AMD EPYC 7B13 64-Core Processor (SSE4.2 AVX AVX2 FMA, no AVX-512)"
    xeon = cpu_description(XEON)
    assert xeon["vector_extensions"] == ["SSE4.2", "AVX", "AVX2", "FMA", "AVX-512F", "AVX-512DQ", "AVX-512VL"]
    assert "no AVX-512" not in cpu_line(xeon)
    arm = cpu_description(GRAVITON)
    assert arm == {"cpu": None, "vector_extensions": ["NEON", "SVE", "SVE2"]}
    assert cpu_line({"cpu": "aarch64", "vector_extensions": None}) == "aarch64 (vector extensions unknown)"


def test_targets_are_judged_at_batch_10000():
    # 2 pinned workers at 1e7 steps/s together: 200 ns per step and core; specialised at 2e7: 100 ns.
    rows = [{"impl": "jax", "dtype": "float64", "batch": 10_000, "scenario_steps_per_s": 1e7, "workers": 2,
             "devices": 1},
            {"impl": "jax-specialised", "dtype": "float64", "batch": 10_000, "scenario_steps_per_s": 2e7,
             "workers": 2, "devices": 1},
            {"impl": "numpy-vectorised", "dtype": "float64", "batch": 10_000, "scenario_steps_per_s": 5e5}]
    t = targets(rows)
    assert t["general_ns_per_step_and_core"] == pytest.approx(200.0)
    assert t["specialised_ns_per_step_and_core"] == pytest.approx(100.0) and t["ns_per_step_met"]
    assert t["speedup_met"] and t["speedup_vs_numpy_vectorised"] == pytest.approx(20.0)
    rows[1]["scenario_steps_per_s"] = 1.25e7  # 160 ns per step and core: above the 150 ns target
    assert targets(rows)["ns_per_step_met"] is False


@pytest.mark.parametrize("bad", [["--batches", "0"], ["--batches", "a,b"], ["--ticks", "-3"]])
def test_bench_rejects_bad_numbers(bad):
    with pytest.raises(SystemExit) as exc:
        main(["bench", *bad])
    assert exc.value.code == 2


def test_bench_rejects_unknown_dtype(capsys):
    assert main(["bench", "--dtypes", "float16", "--devices", "1"]) == 2
    assert "float16" in capsys.readouterr().err
