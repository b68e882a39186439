"""The sine-velocity positioning test of the test stand (seed 6.3.3, Figs. 119-121).

The bearing follows omega(t) = V/2 (1 - cos(2 pi t / P)) from rest (V = 2.5e-3 rad/s
= 0.145 deg/s, P = 60 s: the seed's "whole range of velocities expected for the field
rotation", up to the largest rate outside a 1.5 deg zenith distance), 3 t dummy mass, the cascade of
Fig. 57. The error is theta_ref - band encoder, as the seed computed it. Backlash
active: width 20 arcsec at the bearing (estimate: the seed gives no width, it
attributes its ~20 arcsec start peak to the gear/pinion backlash), the pinion
resting on the negative flank at the start (as after a negative move).
The start transient is the first 10 s.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from . import Result, Row

NAME = "positioning"
TITLE = "Relative angular positioning accuracy on the sine-velocity test"
SEED = "seed 6.3.3, Figs. 119-121"

BACKLASH = {"width": 9.7e-5, "initial_contact": -1.0}  # rad (20 arcsec), start on the negative flank
TRANSIENT_S = 10.0


def run_test(effects=None, duration=120.0, seed=0):
    import jax

    from jaxsim.config import load_config
    from jaxsim.model import make_model
    from jaxsim.profiles import profile_params
    from jaxsim.simulate import simulate

    model, params = make_model(load_config("test_stand"), effects=effects)
    trace = simulate(model, params, "sine-velocity", profile_params("sine-velocity"), jax.random.PRNGKey(seed),
                     int(round(duration / model.dt)))
    return jax.tree_util.tree_map(np.asarray, trace)


def run(out_dir: Path, quick: bool = False) -> Result:
    from jaxsim import ARCSEC
    from jaxsim.metrics import REQUIREMENT_PTV_ARCSEC, REQUIREMENT_RMS_ARCSEC, window_stats

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    duration = 40.0 if quick else 120.0
    with_backlash = run_test({"backlash": BACKLASH}, duration)
    bare = run_test(None, duration)
    rows = []
    for label, tr, seed_rms in (("backlash", with_backlash, 1.4), ("default, no effect", bare, "–")):
        after = window_stats(tr.t, tr.encoder_error, TRANSIENT_S)
        start = window_stats(tr.t, tr.encoder_error, 0.0, TRANSIENT_S)
        rows += [
            Row(f"rms after the transient ({label})", after["rms"], seed_rms, "arcsec", "<= 2 (requirement)",
                after["rms"] <= REQUIREMENT_RMS_ARCSEC),
            Row(f"PtV after the transient ({label})", after["ptv"], "–", "arcsec", "<= 6 (requirement)",
                after["ptv"] <= REQUIREMENT_PTV_ARCSEC),
            Row(f"start transient peak |e| ({label})", start["max_abs"], 20.0 if label == "backlash" else "–",
                "arcsec", "information", None),
        ]
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    axes[0].plot(bare.t, np.rad2deg(bare.omega_ref), color="k")
    axes[0].set_ylabel("reference velocity\n[deg/s]")
    axes[0].set_title("Sine-velocity positioning test, test stand (cf. seed Figs. 119-121)")
    axes[1].plot(bare.t, np.rad2deg(bare.theta_ref), color="k")
    axes[1].set_ylabel("reference angle\n[deg]")
    axes[2].plot(with_backlash.t, with_backlash.encoder_error / ARCSEC, lw=0.6, label="backlash 20 arcsec")
    axes[2].plot(bare.t, bare.encoder_error / ARCSEC, lw=0.6, label="no effect")
    for y in (-2, 2):
        axes[2].axhline(y, color="r", ls="--", lw=0.8)
    axes[2].axvline(TRANSIENT_S, color="grey", ls=":", lw=0.8)
    axes[2].set_ylabel("error theta_ref - encoder\n[arcsec]")
    axes[2].set_xlabel("time [s]")
    axes[2].legend(fontsize=8, loc="upper right")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    fig.tight_layout()
    path = out_dir / "positioning.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    notes = ("Our model, with no hidden effect, tracks far better than the stand measured (1.4 arcsec rms): "
             "the measurement also holds effects the nominal model lacks (the seed names position-dependent "
             "friction and the band encoder's own arcsec-level error). With the motor-side velocity loop the "
             "pinion crosses the backlash gap while the bearing is still held by stiction, so the start "
             "transient here is the friction breakaway, not the gap.")
    return Result(NAME, TITLE, SEED, rows, [path], notes)
