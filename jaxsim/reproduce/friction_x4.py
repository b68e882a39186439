"""The positioning test with the friction simulator raising the friction in steps up to 4x
(seed 6.3.3.1, Fig. 122): 'the controller is able to react to the change of the friction
torque (up to 4 times higher) keeping the position error'.

The `friction_scale` effect multiplies Fc, Fs and Fv by 1, 2, 3, 4 in steps (each ramped over
1 s); for each level the error rms and PtV after the step (the 3 s after a step
excluded) and the peak at the step.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from . import Result, Row

NAME = "friction-x4"
TITLE = "Positioning accuracy with friction raised in steps up to 4x"
SEED = "seed 6.3.3.1, Fig. 122"

SETTLE_S = 3.0  # s excluded after each step
RAMP_S = 1.0  # s, duration of each step (estimate: the seed does not say how fast the simulator acts)


def run(out_dir: Path, quick: bool = False) -> Result:
    from jaxsim import ARCSEC
    from jaxsim.metrics import REQUIREMENT_PTV_ARCSEC, REQUIREMENT_RMS_ARCSEC, window_stats

    from .positioning import TRANSIENT_S, run_test

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    step = 15.0 if quick else 30.0
    duration = 4 * step
    steps = [step, 2 * step, 3 * step]
    times, factors = [0.0], [1.0]
    for i, ts in enumerate(steps):
        times += [ts, ts + RAMP_S]
        factors += [1.0 + i, 2.0 + i]
    effect = {"friction_scale": {"profile_time": times, "profile_factor": factors}}
    tr = run_test(effect, duration)
    rows = []
    edges = [TRANSIENT_S] + steps + [duration]
    for level, (a, b) in enumerate(zip(edges[:-1], edges[1:], strict=True), start=1):
        begin = a if level == 1 else a + SETTLE_S
        stats = window_stats(tr.t, tr.encoder_error, begin, b)
        rows.append(Row(f"friction x{level}: rms, {begin:g}-{b:g} s", stats["rms"], "kept", "arcsec",
                        "<= 2 (requirement)", stats["rms"] <= REQUIREMENT_RMS_ARCSEC))
        rows.append(Row(f"friction x{level}: PtV, {begin:g}-{b:g} s", stats["ptv"], "–", "arcsec",
                        "<= 6 (requirement)", stats["ptv"] <= REQUIREMENT_PTV_ARCSEC))
        if level > 1:
            peak = window_stats(tr.t, tr.encoder_error, a, a + SETTLE_S)["max_abs"]
            rows.append(Row(f"friction x{level}: peak |e| at the step", peak, "–", "arcsec", "information", None))
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True)
    axes[0].plot(tr.t, np.interp(tr.t, times, factors), color="k")
    axes[0].set_ylabel("friction factor [1]")
    axes[0].set_title("Friction simulator steps up to 4x during the positioning test (cf. seed Fig. 122)")
    axes[1].plot(tr.t, tr.encoder_error / ARCSEC, lw=0.6)
    for y in (-2, 2):
        axes[1].axhline(y, color="r", ls="--", lw=0.8)
    axes[1].set_ylabel("error theta_ref - encoder [arcsec]")
    axes[1].set_xlabel("time [s]")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    fig.tight_layout()
    path = out_dir / "friction_x4.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return Result(NAME, TITLE, SEED, rows, [path],
                  notes="The seed gives no numbers for Fig. 122, only that the error was kept; we compare each level "
                        "with the 2 arcsec rms / 6 arcsec PtV requirement. Where a level fails, look at the figure: "
                        "at 3-4x friction the Stribeck slope, 3-4x steeper, undamps the support mode while the "
                        "reference slows through ~0.005 rad/s (the same mechanism as the constant-sigma1 pitfall "
                        "in docs/model.md).")
