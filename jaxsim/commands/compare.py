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
time and angle; the worst 1 s segments (relative to the channel's rms).

Examples:
  derot compare runs/*.csv --config test_stand
  derot compare ../shared/data/emps/emps_estimation.csv --config emps --json
  derot compare runs/*.csv --config fitted.toml --plots out/compare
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

    from jaxsim.diagnosis import Analysis
    from jaxsim.diagnosis.plots import plot_channel

    from .diagnosis_common import load, table

    config, runs, names = load(args)
    analysis = Analysis(config, runs, names, tracking=not args.no_tracking)
    report, step = analysis.compare()
    if args.plots:
        for ch, s in step.stats.items():
            plot_channel(step, ch, s.unit, config.axis, Path(args.plots) / f"compare_{ch}.png")
    if args.json:
        print(json.dumps(report, indent=1))
        return 0
    for name in analysis.resampled:
        print(f"note: {name} is not uniformly sampled; resampled onto its median step")
    print(f"configuration {config.name}, {len(runs)} run(s)")
    print(table(report["channels"]))
    views = analysis.views(step)
    for ch, v in views.items():
        d, rv = v["by_direction"], v["near_reversals"]
        parts = [f"{ch}:"]
        if d["positive"] is not None and d["negative"] is not None:
            parts.append(f"mean residual +dir {d['mean_positive']:.3g} / -dir {d['mean_negative']:.3g}")
        if rv["rms_near"] is not None:
            parts.append(f"rms near reversals {rv['rms_near']:.3g} vs elsewhere {rv['rms_elsewhere']:.3g}")
        print("  " + parts[0] + " " + "; ".join(parts[1:]))
    print("worst segments:")
    for s in report["worst_segments"]:
        print(f"  {Path(s['run']).name:<24} {s['channel']:<9} t {s['t_start']:8.2f}-{s['t_end']:8.2f} s  rms {s['rms']:.3g}"
              f"  angle {s['angle_range'][0]:.3f}..{s['angle_range'][1]:.3f}"
              f"  velocity {s['velocity_range'][0]:.3g}..{s['velocity_range'][1]:.3g}")
    if args.plots:
        print(f"plots in {args.plots}")
    return 0
