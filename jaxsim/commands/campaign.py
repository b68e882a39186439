"""Run a Monte-Carlo campaign: many closed-loop field-rotation tracks over the sky and the friction.

Each scenario tracks the preset field-rotation track of one target (declination, hour angle
at the exposure start) with its own friction (Coulomb/Stribeck scales, friction factor, drift
and step within the exposure, position-dependent levels, backlash or the anti-backlash
arrangement), trajectory errors (pointing error, start delay), a slew onto the track and its
sensor-noise seed: over a pre-roll (default 10 s, not evaluated), then the exposure (default
120 s). Judged, per scenario: the cryostat's error against the preset track, support twist
included (seed 3.1): rms about the exposure mean <= 2 arcsec and peak-to-valley <= 6 arcsec;
the mean (a static offset) is reported, not judged. Also: the error budget (servo, support
twist, cold-structure deflection, encoder graduation, sensor noise), the encoder error (the
loop's own sensor, a diagnostic), the preset-track error, the settle time after the slew, peak
velocity and torque, and flags with their reason (zenith limit, altitude limit, motor
saturated, non-finite). The default sky sweep (micado, 5000 scenarios) is stratified towards
the hard cases (near the zenith, rate reversals, friction steps, high friction) and weighted
back to an unbiased pass probability over the sky with its 95 % interval; for the worst
scenarios of each stratum and a regular subsample, bisection finds the friction factor at
which each fails and the support stiffness it needs. The campaign file is documented in
docs/campaigns.md; examples in campaigns/.

Writes DIR/campaign.json (the spec), DIR/chunks/chunk_NNNNN.nc (each finished chunk,
atomically), then DIR/results.nc (xarray/NetCDF: scenario variables as coordinates, every
metric a variable) and DIR/summary.json. An interrupted campaign (Ctrl-C, kill, power
loss) continues from its finished chunks with --resume; the results are the same as
those of an uninterrupted run. The same seed gives identical results, whatever the chunk
size and the number of devices, for the same lanes (scenarios per compiled call: automatic
from n and the devices unless the file sets them; campaign.json records the value, and
--resume keeps it). A smaller --n also scales the margin search down with it.

On CPU the chunk's blocks run on --devices host devices (XLA_FLAGS
--xla_force_host_platform_device_count), with derot bench's CPU code-generation flags
(--xla_cpu_prefer_vector_width=512 --xla_cpu_experimental_ynn_fusion_type=), set before
JAX starts (jaxsim.runtime; flags already in XLA_FLAGS win).

Pictures (jaxsim/campaign/plots.py, unless --no-pictures): DIR/heatmap.png (worst cryostat
rms over declination x hour angle), cdf.png (rms and PtV against 2 and 6 arcsec), zenith.png,
budget.png (the error budget of the worst scenarios and per stratum), margins.png (failing
friction factor over the sky, required support stiffness), worst_traces.png (the --traces
worst scenarios re-simulated with the trace recorded) and DIR/index.html showing them with
the summary, strata, budget and margins tables.

With --workers K the chunks run on a local Dask cluster (K worker processes, one thread
each), with --scheduler ADDRESS on an existing one; this process writes every chunk file
as its task completes, so --resume and the results are the same as in-process.

An effect of your own (docs/extending.md) is swept by its parameters ("NAME.PARAM" in [space])
once loaded with --effect-file FILE.py (or the campaign file's effect_files); campaign.json
records the files with their sha256, and Dask workers load the same files.

Examples:
  derot campaign                                   # the default sky sweep into out/sky-sweep
  derot campaign campaigns/friction_study.toml --n 512 --out out/friction
  derot campaign --n 1000 --seed 3 --out out/sweep-1000
  derot campaign --resume out/sweep-1000           # after an interruption
  derot campaign --n 2000 --workers 2 --out out/dask-2000
  derot campaign --effect-file cable_wrap.py cable_wrap_study.toml
"""

from __future__ import annotations

import os
import sys

from jaxsim.commands import nonnegative_int, positive_int

NAME = "campaign"
HELP = "Monte-Carlo campaign over the sky and the friction: results.nc + summary.json"


def host_devices(args) -> int | None:
    """--devices in-process; on Dask (--workers, --scheduler) this process only writes the files and
    the workers get one device each: XLA_FLAGS left alone."""
    return None if args.workers is not None or args.scheduler is not None else args.devices


def add_arguments(p):
    p.add_argument("campaign", nargs="?", metavar="CAMPAIGN.toml",
                   help="campaign file (docs/campaigns.md; examples in campaigns/); default: the default sky sweep")
    p.add_argument("--config", metavar="NAME",
                   help="configuration name (derot config list) or TOML path, instead of the file's (default micado)")
    from .simulate import add_effect_file_argument

    add_effect_file_argument(p)
    p.add_argument("--n", type=positive_int, metavar="N",
                   help="number of scenarios, instead of the file's (grid sampling: a multiple of the grid size; stratified: the "
                        "strata and the margin search scaled with it)")
    p.add_argument("--seed", type=nonnegative_int, metavar="S",
                   help="seed of the Sobol design and of the sensor noise, instead of the file's (default 0)")
    p.add_argument("--out", metavar="DIR", help="output directory (default: out/<campaign name>)")
    p.add_argument("--resume", nargs="?", const=True, default=False, metavar="DIR",
                   help="continue the interrupted campaign in DIR (or in --out) from its finished chunks; "
                        "refused if the campaign file or options give another spec")
    p.add_argument("--chunk-size", type=nonnegative_int, metavar="N",
                   help="scenarios per chunk file, a multiple of the lanes (default 0: about n / 8, from the devices and "
                        "the available memory); results do not depend on it")
    p.add_argument("--devices", type=positive_int, default=os.cpu_count() or 1, metavar="K",
                   help="CPU host devices to run blocks on concurrently (default: the number of CPU cores; "
                        "1: no extra host devices, code-generation flags only); on a GPU the GPUs are used")
    scale = p.add_mutually_exclusive_group()
    scale.add_argument("--workers", type=positive_int, metavar="K",
                       help="run the chunks on a local Dask cluster of K worker processes (one thread, one JAX "
                            "device each; --devices is then unused); results identical to an in-process run")
    scale.add_argument("--scheduler", metavar="ADDRESS",
                       help="run the chunks on the workers of an existing Dask distributed scheduler "
                            "(e.g. tcp://host:8786; they must run the same derot)")
    p.add_argument("--no-pictures", dest="pictures", action="store_false",
                   help="do not write the pictures (heat map, CDF, budget, margins, worst traces) and index.html")
    p.add_argument("--redraw", action="store_true",
                   help="with --resume of a finished campaign: draw the pictures again (default: keep them)")
    p.add_argument("--traces", type=nonnegative_int, default=3, metavar="K",
                   help="worst scenarios re-simulated for worst_traces.png (default 3, at most 5; 0: none)")
    p.add_argument("--quiet", action="store_true", help="no progress bar or summary lines")


def execute(args):
    """Run the campaign the parsed arguments describe; returns (CampaignResult, output directory).
    The caller has applied the process policy for `host_devices(args)` (derot's main, script_main)."""
    from pathlib import Path

    # the spec's modules only (no JAX): a refused file or --out is said at once
    from jaxsim.campaign.spec import CampaignError, from_dict, load_spec, with_overrides
    from jaxsim.cli import UserError

    def log(msg):
        if not args.quiet:
            print(f"derot campaign: {msg}", file=sys.stderr, flush=True)

    out = None
    # The user's effects first: the campaign's [space] may name their parameters. The spec carries the files
    # (path, sha256) to campaign.json and to the Dask workers, which load them too.
    effect_files = []
    if getattr(args, "effect_file", None):
        from jaxsim.effects.user_files import files_of

        from .simulate import load_effect_file_options

        effect_files = files_of(load_effect_file_options(args.effect_file))
    try:
        if args.resume:
            if args.resume is not True:
                if args.out and Path(args.out) != Path(args.resume):
                    raise UserError(f"--resume {args.resume} and --out {args.out} name different directories")
                out = Path(args.resume)
            elif args.out:
                out = Path(args.out)
            else:
                raise UserError("--resume needs the directory: --resume DIR (or --out DIR)")
            if args.campaign:
                spec = load_spec(args.campaign)
            else:
                from jaxsim.campaign.results import read_manifest

                spec = from_dict(read_manifest(out)["spec"], str(out))
        else:
            spec = load_spec(args.campaign)
        spec = with_overrides(spec, config=args.config, n=args.n, seed=args.seed, chunk_size=args.chunk_size,
                              effect_files=effect_files)
        out = out or Path(args.out or Path("out") / spec.name)
        _check_out(out, bool(args.resume))
        from jaxsim.campaign.driver import run_campaign

        result = run_campaign(spec, out, resume=bool(args.resume), quiet=args.quiet, log=log, workers=args.workers,
                              scheduler=args.scheduler)
        complete = bool(args.resume) and result.computed_chunks == 0
        if complete and (Path(out) / "index.html").exists() and not getattr(args, "redraw", False):
            log(f"already complete: nothing computed; the pictures in {out} are kept (--redraw draws them again)")
        elif getattr(args, "pictures", True):
            _pictures(result, out, spec, getattr(args, "traces", 3), log)
        return result, out
    except CampaignError as exc:
        raise UserError(str(exc)) from None
    except KeyboardInterrupt:
        from jaxsim.cli import Interrupted

        if out is not None:
            raise Interrupted(f"finished chunks are kept: derot campaign --resume {out}") from None
        raise


def _check_out(out, resume: bool) -> None:
    """Before any work: a new campaign goes into a new or empty directory (one holding a campaign is
    refused by the driver, with the hint to resume it); a file in the way is refused."""
    from jaxsim.campaign.layout import MANIFEST
    from jaxsim.cli import UserError, check_output_dir

    option = "--resume" if resume else "--out"
    check_output_dir(out, option)
    if not resume and out.is_dir() and not (out / MANIFEST).exists() and any(out.iterdir()):
        raise UserError(f"{option} {out}: exists and is not empty (and holds no campaign); choose a new or empty "
                        "directory")


def _pictures(result, out, spec, traces: int, log) -> None:
    """The pictures and index.html (jaxsim/campaign/plots.py); the results are written already, so a
    failure here is reported, not raised."""
    from jaxsim.campaign.plots import write_pictures

    try:
        paths = write_pictures(result.dataset, result.summary, out, traces=traces, spec=spec, log=log)
    except Exception as exc:  # noqa: BLE001 - pictures must not lose a finished campaign
        print(f"derot campaign: warning: the pictures failed ({type(exc).__name__}: {exc}); results.nc and "
              "summary.json are written", file=sys.stderr)
        return
    log(f"pictures: {', '.join(p.name for p in paths)} in {out}")


def run(args) -> int:
    from pathlib import Path

    from jaxsim.campaign.results import RESULTS, SUMMARY, format_summary

    result, out = execute(args)
    if not args.quiet:
        print(format_summary(result.summary))
        print(f"wrote {Path(out) / RESULTS} and {Path(out) / SUMMARY} ({result.computed_chunks} chunk(s) computed, "
              f"{result.resumed_chunks} resumed)")
    return 0


def script_main(campaign_file, argv=None, tables=(), prog=None, description=None) -> int:
    """main() of a campaign script (campaigns/*.py): `derot campaign CAMPAIGN_FILE` with the same
    options (they only override the file), then for each (variable, bin edges, unit) of `tables`
    the encoder rms and the pass fraction by bin of that variable."""
    import argparse
    from pathlib import Path

    from jaxsim import runtime

    parser = argparse.ArgumentParser(prog=prog, description=description,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    add_arguments(parser)
    args = parser.parse_args(argv)
    args.campaign = args.campaign or str(campaign_file)
    runtime.apply(host_devices(args))  # as derot campaign: before anything below starts JAX
    from jaxsim.campaign.results import RESULTS, SUMMARY, binned_table, format_summary, format_table
    from jaxsim.cli import UserError
    from jaxsim.config import ConfigError

    try:
        result, out = execute(args)
    except (UserError, ConfigError) as exc:
        print(f"{parser.prog}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:
        print(f"{parser.prog}: interrupted{f'; {exc}' if str(exc) else ''}", file=sys.stderr)
        return 130
    if not args.quiet:
        print(format_summary(result.summary))
        for variable, edges, unit in tables:
            print()
            print(format_table(binned_table(result.dataset, variable, edges), variable, unit))
        print(f"\nwrote {Path(out) / RESULTS} and {Path(out) / SUMMARY}")
    return 0
