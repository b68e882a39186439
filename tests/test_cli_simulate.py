"""`derot simulate` writes a measurement-format run; bad input writes nothing."""

import csv
import json

import numpy as np
import pytest

from jaxsim.cli import COMMANDS, build_parser, main
from jaxsim.measurement import SPEC_COLUMNS


def _read(path):
    with open(path) as f:
        lines = [line for line in f if not line.startswith("#")]
    header = lines[0].strip().split(",")
    data = np.array([[float(x) for x in row] for row in csv.reader(lines[1:])])
    return header, data


@pytest.mark.parametrize("profile,extra", [
    ("constant", ["--velocity", "0.02"]),
    ("sine-velocity", ["--velocity", "0.05", "--period", "4"]),
    ("reversal", ["--amplitude", "0.002", "--period", "1"]),
    ("chirp", ["--amplitude", "1e-5", "--f0", "1", "--f1", "5"]),
])
def test_simulate_writes_every_spec_column(tmp_path, profile, extra):
    out = tmp_path / "run.csv"
    rc = main(["simulate", "--config", "test_stand", "--profile", profile, *extra, "--duration", "1.5",
               "--effect", "backlash:width=4.8e-5", "--seed", "3", "--out", str(out), "--quiet"])
    assert rc == 0
    header, data = _read(out)
    for column in SPEC_COLUMNS:
        assert column in header
    col = {name: data[:, i] for i, name in enumerate(header)}
    assert np.all(np.diff(col["t"]) > 0)
    assert len(col["t"]) == 1500  # 1.5 s at the 1 kHz controller rate
    assert np.all(np.isfinite(data))
    # theta follows theta_ref to within arcsec-level errors (the loop is closed).
    assert np.max(np.abs(col["theta"] - col["theta_ref"])) < 1e-3
    sidecar = json.loads(out.with_suffix(".json").read_text())
    assert sidecar["format"] == "derot-measurement" and sidecar["version"] == 1
    assert sidecar["config"] == "test_stand"
    assert sidecar["simulation"]["profile"] == profile
    assert sidecar["simulation"]["effects"]["backlash"]["width"] == pytest.approx(4.8e-5)
    assert sidecar["simulation"]["seed"] == 3
    assert sidecar["configuration"]["load"]["inertia"]["unit"] == "kg m^2"


def test_constant_profile_unwrapped_angle(tmp_path):
    # 0.1 rad/s (the motor near 1900 rpm) for 70 s passes 2 pi: the written angle keeps growing.
    out = tmp_path / "fast.csv"
    assert main(["simulate", "--profile", "constant", "--velocity", "0.1", "--duration", "70",
                 "--rate", "100", "--no-noise", "--out", str(out), "--quiet"]) == 0
    header, data = _read(out)
    theta, t = data[:, header.index("theta")], data[:, header.index("t")]
    assert theta[-1] > 2 * np.pi and np.all(np.diff(theta[t > 2.0]) > 0)  # after the 2 s raised-cosine start
    assert len(theta) == 7000  # decimated to 100 Hz


@pytest.mark.parametrize("argv,needle", [
    (["--effect", "no_such_effect"], "no_such_effect"),
    (["--effect", "backlash:depth=1"], "depth"),
    (["--effect", "backlash:width=abc"], "width"),
    (["--config", "no_such_config"], "no_such_config"),
    (["--profile", "constant", "--amplitude", "1"], "--amplitude"),
    (["--rate", "300"], "rate"),
    (["--profile", "field", "--dec", "-24.6", "--ha", "0"], "zenith limit"),
])
def test_bad_input_is_refused_and_nothing_written(tmp_path, capsys, argv, needle):
    out = tmp_path / "run.csv"
    rc = main(["simulate", "--duration", "0.2", "--out", str(out), "--quiet", *argv])
    assert rc == 2
    assert needle in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_every_subcommand_has_help_for_every_option(capsys):
    parser = build_parser(complete=True)  # every subcommand's options added now, not as each is used
    sub = next(a for a in parser._actions if a.dest == "command")
    assert set(COMMANDS) <= set(sub.choices)
    for name, p in sub.choices.items():
        for action in p._actions:
            if action.dest != "help":
                assert action.help, f"derot {name}: option {action.dest} has no help text"
        with pytest.raises(SystemExit) as exc:
            main([name, "--help"])
        assert exc.value.code == 0
    capsys.readouterr()
