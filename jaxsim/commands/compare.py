"""Replay measured runs through the model and show where it fails.

Channels, each with its residual (measured - predicted), unit and noise floor:
  torque     measured motion -> predicted motor torque (inverse dynamics, LuGre
             bristles integrated along the measured motion), needs tau_motor
  kinematic  motor angle / N - bearing angle from the compliance carrying the
             measured torque (support twist included); needs theta_motor, tau_motor
             and a transmission. Backlash and encoder errors show only here
  tracking   closed-loop replay of theta_ref: predicted vs measured tracking error
The residuals are decimated to a 40 Hz band (the IDIM-LS protocol, docs/diagnosis.md).
Views: against time, bearing angle, velocity, direction, near reversals; spectra in
time and angle; the worst segments: each run's residual is cut where its level or
variance changes (change points, from 10 ms pulses to minutes-long steps; correlated but
stationary residuals are left whole), and the segments most above the run's noise floor
(rms / floor, among those significantly above it) are printed with their times to the ms
and the angle, velocity and acceleration over them; --plots shades them on the residual
against time.

Channels a run's columns do not allow are reported as skipped, with the reason (in the
table and as "skipped" in the JSON); a channel is formed from the runs that allow it. Runs
that allow no channel at all (t and theta only): the skipped channels are printed and the
exit status is 2, with one line on stderr saying what to add.

Progress on stderr (--quiet: none); stdout holds the table or the JSON only.

Examples:
  derot compare runs/*.csv --config test_stand
  derot compare ../shared/data/emps/emps_estimation.csv --config emps --json
  derot compare runs/*.csv --config out/fitted.toml --plots out/compare
"""

from __future__ import annotations

NAME = "compare"
HELP = "replay runs through the model: residual per channel, where the model fails"


def add_arguments(p):
    from .diagnosis_common import add_run_arguments

    add_run_arguments(p)
    p.add_argument("--plots", metavar="DIR", help="write one PNG per channel (the views) into DIR")


def run(args) -> int:
    import json
    from pathlib import Path

    from jaxsim.cli import UserError

    from .diagnosis_common import channel_plan, load, num, table, worst_segment_lines

    config, runs, names = load(args)
    plan = channel_plan(args, config, runs, names)
    if not plan.formed():  # nothing to compare: say what is skipped, and fail
        if args.json:
            print(json.dumps({"config": config.name, "runs": names, "channels": {}, "skipped": plan.skipped,
                              "worst_segments": []}, indent=1))
        else:
            print(f"configuration {config.name}, {len(runs)} run(s)")
            print(table({}, plan.skipped))
        raise UserError(plan.missing())

    from jaxsim.diagnosis import Analysis
    from jaxsim.diagnosis.plots import plot_channel
    from jaxsim.progress import stages

    with stages("compare", total=1, quiet=args.quiet) as progress:
        progress("prepare (filters, model)")
        analysis = Analysis(config, runs, names, tracking=not args.no_tracking)
        report, step = analysis.compare(progress=progress)
        progress.expect(1)
        progress("views")
        views = analysis.views(step)
        if args.plots:
            progress.expect(len(step.stats))
            for ch, s in step.stats.items():
                progress(f"plot {ch}")
                plot_channel(step, ch, s.unit, config.axis, Path(args.plots) / f"compare_{ch}.png",
                             segments=report["worst_segments"])
    if args.json:
        print(json.dumps(report, indent=1))
        return 0
    for name in analysis.resampled:
        print(f"note: {name} is not uniformly sampled; resampled onto its median step")
    print(f"configuration {config.name}, {len(runs)} run(s)")
    print(table(report["channels"], report["skipped"]))
    units = {ch: s["unit"] for ch, s in report["channels"].items()}
    for ch, v in views.items():
        d, rv = v["by_direction"], v["near_reversals"]
        parts = [f"{ch}:"]
        if d["positive"] is not None and d["negative"] is not None:
            parts.append(f"mean residual +dir {num(d['mean_positive'], units[ch])} / "
                         f"-dir {num(d['mean_negative'], units[ch])}")
        if rv["rms_near"] is not None and rv["rms_elsewhere"] is not None:
            parts.append(f"rms near reversals {num(rv['rms_near'], units[ch])} "
                         f"vs elsewhere {num(rv['rms_elsewhere'], units[ch])}")
        print("  " + parts[0] + " " + "; ".join(parts[1:]))
    print("worst segments (cut where the residual's level or variance changes; by rms over the noise floor):")
    for line in worst_segment_lines(report["worst_segments"], units, config.axis):
        print(line)
    if args.plots:
        print(f"plots in {args.plots}")
    return 0
