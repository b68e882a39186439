"""Measurement files, format 1 (shared/spec/measurement-format.md): write side.

A simulated run is written in the same format as a measured one, so the same
commands can compare, diagnose and fit both. Columns of the spec come first;
simulation-only truths (`theta_bearing_true`, `theta_instrument_true`,
`friction_torque`, `tau_command`) follow as extra columns, which readers ignore.
Files are written to a temporary name and renamed, so a failed or interrupted
run leaves nothing behind.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

import numpy as np

FORMAT = "derot-measurement"
VERSION = 1

SPEC_COLUMNS = ("t", "theta", "tau_motor", "theta_motor", "omega_motor", "theta_ref")
EXTRA_COLUMNS = ("theta_bearing_true", "theta_instrument_true", "friction_torque", "tau_command")
UNITS_ROTARY = {"t": "s", "theta": "rad", "tau_motor": "N m", "theta_motor": "rad", "omega_motor": "rad/s",
                "theta_ref": "rad", "theta_bearing_true": "rad", "theta_instrument_true": "rad",
                "friction_torque": "N m", "tau_command": "N m"}
UNITS_LINEAR = {**UNITS_ROTARY, "theta": "m", "theta_ref": "m", "theta_bearing_true": "m",
                "theta_instrument_true": "m", "tau_motor": "N", "friction_torque": "N", "tau_command": "N"}


def trace_columns(trace) -> dict[str, np.ndarray]:
    """Columns of the measurement format from a simulation `Trace` (absolute angles, float64)."""
    theta_ref = np.asarray(trace.theta_ref, dtype=np.float64)
    ratio = float(np.ravel(np.asarray(trace.ratio))[0])
    return {
        "t": np.asarray(trace.t, dtype=np.float64),
        "theta": theta_ref - np.asarray(trace.encoder_error, dtype=np.float64),
        "tau_motor": np.asarray(trace.tau_measured, dtype=np.float64),
        "theta_motor": ratio * theta_ref + np.asarray(trace.motor_offset, dtype=np.float64),
        "omega_motor": np.asarray(trace.omega_motor, dtype=np.float64),
        "theta_ref": theta_ref,
        "theta_bearing_true": theta_ref - np.asarray(trace.bearing_error, dtype=np.float64),
        "theta_instrument_true": theta_ref - np.asarray(trace.instrument_error, dtype=np.float64),
        "friction_torque": np.asarray(trace.friction, dtype=np.float64),
        "tau_command": np.asarray(trace.tau_command, dtype=np.float64),
    }


def _atomic_write(path: Path, write) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".part")
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as f:
            write(f)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_run(path: str | Path, columns: dict[str, np.ndarray], sidecar: dict, comments: list[str] = ()) -> Path:
    """Write RUN.csv and RUN.json (the sidecar) atomically; returns the CSV path."""
    path = Path(path)
    names = [c for c in SPEC_COLUMNS if c in columns] + [c for c in columns if c not in SPEC_COLUMNS]
    data = np.column_stack([np.asarray(columns[c], dtype=np.float64) for c in names])
    if not np.all(np.isfinite(data)):
        bad = [c for c in names if not np.all(np.isfinite(columns[c]))]
        raise ValueError(f"refusing to write {path}: non-finite values in column(s) {', '.join(bad)}")

    def write_csv(f):
        for line in comments:
            f.write(f"# {line}\n")
        f.write(",".join(names) + "\n")
        np.savetxt(f, data, delimiter=",", fmt="%.17g")

    sidecar = {"format": FORMAT, "version": VERSION, **sidecar}
    json_path = path.with_suffix(".json")
    _atomic_write(json_path, lambda f: json.dump(sidecar, f, indent=1))
    try:
        _atomic_write(path, write_csv)
    except BaseException:
        json_path.unlink(missing_ok=True)
        raise
    return path
