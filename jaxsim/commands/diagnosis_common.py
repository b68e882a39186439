"""Shared arguments, loading and printing for compare, diagnose and fit (not a subcommand).

Numbers are printed with their unit at about 4 significant digits, a fitted value at the precision
its standard error supports (the error to 2 digits); the JSON keeps full precision."""

from __future__ import annotations

import math

CHANNEL_ORDER = ("torque", "kinematic", "tracking")


def add_run_arguments(p):
    p.add_argument("runs", nargs="+", metavar="RUN.csv",
                   help="measured or simulated runs in the measurement format (shared/spec/measurement-format.md): "
                        "t and theta required; tau_motor (torque channel), theta_motor (kinematic channel) and "
                        "theta_ref (tracking channel) used where present, the channels a run lacks reported as skipped")
    p.add_argument("--config", metavar="NAME|FILE.toml",
                   help="model configuration (derot config list) or a TOML file; default: the runs' sidecar 'config'")
    p.add_argument("--json", action="store_true", help="print the result as JSON on stdout instead of a table")
    p.add_argument("--no-tracking", action="store_true",
                   help="skip the tracking channel (the closed-loop replay of theta_ref)")
    p.add_argument("--quiet", action="store_true", help="no progress bar (it is drawn on stderr, never on stdout)")
    from .simulate import add_effect_file_argument

    add_effect_file_argument(p)


def load(args):
    """(config, runs, names) from the arguments; every run is read (and refused) before anything is done."""
    from jaxsim.cli import UserError, check_output_dir, check_output_file
    from jaxsim.config import load_config
    from jaxsim.measurement import read_run

    # outputs first: nothing is computed for an output that must fail
    if getattr(args, "out", None):
        check_output_file(args.out, "--out", suffix=".toml")
    if getattr(args, "plot", None):
        check_output_file(args.plot, "--plot", suffix=".png")
    if getattr(args, "plots", None):
        check_output_dir(args.plots, "--plots")
    from .simulate import load_effect_file_options

    load_effect_file_options(getattr(args, "effect_file", None))  # before the configuration, which may name them
    from jaxsim.diagnosis.signals import check_length

    runs = [read_run(path) for path in args.runs]
    for path, r in zip(args.runs, runs, strict=True):
        check_length(r["t"], str(path))
    name = args.config
    if name is None:
        named = {r.sidecar.get("config") for r in runs}
        if len(named) != 1 or None in named:
            raise UserError("give --config: the runs' sidecars do not name one configuration")
        name = named.pop()
    config = load_config(name)
    for r in runs:
        axis = r.sidecar.get("axis")
        if axis is not None and axis != config.axis:
            raise UserError(f"{r.path}: a {axis} run, but configuration {config.name} is {config.axis}")
    return config, runs, [str(p) for p in args.runs]


def channel_plan(args, config, runs, names):
    """The channels the runs allow (`jaxsim.diagnosis.plan`), before any work is done."""
    from jaxsim.diagnosis.plan import plan_channels

    return plan_channels([r.columns for r in runs], names, config.name, config.has("transmission"),
                         tracking=not args.no_tracking)


# -- numbers with units -------------------------------------------------------------------------
def num(x, unit: str = "", digits: int = 4) -> str:
    """x at `digits` significant digits, with its unit."""
    if x is None:
        return "n/a"
    x = float(x)
    text = _sig(x, digits) if math.isfinite(x) and x != 0 else str(0.0 if x == 0 else x)
    return f"{text} {_unit(unit)}".rstrip()


def _unit(unit: str) -> str:
    return "" if unit == "1" else unit  # a ratio: no unit written


def _sig(x: float, digits: int) -> str:
    text = f"{x:#.{digits}g}"
    if "e" in text:
        mant, exp = text.split("e")
        return mant.rstrip(".") + "e" + exp
    return text.rstrip(".")


def value_with_error(value, std, unit: str = "", max_digits: int = 6) -> str:
    """'95.22 +- 0.19 kg': the value to the digits its standard error supports (the error to 2 digits;
    4 significant digits without an error, at most `max_digits`); arrays element by element."""
    if isinstance(value, (list, tuple)):
        stds = std if isinstance(std, (list, tuple)) else [std] * len(value)
        inner = ", ".join(value_with_error(v, s, "", max_digits) for v, s in zip(value, stds, strict=True))
        return f"[{inner}] {_unit(unit)}".rstrip()
    value, std = float(value), float(std) if std is not None else float("nan")
    if not math.isfinite(value):
        return f"{value} {_unit(unit)}".rstrip()
    if not math.isfinite(std) or std <= 0:
        return num(value, unit)
    last = math.floor(math.log10(std)) - 1  # decimal exponent of the error's second digit
    lead = math.floor(math.log10(abs(value))) if value != 0 else last
    digits = min(max(lead - last + 1, 2), max_digits)
    return f"{_sig(value, digits)} +- {_sig(std, 2)} {_unit(unit)}".rstrip()


def percent(x) -> str:
    return "n/a" if x is None or not math.isfinite(float(x)) else f"{100 * float(x):.2f} %"


# -- tables -------------------------------------------------------------------------------------
def table(channels: dict, skipped: dict | None = None) -> str:
    """Channel statistics with units, rms against the noise floor; the skipped channels with their reason."""
    skipped = skipped or {}
    rows = [("channel", "rms", "noise floor", "rms/floor", "relative")]
    for ch in [c for c in CHANNEL_ORDER if c in channels or c in skipped] + \
            [c for c in channels if c not in CHANNEL_ORDER]:
        if ch in channels:
            s = channels[ch]
            ratio = s["rms"] / s["noise_floor"] if s["noise_floor"] > 0 else float("nan")
            rows.append((ch, num(s["rms"], s["unit"]), num(s["noise_floor"], s["unit"]), num(ratio, digits=3),
                         percent(s["relative_error"])))
            if ch in skipped:
                rows.append(("", f"(in part) skipped: {skipped[ch]}"))
        else:
            rows.append((ch, f"skipped, {skipped[ch]}"))
    widths = [max(len(r[i]) for r in rows if len(r) == 5) for i in range(5)]
    widths[0] = max(len(r[0]) for r in rows)
    lines = []
    if not channels:
        rows = rows[1:]  # no statistics: no header
    for r in rows:
        if len(r) == 5:
            lines.append(f"{r[0]:<{widths[0]}}  {r[1]:>{widths[1]}}  {r[2]:>{widths[2]}}  {r[3]:>{widths[3]}}  "
                         f"{r[4]:>{widths[4]}}".rstrip())
        else:
            lines.append(f"{r[0]:<{widths[0]}}  {r[1]}")
    return "\n".join(lines)


def skipped_lines(skipped: dict) -> list[str]:
    return [f"{ch}: skipped, {why}" for ch, why in skipped.items()]


def position_units(axis: str) -> tuple[str, str]:
    """(angle unit, velocity unit) of the bearing on this axis."""
    return ("m", "m/s") if axis == "linear" else ("rad", "rad/s")


def worst_segment_lines(segments: list[dict], units: dict, axis: str) -> list[str]:
    """One line per worst segment: where (run, channel, times in s to the ms, its length), how bad (rms with
    its unit, excess over the noise floor as a ratio; 'at floor' when not significantly above it), and
    the ranges of angle, velocity and acceleration over it."""
    from pathlib import Path

    angle, velocity = position_units(axis)
    acceleration = velocity + "^2"
    out = []
    for s in segments:
        a0, a1 = s["angle_range"]
        v0, v1 = s["velocity_range"]
        duration = s["t_end"] - s["t_start"]
        length = f"{1000 * duration:.0f} ms" if duration < 1 else f"{duration:.3g} s"
        excess = num(s["excess_over_floor"], digits=3) + "x floor" + ("" if s.get("significant", True) else " (at floor)")
        line = (f"  {Path(s['run']).name:<20} {s['channel']:<9} t {s['t_start']:.3f}-{s['t_end']:.3f} s ({length})"
                f"  rms {num(s['rms'], units.get(s['channel'], ''))}  {excess}"
                f"  angle {a0:.4g}..{a1:.4g} {angle}  velocity {v0:.4g}..{v1:.4g} {velocity}")
        if s.get("acceleration_range") is not None:
            c0, c1 = s["acceleration_range"]
            line += f"  acceleration {c0:.4g}..{c1:.4g} {acceleration}"
        out.append(line)
    return out
