"""Runs with only some of the format's optional columns (tau_motor, theta_motor, theta_ref):
compare, diagnose and fit take every input the format allows, form each channel from the
runs whose columns allow it, and say which channels were skipped and why; runs that allow
no channel are refused in one line with exit status 2 and nothing written.

Short slices of the EMPS measurement (3 s) keep the replays fast."""

import json

import numpy as np
import pytest
from shared_data import emps_csv

from jaxsim.cli import main
from jaxsim.commands.diagnosis_common import num, table, value_with_error
from jaxsim.config import load_config
from jaxsim.diagnosis import Analysis
from jaxsim.diagnosis.plan import plan_channels
from jaxsim.measurement import read_run

SECONDS = 3.0


@pytest.fixture(scope="module")
def emps():
    data = np.genfromtxt(emps_csv(), delimiter=",", names=True)
    return data[(data["t"] >= 2.0) & (data["t"] < 2.0 + SECONDS)]  # a stretch with motion both ways


def _write(path, data, columns):
    rows = np.column_stack([data[c] for c in columns])
    np.savetxt(path, rows, delimiter=",", header=",".join(columns), comments="", fmt="%.12g")
    return path


def _run(capsys, *argv):
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


def test_the_plan_names_the_runs_and_columns_a_channel_lacks():
    plan = plan_channels([{"tau_motor", "theta_ref"}, {"theta_ref"}], ["a.csv", "b.csv"], "test_stand", True)
    assert plan.formed() == ["torque", "tracking"]
    assert plan.runs["torque"] == [0]
    assert plan.skipped["torque"] == "no tau_motor column in run b.csv; formed from run a.csv"
    assert plan.skipped["kinematic"].startswith("no theta_motor column in runs a.csv, b.csv")
    assert "tracking" not in plan.skipped
    plan = plan_channels([{"theta_motor", "tau_motor"}, {"theta_motor"}], ["a.csv", "b.csv"], "test_stand", True,
                         tracking=False)
    assert plan.runs["kinematic"] == [0] and "run b.csv" in plan.skipped["kinematic"]
    assert plan.skipped["tracking"] == "not asked for (--no-tracking)"
    nothing = plan_channels([set()], ["only.csv"], "emps", False)
    assert nothing.formed() == [] and "add one of them" in nothing.missing()


@pytest.mark.parametrize("command", ["compare", "diagnose", "fit"])
def test_runs_with_t_and_theta_only_are_refused_in_one_line(tmp_path, capsys, emps, command):
    run = _write(tmp_path / "only.csv", emps, ["t", "theta"])
    out_dir = tmp_path / "out"
    extra = {"compare": ["--plots", str(out_dir)], "diagnose": [], "fit": ["--out", str(out_dir / "fit.toml")]}
    rc, out, err = _run(capsys, command, str(run), "--config", "emps", *extra[command])
    assert rc == 2
    assert len(err.strip().splitlines()) == 1
    assert "no channel can be formed from" in err and "tau_motor" in err and "theta_ref" in err
    assert not out_dir.exists()
    if command == "compare":  # compare still says what was skipped, and why
        assert "torque     skipped, no tau_motor column in run" in out
        assert "tracking   skipped, no theta_ref column in run" in out
        rc, out, err = _run(capsys, command, str(run), "--config", "emps", "--json")
        assert rc == 2 and json.loads(out)["channels"] == {}
        assert json.loads(out)["skipped"]["torque"] == f"no tau_motor column in run {run}"
    else:
        assert out == ""


def test_no_tracking_leaves_no_channel_and_says_how_to_mend(tmp_path, capsys, emps):
    run = _write(tmp_path / "notau.csv", emps, ["t", "theta", "theta_ref"])
    rc, out, err = _run(capsys, "diagnose", str(run), "--config", "emps", "--no-tracking")
    assert rc == 2 and len(err.strip().splitlines()) == 1 and "drop --no-tracking" in err


def test_compare_without_torque_reports_the_skipped_channels_and_the_progress_stays_off_stdout(
        tmp_path, capsys, emps):
    run = _write(tmp_path / "notau.csv", emps, ["t", "theta", "theta_ref"])
    rc, out, err = _run(capsys, "compare", str(run), "--config", "emps", "--json")
    assert rc == 0
    rep = json.loads(out)  # stdout is the JSON alone
    assert set(rep["channels"]) == {"tracking"}
    assert rep["skipped"]["torque"] == f"no tau_motor column in run {run}"
    assert "no transmission" in rep["skipped"]["kinematic"]
    assert "compare" in err and "steps" in err  # the progress bar, on stderr
    rc, out, err = _run(capsys, "compare", str(run), "--config", "emps", "--quiet")
    assert rc == 0 and err == ""
    assert f"torque     skipped, no tau_motor column in run {run}" in out
    line = next(ln for ln in out.splitlines() if ln.startswith("tracking "))
    assert line.count(" m ") >= 2  # rms and noise floor with their unit
    seg = next(ln for ln in out.splitlines() if "notau.csv" in ln and " t " in ln)
    assert " s " in seg and "rms" in seg and "x floor" in seg
    assert " m/s " in seg and seg.rstrip().endswith("m/s^2")  # velocity, then acceleration, on a linear axis


def test_mixed_runs_form_the_torque_channel_from_the_runs_with_torque(tmp_path, capsys, emps):
    half = len(emps) // 2
    with_tau = _write(tmp_path / "a.csv", emps[:half], ["t", "theta", "theta_ref", "tau_motor"])
    without = _write(tmp_path / "b.csv", emps[half:], ["t", "theta", "theta_ref"])
    out = tmp_path / "out" / "fit.toml"
    rc, stdout, err = _run(capsys, "fit", str(with_tau), str(without), "--config", "emps", "--out", str(out),
                           "--json", "--no-tracking", "--quiet")
    assert rc == 0, err
    result = json.loads(stdout)
    assert result["skipped"]["torque"] == f"no tau_motor column in run {without}; formed from run {with_tau}"
    assert result["fitted_on"] == ["torque"] and set(result["after"]) == {"torque"}
    assert result["params"]["load.inertia"]["unit"] == "kg"
    assert result["params"]["friction.viscous"]["unit"] == "N s/m"
    assert out.exists()
    # The table says it too: the torque row with numbers, then why one run is left out.
    rc, stdout, _ = _run(capsys, "fit", str(with_tau), str(without), "--config", "emps", "--out", str(out),
                         "--no-tracking", "--quiet")
    assert rc == 0
    assert f"(in part) skipped: no tau_motor column in run {without}" in stdout
    assert "load.inertia" in stdout and " kg" in stdout and "+-" in stdout


def test_tracking_only_diagnosis_skips_the_base_refit_and_scores_on_tracking(tmp_path, emps):
    run = _write(tmp_path / "notau.csv", emps, ["t", "theta", "theta_ref"])
    analysis = Analysis(load_config("emps"), [read_run(run)], [str(run)])
    analysis.candidates = ["friction_asymmetry"]  # one candidate: a short test
    result = analysis.diagnose()
    assert "no tau_motor column" in result["base_fit"]["skipped"]
    assert result["base_fit"]["params"] == {}
    assert result["scored_on"] == ["tracking"] and set(result["channels"]) == {"tracking"}
    (cand,) = result["candidates"]
    assert cand["effect"] == "friction_asymmetry" and cand["channel"] == "tracking"
    assert np.isfinite(cand["score"]) and 0 <= cand["explained_fraction"] <= 1


def test_tracking_only_fit_fits_the_added_effect_and_refuses_nothing_to_fit(tmp_path, capsys, emps):
    run = _write(tmp_path / "notau.csv", emps, ["t", "theta", "theta_ref"])
    out = tmp_path / "out" / "fit.toml"
    rc, _, err = _run(capsys, "fit", str(run), "--config", "emps", "--out", str(out))
    assert rc == 2 and len(err.strip().splitlines()) == 1 and "nothing to fit" in err and "--add" in err
    assert not out.exists()
    plot = tmp_path / "out" / "steps.png"
    rc, stdout, err = _run(capsys, "fit", str(run), "--config", "emps", "--add", "friction_asymmetry:coulomb",
                           "--out", str(out), "--plot", str(plot), "--json", "--quiet")
    assert rc == 0, err
    result = json.loads(stdout)
    assert result["fitted_on"] == ["tracking"] and "no tau_motor column" in result["base_fit_skipped"]
    assert [s["label"] for s in result["steps"]] == ["nominal", "+ friction_asymmetry"]
    assert set(result["params"]) == {"friction_asymmetry.coulomb"}
    assert result["after"]["tracking"]["rms"] <= result["before"]["tracking"]["rms"]
    assert out.exists() and plot.stat().st_size > 0
    assert load_config(out).effects["friction_asymmetry"]["coulomb"].value == pytest.approx(
        result["params"]["friction_asymmetry.coulomb"]["value"])


def test_numbers_are_printed_with_units_at_the_precision_they_have():
    assert num(0.0590812345, "N m") == "0.05908 N m"
    assert num(1.57, "N") == "1.570 N"
    assert value_with_error(95.19712345, 0.0801, "kg") == "95.197 +- 0.080 kg"
    assert value_with_error(9.686864396776561e-05, 6.471274999048683e-08, "rad") == "9.6869e-05 +- 6.5e-08 rad"
    assert value_with_error(-0.191234, 0.0049, "1") == "-0.1912 +- 0.0049"  # a ratio: no unit
    assert value_with_error([1.0, 2.0], [0.1, 0.2], "rad") == "[1.00 +- 0.10, 2.00 +- 0.20] rad"
    text = table({"torque": {"unit": "N m", "rms": 0.05908, "relative_error": 0.0569, "noise_floor": 0.001518}},
                 {"kinematic": "no theta_motor column in run a.csv"})
    assert "0.05908 N m" in text and "0.001518 N m" in text and "5.69 %" in text and "38.9" in text
    assert "kinematic  skipped, no theta_motor column in run a.csv" in text
