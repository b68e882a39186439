"""Measurement files: a simulated run reads back; every malformed case is refused clearly."""

import json

import numpy as np
import pytest

from jaxsim.measurement import MeasurementError, read_run, write_run

GOOD = "# a comment\nt,theta,tau_motor\n0,0.0,0.1\n0.001,1e-5,0.2\n0.002,2e-5,0.3\n"


def _write(tmp_path, text, sidecar=None, name="run.csv"):
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    if sidecar is not None:
        p.with_suffix(".json").write_text(json.dumps(sidecar) if isinstance(sidecar, dict) else sidecar)
    return p


def test_reads_a_good_file_with_comments_and_any_column_order(tmp_path):
    run = read_run(_write(tmp_path, "# c\ntau_motor,extra,theta,t\n1,9,0,0\n2,9,1e-6,0.5\n"))
    assert np.allclose(run["t"], [0, 0.5]) and np.allclose(run["tau_motor"], [1, 2]) and "extra" in run


def test_round_trip_of_written_columns(tmp_path):
    cols = {"t": np.arange(5) * 1e-3, "theta": np.linspace(0, 1e-4, 5) + np.pi / 3, "tau_motor": np.ones(5)}
    path = write_run(tmp_path / "sim.csv", cols, {"config": "test_stand"})
    run = read_run(path)
    for k, v in cols.items():
        assert np.array_equal(run[k], v)  # %.17g round-trips float64 exactly
    assert run.sidecar["config"] == "test_stand"


@pytest.mark.parametrize("text,needles", [
    ("", ["empty file"]),
    ("# only comments\n", ["empty file"]),
    ("t,theta\n", ["no data rows"]),
    ("t,tau_motor\n0,1\n", ["missing required column 'theta'"]),
    ("t,theta,theta\n0,0,0\n", [":1:3:", "duplicate column 'theta'"]),
    ("t,theta\n0,0\nt,theta\n1,0\n", [":3:", "duplicate header"]),
    ("t,theta\n0,0\n0.001,abc\n", [":3:2:", "non-numeric", "abc"]),
    ("t,theta\n0,0\n0.001,nan\n", [":3:2:", "NaN/inf"]),
    ("t,theta\n0,0\n0.001,inf\n", [":3:2:", "NaN/inf"]),
    ("t,theta\n0,0\n0.001,1e-6\n0.001,2e-6\n", [":4:1:", "not strictly increasing"]),
    ("t,theta\n0,3.1\n0.001,3.1400\n0.002,-3.14\n", [":4:2:", "wrapped angle"]),
    ("t,theta\n0,0\n0.001,0.3\n", [":3:2:", "wrong units suspected"]),
    ("t,theta\n0,0\n0.001\n", [":3:", "fields"]),
])
def test_malformed_files_are_refused_with_line_and_column(tmp_path, text, needles):
    path = _write(tmp_path, text)
    with pytest.raises(MeasurementError) as exc:
        read_run(path)
    message = str(exc.value)
    assert str(path) in message
    for needle in needles:
        assert needle in message
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.csv"]  # nothing written


@pytest.mark.parametrize("sidecar,needle", [
    ("{not json", "not valid JSON"),
    ({"format": "something-else", "version": 1}, "format"),
    ({"format": "derot-measurement", "version": 7}, "version"),
    ({"format": "derot-measurement", "version": 1, "units": {"theta": "deg"}}, "'deg'"),
])
def test_bad_sidecars_are_refused(tmp_path, sidecar, needle):
    with pytest.raises(MeasurementError, match=needle):
        read_run(_write(tmp_path, GOOD, sidecar))


def test_the_shipped_emps_data_reads(tmp_path):
    from shared_data import emps_csv

    run = read_run(emps_csv())
    assert run.axis == "linear" and len(run["t"]) == 24841
