"""Write the field-rotation track of a target at the ELT's Nasmyth platform A.

Columns (CSV, one header row): t [s], theta_ref [rad] (= F_N(t) - F_N(0), the
derotator's bearing command, counter-clockwise positive), omega_ref [rad/s],
alpha_ref [rad/s^2], alt [rad] (true altitude, or apparent with --refraction),
parallactic [rad] (ERFA hd2pa convention; continuous along the track, so it may
leave (-pi, pi] for targets north of the zenith).
F_N = -q - a (seed eqs. 13-15); rates and accelerations by autodiff (exact).

A track that comes closer to the zenith than --zenith-limit is refused with the
time and zenith distance where it enters; nothing is written.

Example:
  derot trajectory --dec -30 --ha -1 --duration 7200 --rate 1 --out track.csv
"""

from __future__ import annotations

import math

NAME = "trajectory"
HELP = "write the Nasmyth-A field-rotation track of a target (ELT site)"


def add_arguments(p):
    p.add_argument("--dec", type=float, required=True, metavar="DEG", help="target declination in degrees")
    p.add_argument("--ha", type=float, required=True, metavar="HOURS", help="hour angle at the start in hours")
    p.add_argument("--duration", type=float, required=True, metavar="S", help="track length in seconds")
    p.add_argument("--rate", type=float, default=1.0, metavar="HZ", help="sample rate in Hz (default 1)")
    p.add_argument("--zenith-limit", type=float, default=1.5, metavar="DEG",
                   help="smallest allowed zenith distance in degrees (default 1.5, the seed's worst case)")
    p.add_argument("--refraction", action="store_true", help="use the apparent (refracted) altitude")
    p.add_argument("--pressure", type=float, default=750.0, metavar="HPA", help="air pressure for --refraction (default 750)")
    p.add_argument("--temperature", type=float, default=10.0, metavar="DEGC",
                   help="air temperature for --refraction (default 10)")
    p.add_argument("--out", required=True, metavar="TRAJ.csv", help="output CSV")


MAX_SAMPLES = 50_000_000  # rows of one track (held in memory: ~2.4 GB of float64 columns)


def _check_options(args) -> int:
    """The options, checked before JAX starts; returns the number of samples."""
    from jaxsim.cli import UserError, check_output_file

    check_output_file(args.out, "--out", example="track.csv")
    for key in ("dec", "ha", "duration", "rate", "zenith_limit", "pressure", "temperature"):
        value = getattr(args, key)
        if not math.isfinite(value):
            raise UserError(f"--{key.replace('_', '-')} {value}: must be a finite number")
    if not -90 <= args.dec <= 90:
        raise UserError(f"--dec must lie in [-90, 90] degrees, got {args.dec:g}")
    if not args.duration > 0:
        raise UserError(f"--duration must be > 0 s, got {args.duration:g}")
    if not args.rate > 0:
        raise UserError(f"--rate must be > 0 Hz, got {args.rate:g}")
    if not 0 <= args.zenith_limit < 90:
        raise UserError(f"--zenith-limit must lie in [0, 90) degrees, got {args.zenith_limit:g}")
    if args.refraction and not args.pressure >= 0:
        raise UserError(f"--pressure must be >= 0 hPa, got {args.pressure:g}")
    if args.refraction and not args.temperature > -273.15:
        raise UserError(f"--temperature must be above absolute zero (-273.15 degC), got {args.temperature:g}")
    n = int(math.floor(args.duration * args.rate)) + 1
    if n > MAX_SAMPLES:
        raise UserError(f"--duration {args.duration:g} s at --rate {args.rate:g} Hz is {n} samples, more than one "
                        f"track holds ({MAX_SAMPLES}); lower --rate or --duration")
    return n


def run(args) -> int:
    n = _check_options(args)

    import jax
    import jax.numpy as jnp
    import numpy as np

    from jaxsim.cli import UserError
    from jaxsim.files import atomic_write_text as _atomic_write
    from jaxsim.profiles import PROFILES, evaluate, profile_params
    from jaxsim.trajectory import OMEGA_EARTH, altitude, parallactic_angle, refraction

    t = jnp.arange(n) / args.rate
    dec = math.radians(args.dec)
    ha0 = args.ha * math.pi / 12
    ha = ha0 + OMEGA_EARTH * t
    alt = altitude(dec, ha)
    zd = np.rad2deg(np.pi / 2 - np.asarray(alt))
    inside = np.nonzero(zd < args.zenith_limit)[0]
    if inside.size:
        i = inside[0]
        raise UserError(f"the track enters the zenith limit: zenith distance {zd[i]:.3f} deg < {args.zenith_limit} deg "
                        f"at t = {float(t[i]):.1f} s (minimum {zd.min():.3f} deg); nothing written")
    if (zd >= 90).any():
        i = int(np.nonzero(zd >= 90)[0][0])
        raise UserError(f"the target is below the horizon at t = {float(t[i]):.1f} s; nothing written")
    p = profile_params("field", dec=dec, ha=ha0, refraction=1.0 if args.refraction else 0.0,
                       pressure=args.pressure, temperature=args.temperature)
    ref = jax.vmap(lambda s: evaluate(PROFILES["field"][0], p, s))(t)
    if args.refraction:
        alt = alt + refraction(alt, args.pressure, args.temperature)
    columns = {"t": t, "theta_ref": ref.theta, "omega_ref": ref.omega, "alpha_ref": ref.alpha, "alt": alt,
               "parallactic": parallactic_angle(dec, ha)}
    data = np.column_stack([np.asarray(v, dtype=np.float64) for v in columns.values()])

    def write(f):
        f.write(",".join(columns) + "\n")
        np.savetxt(f, data, delimiter=",", fmt="%.17g")

    from pathlib import Path
    _atomic_write(Path(args.out), write)
    w = np.asarray(ref.omega)
    print(f"wrote {args.out}: {n} samples, field rotation {math.degrees(float(ref.theta[-1])):.4f} deg, "
          f"peak |rate| {math.degrees(np.abs(w).max()) * 3600:.2f} arcsec/s, min zenith distance {zd.min():.3f} deg")
    return 0
