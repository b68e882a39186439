"""Measurement files, format 1 (shared/spec/measurement-format.md): write side.

A simulated run is written in the same format as a measured one, so the same
commands can compare, diagnose and fit both. Columns of the spec come first;
simulation-only truths (`theta_bearing_true`, `theta_instrument_true`,
`friction_torque`, `tau_command`) follow as extra columns, which readers ignore.
Files are written to a temporary name and renamed (jaxsim.files), so a failed or
interrupted run leaves nothing behind.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .files import atomic_write_text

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
    atomic_write_text(json_path, lambda f: json.dump(sidecar, f, indent=1))
    try:
        atomic_write_text(path, write_csv)
    except BaseException:
        json_path.unlink(missing_ok=True)
        raise
    return path


# ---------------------------------------------------------------------------------------------
# Reading, with every bad-input case of the format refused by one clear message.

REQUIRED = ("t", "theta")
MAX_PLAUSIBLE_RATE = 5.0  # rad/s: 100x the derotator's 3 deg/s requirement (seed Table 2); faster = units?


class MeasurementError(ValueError):
    """A measurement file that breaks the format; the message names file, line/column and the problem."""


class Run:
    """A loaded run: float64 columns by name, the sidecar (or {}), and where it came from."""

    def __init__(self, path: Path, columns: dict[str, np.ndarray], sidecar: dict, header_line: int):
        self.path = path
        self.columns = columns
        self.sidecar = sidecar
        self.header_line = header_line

    def __contains__(self, name):
        return name in self.columns

    def __getitem__(self, name):
        return self.columns[name]

    @property
    def axis(self) -> str:
        return self.sidecar.get("axis", "rotary")


def _sidecar(path: Path) -> dict:
    side = path.with_suffix(".json")
    if not side.exists():
        return {}
    try:
        data = json.loads(side.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise MeasurementError(f"{side}:{exc.lineno}:{exc.colno}: sidecar is not valid JSON: {exc.msg}") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise MeasurementError(f"{side}: sidecar 'format' must be \"{FORMAT}\"")
    if data.get("version") != VERSION:
        raise MeasurementError(f"{side}: sidecar version {data.get('version')!r} is not supported (only {VERSION})")
    return data


def read_run(path: str | Path) -> Run:
    """Load RUN.csv (+ RUN.json); raise `MeasurementError` naming file, line and column on bad input."""
    path = Path(path)
    if not path.exists():
        raise MeasurementError(f"{path}: no such file (give the path of a RUN.csv)")
    if path.is_dir():
        raise MeasurementError(f"{path}: is a directory; give the run files in it (e.g. {path / '*.csv'})")
    sidecar = _sidecar(path)
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise MeasurementError(f"{path}: not UTF-8 text (byte {exc.start}); a run is a CSV text file") from None
    except OSError as exc:
        raise MeasurementError(f"{path}: cannot be read: {exc.strerror or exc}") from None
    lines = text.splitlines()
    i = 0
    while i < len(lines) and (lines[i].startswith("#") or not lines[i].strip()):
        i += 1
    if i == len(lines):
        raise MeasurementError(f"{path}: empty file (no header row; a run starts with a header such as t,theta,tau_motor)")
    header_line = i + 1
    names = [c.strip() for c in lines[i].split(",")]
    seen = {}
    for col, name in enumerate(names, start=1):
        if not name:
            raise MeasurementError(f"{path}:{header_line}:{col}: empty column name in the header")
        if name in seen:
            raise MeasurementError(f"{path}:{header_line}:{col}: duplicate column '{name}' (also column {seen[name]})")
        seen[name] = col
    for name in REQUIRED:
        if name not in seen:
            raise MeasurementError(f"{path}:{header_line}: missing required column '{name}' (header: {', '.join(names)}; "
                                   f"a run needs {' and '.join(REQUIRED)}, shared/spec/measurement-format.md)")
    rows = []
    for j in range(i + 1, len(lines)):
        line = lines[j]
        if not line.strip():
            continue
        cells = line.split(",")
        if [c.strip() for c in cells] == names:
            raise MeasurementError(f"{path}:{j + 1}: duplicate header row")
        if len(cells) != len(names):
            raise MeasurementError(f"{path}:{j + 1}: {len(cells)} fields, the header has {len(names)}")
        row = []
        for col, cell in enumerate(cells, start=1):
            try:
                value = float(cell)
            except ValueError:
                raise MeasurementError(
                    f"{path}:{j + 1}:{col}: non-numeric value {cell.strip()!r} in column '{names[col - 1]}'") from None
            if not np.isfinite(value):
                raise MeasurementError(f"{path}:{j + 1}:{col}: {cell.strip()} in column '{names[col - 1]}' (NaN/inf not allowed)")
            row.append(value)
        rows.append((j + 1, row))
    if not rows:
        raise MeasurementError(f"{path}: no data rows after the header (line {header_line})")
    line_of = np.array([r[0] for r in rows])
    data = np.array([r[1] for r in rows], dtype=np.float64)
    columns = {name: data[:, k] for k, name in enumerate(names)}
    t = columns["t"]
    steps = np.diff(t)
    if (steps <= 0).any():
        k = int(np.nonzero(steps <= 0)[0][0]) + 1
        raise MeasurementError(f"{path}:{line_of[k]}:{seen['t']}: time not strictly increasing "
                               f"(t = {float(t[k])!r} after {float(t[k - 1])!r}; sort the rows, drop repeated samples)")
    units = sidecar.get("units", {})
    axis = sidecar.get("axis", "rotary")
    expected = UNITS_LINEAR if axis == "linear" else UNITS_ROTARY
    for name, unit in units.items():
        if name in expected and name in columns and unit != expected[name]:
            raise MeasurementError(f"{path.with_suffix('.json')}: column '{name}' declared in '{unit}', "
                                   f"the format needs '{expected[name]}' (SI)")
    if axis == "rotary":
        for name in ("theta", "theta_ref", "theta_motor"):
            if name not in columns or len(t) < 2:
                continue
            jumps = np.abs(np.diff(columns[name]))
            limit = np.pi if name != "theta_motor" else np.inf
            if (jumps > limit).any() and name != "theta_motor":
                k = int(np.nonzero(jumps > limit)[0][0]) + 1
                raise MeasurementError(f"{path}:{line_of[k]}:{seen[name]}: wrapped angle in '{name}': jump of "
                                       f"{columns[name][k] - columns[name][k - 1]:+.4f} rad (angles must be unwrapped)")
            if name != "theta_motor":
                rate = jumps / steps
                if rate.max() > MAX_PLAUSIBLE_RATE:
                    k = int(np.argmax(rate)) + 1
                    raise MeasurementError(
                        f"{path}:{line_of[k]}:{seen[name]}: wrong units suspected in '{name}': {rate.max():.3g} rad/s "
                        f"between samples, beyond any derotator speed (degrees or arcsec instead of rad?)")
    return Run(path, columns, sidecar, header_line)
