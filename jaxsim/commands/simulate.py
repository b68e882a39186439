"""Run the closed-loop derotator on a reference profile and write the run.

The run is written in the measurement format (shared/spec/measurement-format.md):
RUN.csv with t, theta (band encoder), tau_motor, theta_motor, omega_motor,
theta_ref, plus simulation truths as extra columns, and the RUN.json sidecar with
the configuration, effects, profile and seed used. SI units throughout.

Profiles (bearing reference):
  constant       velocity held after a smooth (raised-cosine) start of 2 s
  sine-velocity  the seed's positioning test (6.3.3): omega = V/2 (1 - cos(2 pi t/P)), 0..V
  reversal       theta = A sin(2 pi t/P): velocity reversals with stick phases
  chirp          theta = A sin(2 pi (f0 t + (f1 - f0) t^2 / (2 duration))), f0 0.1 Hz to f1 50 Hz
  field          the Nasmyth-A field rotation of a target at --dec DEG, starting at hour angle --ha HOURS
                 (ELT site; theta_ref = F_N(t) - F_N(0), F_N = -q - a, counter-clockwise positive)

Examples:
  derot simulate --config test_stand --profile sine-velocity --duration 60 --out run.csv
  derot simulate --config test_stand --profile constant --velocity 0.002 \\
        --effect backlash:width=9.7e-5 --effect "position_friction:coulomb_cos=[0.2 0 0 0.1]" --out run.csv
  derot simulate --effect-file cable_wrap.py --effect cable_wrap:stiffness=120 --out run.csv
"""

from __future__ import annotations

import math
import subprocess
from pathlib import Path

NAME = "simulate"
HELP = "run the closed loop on a reference profile and write a measurement-format run"

# The profiles of jaxsim.profiles.PROFILES a user may simulate (jaxsim.diagnosis registers an internal
# one there too) and the options each takes: named here, because jaxsim.profiles imports JAX, so that
# parsing the command and refusing its options start no JAX (run() and a test check they agree).
PROFILE_OPTIONS = {"chirp": ("amplitude", "f0", "f1"), "constant": ("velocity",), "field": ("dec", "ha"),
                   "reversal": ("amplitude", "period"), "sine-velocity": ("velocity", "period")}
MAX_TICKS = 50_000_000  # controller periods of one run (the trace is held in memory: ~14 h at 1 kHz)


def seed(text: str) -> int:
    """A --seed: a whole number the PRNG takes (0 <= seed < 2^63)."""
    import argparse

    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 0, got '{text}'") from None
    if not 0 <= value < 2**63:
        raise argparse.ArgumentTypeError(f"expected a whole number in [0, 2^63), got '{text}'")
    return value


def add_effect_file_argument(p):
    """--effect-file FILE.py (repeatable): the option of simulate, compare, diagnose, fit and campaign."""
    p.add_argument("--effect-file", action="append", default=[], metavar="FILE.py",
                   help="load an effect of your own: a Python file that registers a jaxsim.effects.Effect "
                        "(docs/extending.md), before the configuration and the --effect options are read "
                        "(repeatable); its effects are then usable as the shipped ones (--effect NAME:..., fit --add "
                        "NAME, a candidate of diagnose, NAME.PARAM in a campaign's [space]); fit --out records the "
                        "file and its sha256 in the configuration (effect_files), which loads it again")


def load_effect_file_options(paths) -> list[str]:
    """Load the --effect-file files (jaxsim.effects.user_files); the effect names they registered. A file
    that cannot be used is refused as one line naming it (and its line)."""
    if not paths:
        return []
    from jaxsim.cli import UserError
    from jaxsim.effects.parameters import EffectError
    from jaxsim.effects.user_files import load_effect_files

    try:
        return load_effect_files(paths)
    except EffectError as exc:
        raise UserError(f"--effect-file {exc}") from None


def add_arguments(p):
    p.add_argument("--config", default="test_stand",
                   help="configuration name (derot config list) or path of a TOML file (default: test_stand)")
    p.add_argument("--profile", choices=sorted(PROFILE_OPTIONS), default="sine-velocity",
                   help="reference profile (default: sine-velocity)")
    p.add_argument("--velocity", type=float, metavar="RAD_PER_S",
                   help="constant: held velocity (default 0.01); sine-velocity: peak velocity "
                        "(default 2.5e-3 = 0.145 deg/s, the largest "
                        "field-rotation rate outside 1.5 deg zenith distance)")
    p.add_argument("--amplitude", type=float, metavar="A",
                   help="reversal/chirp: position amplitude in rad (m on a linear axis) (defaults 0.01, 1e-4)")
    p.add_argument("--period", type=float, metavar="S",
                   help="sine-velocity: velocity period (default 60 s); reversal: period (default 10 s)")
    p.add_argument("--f0", type=float, metavar="HZ", help="chirp start frequency (default 0.1 Hz)")
    p.add_argument("--f1", type=float, metavar="HZ", help="chirp end frequency (default 50 Hz)")
    p.add_argument("--dec", type=float, metavar="DEG", help="field: target declination in degrees (default -17.2)")
    p.add_argument("--ha", type=float, metavar="HOURS", help="field: hour angle at the start in hours (default -0.38)")
    p.add_argument("--zenith-limit", type=float, default=1.5, metavar="DEG",
                   help="field: refuse a track closer to the zenith than this, in degrees (default 1.5)")
    p.add_argument("--duration", type=float, default=60.0, metavar="S", help="simulated time in s (default 60)")
    p.add_argument("--rate", type=float, metavar="HZ",
                   help="rate of the written samples in Hz; must divide the controller rate (default: the controller rate)")
    p.add_argument("--effect", action="append", default=[], metavar="NAME[:key=value,...]",
                   help="add a physical effect (repeatable); list values as key=[a b c]; `derot effects` lists the "
                        "effects and their parameters with units and ranges (docs/extending.md: an effect of your "
                        "own); e.g. backlash:width=9.7e-5")
    add_effect_file_argument(p)
    p.add_argument("--compensation", choices=["none", "lugre"], default="none",
                   help="model-based friction compensation in the torque loop (default: none)")
    p.add_argument("--no-noise", action="store_true", help="switch sensor noise off")
    p.add_argument("--seed", type=seed, default=0, help="seed of the sensor noise (default 0)")
    p.add_argument("--out", required=True, metavar="RUN.csv", help="output CSV; the sidecar goes to RUN.json beside it")
    p.add_argument("--quiet", action="store_true", help="no progress bar or summary")


def _git_revision() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                              cwd=Path(__file__).parent, timeout=5).stdout.strip() or "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def parse_effect_options(specs: list[str], structure=None) -> dict[str, dict]:
    """{name: overrides} of the --effect options, each checked (name, parameters, bounds; against the
    drive train `structure` if given); a bad one is refused naming that option and how to mend it."""
    import difflib

    from jaxsim.cli import UserError
    from jaxsim.effects import REGISTRY
    from jaxsim.effects.parameters import EffectError, effect_params
    from jaxsim.model import parse_effect_spec

    effects = {}
    for spec in specs:
        name, overrides = parse_effect_spec(spec)
        if name in effects:
            raise UserError(f"--effect {name} given twice; give all its parameters in one option: "
                            f"--effect {name}:key=value,key=value")
        try:
            effect_params(name, overrides, structure)
        except EffectError as exc:
            if name not in REGISTRY:
                close = difflib.get_close_matches(name, REGISTRY, 1)
                hint = f"; did you mean '{close[0]}'?" if close else "; see derot effects"
            else:
                bad = [k for k in overrides if k not in REGISTRY[name].parameters]
                close = difflib.get_close_matches(bad[0], REGISTRY[name].parameters, 1) if bad else []
                hint = ((f"; did you mean '{close[0]}'?" if close else "")
                        + f" (derot effects {name} shows its parameters and ranges)")
            raise UserError(f"--effect {spec}: {exc}{hint}") from None
        effects[name] = overrides
    return effects


def _effect_files(config, effects) -> dict:
    """{"effect_files": [{path, sha256}]} of the user's effect files the run used, for the sidecar ({} if none)."""
    from jaxsim.effects.user_files import files_of

    files = files_of(effects, config.effect_files)
    return {"effect_files": [{"path": path, "sha256": sha} for path, sha in files]} if files else {}


def _check_options(args, controller_rate: float) -> int:
    """The options that need no JAX to be checked; returns the decimation of the written samples."""
    from jaxsim.cli import UserError

    for key in ("velocity", "amplitude", "period", "f0", "f1", "dec", "ha", "zenith_limit", "duration", "rate"):
        value = getattr(args, key)
        if value is not None and not math.isfinite(value):
            raise UserError(f"--{key.replace('_', '-')} {value}: must be a finite number")
    keys = PROFILE_OPTIONS[args.profile]
    stray = [k for k in ("velocity", "amplitude", "period", "f0", "f1", "dec", "ha")
             if getattr(args, k) is not None and k not in keys]
    if stray:
        raise UserError(f"--{stray[0]} does not apply to profile {args.profile} (it takes {', '.join('--' + k for k in keys)})")
    if not args.duration > 0:
        raise UserError(f"--duration must be > 0 s, got {args.duration:g}")
    if args.dec is not None and not -90 <= args.dec <= 90:
        raise UserError(f"--dec must lie in [-90, 90] degrees, got {args.dec:g}")
    if not 0 <= args.zenith_limit < 90:
        raise UserError(f"--zenith-limit must lie in [0, 90) degrees, got {args.zenith_limit:g}")
    n_ticks = int(round(args.duration * controller_rate))
    if n_ticks > MAX_TICKS:
        raise UserError(f"--duration {args.duration:g} s is {n_ticks} controller periods at {controller_rate:g} Hz, "
                        f"more than one run holds ({MAX_TICKS}); simulate at most "
                        f"{MAX_TICKS / controller_rate:g} s per run")
    if args.rate is None:
        return 1
    ratio = controller_rate / args.rate
    if args.rate <= 0 or abs(ratio - round(ratio)) > 1e-9:
        raise UserError(f"--rate {args.rate:g} Hz must divide the controller rate {controller_rate:g} Hz "
                        f"(e.g. --rate {controller_rate / 10:g})")
    return int(round(ratio))


def run(args) -> int:
    from jaxsim.cli import UserError, check_output_file
    from jaxsim.config import load_config

    # What can be refused without JAX is refused first: nothing is computed, or written, for a run that must fail.
    check_output_file(args.out, "--out", suffix=".csv")
    load_effect_file_options(args.effect_file)  # before the configuration and --effect, which may name their effects
    config = load_config(args.config)
    controller_rate = config.value("controller", "rate")
    decimate = _check_options(args, controller_rate)

    import jax
    import numpy as np
    from tqdm import tqdm

    from jaxsim import ARCSEC, __version__
    from jaxsim.measurement import UNITS_LINEAR, UNITS_ROTARY, trace_columns, write_run
    from jaxsim.mechanics import Structure
    from jaxsim.model import make_model
    from jaxsim.profiles import PROFILES, profile_params
    from jaxsim.simulate import initial_carry, run_ticks

    assert set(PROFILE_OPTIONS) <= set(PROFILES), "simulate.PROFILE_OPTIONS names a profile not in jaxsim.profiles"
    structure = Structure(config.has("transmission"), config.has("support"), config.has("cold_structure"))
    effects = parse_effect_options(args.effect, structure)
    model, params = make_model(config, effects=effects, compensation=args.compensation, noise=not args.no_noise)

    given = {k: getattr(args, k) for k in PROFILE_OPTIONS[args.profile] if getattr(args, k) is not None}
    if args.profile == "chirp":
        given["duration"] = args.duration
    if "dec" in given:
        given["dec"] = math.radians(given["dec"])
    if "ha" in given:
        given["ha"] = given["ha"] * math.pi / 12.0
    profile_p = profile_params(args.profile, **given)
    n_ticks = int(round(args.duration / model.dt))
    if args.profile == "field":
        from jaxsim.trajectory import OMEGA_EARTH, zenith_distance

        t = np.linspace(0.0, args.duration, max(2, int(args.duration) + 1))
        zd = np.rad2deg(np.asarray(zenith_distance(profile_p["dec"], profile_p["ha"] + OMEGA_EARTH * t)))
        if zd.min() < args.zenith_limit:
            i = int(np.argmax(zd < args.zenith_limit))
            raise UserError(f"the track enters the zenith limit: zenith distance {zd[i]:.3f} deg < "
                            f"{args.zenith_limit} deg at t = {t[i]:.1f} s (minimum {zd.min():.3f} deg); nothing written")
        if zd.max() >= 90:
            raise UserError("the target is below the horizon during the run; nothing written")

    key = jax.random.PRNGKey(args.seed)
    carry = initial_carry(model, params, args.profile, profile_p)
    chunk = min(n_ticks, int(round(10.0 / model.dt)))  # 10 s of simulated time per call
    pieces = []
    done = 0
    with tqdm(total=n_ticks * model.dt, unit="s", unit_scale=False, desc="simulate", disable=args.quiet,
              bar_format="{l_bar}{bar}| {n:.1f}/{total:.1f} s simulated [{elapsed}<{remaining}]") as bar:
        while done < n_ticks:
            n = min(chunk, n_ticks - done)
            carry, trace = run_ticks(model, params, args.profile, profile_p, key, carry, done, n, True)
            pieces.append(jax.tree_util.tree_map(np.asarray, trace))
            done += n
            bar.update(n * model.dt)
    trace = jax.tree_util.tree_map(lambda *xs: np.concatenate([np.atleast_1d(x) for x in xs])
                                   if np.ndim(xs[0]) else xs[0], *pieces)
    columns = trace_columns(trace)
    if not all(np.all(np.isfinite(v)) for v in columns.values()):
        raise UserError("the simulation went non-finite (unstable parameters?); nothing written")
    columns = {k: v[::decimate] for k, v in columns.items()}
    units = UNITS_LINEAR if config.axis == "linear" else UNITS_ROTARY
    sidecar = {
        "config": config.name,
        "description": f"derot simulate: {args.profile} profile, {args.duration:g} s, {config.description}",
        "sign_convention": "counter-clockwise positive",
        "axis": config.axis,
        "units": {c: units[c] for c in columns},
        "source": "simulation",
        "simulation": {
            "profile": args.profile,
            "profile_params": {k: float(v) for k, v in profile_p.items()},
            "effects": {name: {k: np.asarray(v).tolist() for k, v in p.items()} for name, p in params["effects"].items()},
            **_effect_files(config, params["effects"]),
            "compensation": args.compensation,
            "noise": not args.no_noise,
            "seed": args.seed,
            "controller_rate_hz": controller_rate,
            "sample_rate_hz": controller_rate / decimate,
            "substeps": model.substeps,
            "duration_s": args.duration,
        },
        "configuration": {s: {k: {"value": e.value, "unit": e.unit, "source": e.source} for k, e in entries.items()}
                          for s, entries in config.sections.items()},
        "derot_version": __version__,
        "git_revision": _git_revision(),
    }
    out = write_run(args.out, columns, sidecar,
                    comments=[f"derot {__version__} simulate --config {config.name} --profile {args.profile}"])
    if not args.quiet:
        e = columns["theta_ref"] - columns["theta"]
        settled = columns["t"] >= min(10.0, 0.2 * args.duration)
        unit = "arcsec" if config.axis == "rotary" else "um"
        scale = ARCSEC if config.axis == "rotary" else 1e-6
        rms_all = math.sqrt(float(np.mean(e**2))) / scale
        rms_settled = math.sqrt(float(np.mean(e[settled] ** 2))) / scale if settled.any() else float("nan")
        print(f"wrote {out} and {out.with_suffix('.json')} ({len(e)} samples at {controller_rate / decimate:g} Hz)")
        print(f"encoder error (theta_ref - theta): rms {rms_all:.3f} {unit} over the run, "
              f"{rms_settled:.3f} {unit} after t = {min(10.0, 0.2 * args.duration):g} s; "
              f"peak |e| {np.abs(e).max() / scale:.3f} {unit}; PtV {(e.max() - e.min()) / scale:.3f} {unit}")
        print(f"peak |motor torque command| {np.abs(columns['tau_command']).max():.3g} "
              f"{'N m' if config.axis == 'rotary' else 'N'} (limit {config.value('motor', 'torque_max'):g})")
    return 0
