"""Frequency response of the test stand (seed 6.3.2, Fig. 118, eq. 80, Table 24).

The seed measured theta_GC / T with a sine sweep on the stand, found it "highly damped due
to the bearing friction", fitted H(s) = 1/(J_E s^2 + d_E s) (eq. 80) and saw rotational
eigenfrequencies "around 9 Hz" (support structure) and "around 30 Hz" (Harmonic Drive).

Ours: a simulated stepped sine on the plant alone (jaxsim.frf: no controller, so no
feedback bias), input the bearing-referred drive torque N tau_m, output the band-encoder
angle, demodulated per frequency (lock-in).

Operating point, and why: eq. 80 is a free rotor with a damper -- no spring -- so the
measured response was that of a *sliding* bearing, friction acting as viscous damping d_E.
We therefore excite on top of a steady rotation at 1 rpm (0.105 rad/s, the speed of the
seed's running-friction figure, Table 22), where the Stribeck term has died out
(exp(-v/vs) = 1e-3) and the LuGre friction linearises to the Table-24 damper d_GC = Fv that
the seed's own simulation used; the torque amplitude keeps the velocity within +-6 % of it.
A second, small-amplitude run at rest (pre-sliding: the bristles a spring sigma0) shows the
alternative the docs discuss (docs/model.md): a finite static compliance, not eq. 80's form.

Overlaid: python-control's Bode of jaxsim.linear.linear_plant (sliding and stick), the
eq. 80 least-squares fit (below 5 Hz, a sixth of the first mode, where one rigid body
holds), and the eigenfrequencies from jaxsim.linear.eigenfrequencies.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from . import Result, Row

NAME = "frequency-response"
TITLE = "Test-stand frequency response: simulated stepped sine, eq. 80 fit, eigenfrequencies"
SEED = "seed 6.3.2, Fig. 118, eq. 80, Table 24"

OMEGA_SLIDING = 2 * np.pi / 60  # rad/s: 1 rpm
AMPLITUDE_SLIDING = 50.0  # N m at the bearing: velocity swing <= 50/7.8e3 = 0.0064 rad/s (6 % of 1 rpm)
AMPLITUDE_STICK = 0.5  # N m at the bearing: bristle deflection ~1e-7 rad << g/sigma0 = 3e-5 rad
FIT_MAX_HZ = 5.0
SEED_MODES = {"support structure": 9.0, "Harmonic Drive": 30.0}  # seed 6.3.2, "around"
MODE_TOLERANCE = 0.20  # "around", read off a log-frequency Bode plot
SEED_DGC = 7.7e3  # Table 24: d_GC ~ Fv, the value that matched the measured FRF
# Rows that do not pass, with the reason (the test asserts exactly these fail).
KNOWN_DISCREPANCIES = {
    "support-structure mode (sliding)":
        "Table 24's k_S = 1.6e7 N m/rad on J_BF = 81.75 kg m^2 alone rings at sqrt(k_S/J_BF)/2 pi = 70 Hz; "
        "no friction state of the Table-24 model has a ~9 Hz support mode",
}


def frequencies(quick: bool):
    window = 5.0 if quick else 10.0
    base = np.geomspace(0.2 if quick else 0.1, 100.0, 28 if quick else 60)
    dense = [np.arange(24.0, 36.1, 2.0 if quick else 0.5),  # HD mode, sliding
             np.arange(8.0, 13.1, 1.0 if quick else 0.25),  # first stick mode
             np.arange(60.0, 80.1, 4.0 if quick else 1.0)]  # support mode, sliding
    f = np.unique(np.round(np.concatenate([base, *dense]) * window) / window)
    return f[f > 0], window


def compute(quick: bool = False) -> dict:
    from jaxsim.config import load_config
    from jaxsim.frf import fit_rigid_body, linear_frf, rigid_body_frf, steady_drive_torque, stepped_sine, stribeck_slope
    from jaxsim.linear import eigenfrequencies, mechanics_numpy
    from jaxsim.mechanics import bearing_referred_inertia
    from jaxsim.model import make_model

    model, params = make_model(load_config("test_stand"), noise=False)
    f, window = frequencies(quick)
    settle = 1.5 if quick else 2.0
    out = {"f": f}
    out["H_slide"], ok1 = stepped_sine(model, params, f, AMPLITUDE_SLIDING, OMEGA_SLIDING, settle, window)
    out["H_stick"], ok2 = stepped_sine(model, params, f, AMPLITUDE_STICK, 0.0, settle, window)
    out["finite"] = ok1 and ok2
    f_dense = np.geomspace(0.05, 200.0, 800)
    out["f_dense"] = f_dense
    out["L_slide"] = linear_frf(model, params, f_dense, "sliding")
    out["L_stick"] = linear_frf(model, params, f_dense, "stick")
    out["L_slide_at_f"] = linear_frf(model, params, f, "sliding")
    out["L_stick_at_f"] = linear_frf(model, params, f, "stick")
    J, d, rms_db, rms_deg = fit_rigid_body(f, out["H_slide"], FIT_MAX_HZ)
    out.update(J=J, d=d, fit_rms_db=rms_db, fit_rms_deg=rms_deg, fit_dense=rigid_body_frf(f_dense, J, d))
    out["J_rigid"] = float(bearing_referred_inertia(model.structure, params))
    mech, M, D, K, b = mechanics_numpy(model, params, "sliding")
    r = np.asarray(mech.r, float)
    out["d_drive"] = float(r @ (D - float(params["friction"]["viscous"]) * np.outer(b, b)) @ r)  # d_M N^2
    out["slope"] = stribeck_slope(params, OMEGA_SLIDING)
    out["Fv"] = float(params["friction"]["viscous"])
    out["bias"] = steady_drive_torque(model, params, OMEGA_SLIDING)
    out["N"] = float(mech.ratio)
    out["modes_slide"] = eigenfrequencies(model, params, "sliding")
    out["modes_stick"] = eigenfrequencies(model, params, "stick")
    sp = params["support"]
    out["support_alone"] = float(np.sqrt(float(sp["stiffness"]) / float(sp["inertia"])) / (2 * np.pi))
    # HD mode as seen in the simulated FRF: the peak of |H / H_eq80| between 15 and 50 Hz.
    band = (f > 15) & (f < 50)
    ratio = np.abs(out["H_slide"] / rigid_body_frf(f, J, d))
    out["peak_hd"] = float(f[band][np.argmax(ratio[band])])
    band = (f > 5) & (f < 20)
    out["peak_stick"] = float(f[band][np.argmax(np.abs(out["H_stick"][band]))])
    out.update(low_mode(model, params))
    for key, H, L in (("slide", out["H_slide"], out["L_slide_at_f"]), ("stick", out["H_stick"], out["L_stick_at_f"])):
        e = H / L
        out[f"dev_db_{key}"] = float(np.max(np.abs(20 * np.log10(np.abs(e)))))
        out[f"dev_deg_{key}"] = float(np.max(np.abs(np.rad2deg(np.angle(e)))))
    return out


def low_mode(model, params) -> dict:
    """What would put a mode at the seed's 9 Hz, from the linearised plant (jaxsim.linear.eigenfrequencies):
    the HD stiffness that brings the stick regime's lowest mode to 9 Hz, and the sliding HD mode it then
    gives; the stick mode at a bristle stiffness 10 and 100 times lower (it is not the bristles' mode); the
    modes of the calibrated configuration."""
    from scipy.optimize import brentq

    from jaxsim.config import load_config
    from jaxsim.linear import eigenfrequencies
    from jaxsim.model import make_model

    def varied(section, **values):
        return params.replace(**{section: {**params[section], **values}})

    target = SEED_MODES["support structure"]
    k0 = float(params["transmission"]["stiffness"])
    k9 = brentq(lambda k: eigenfrequencies(model, varied("transmission", stiffness=k), "stick")[0] - target,
                0.1 * k0, k0, xtol=1.0)
    sigma0 = float(params["friction"]["bristle_stiffness"])
    from .positioning import CALIBRATED

    cal_model, cal_params = make_model(load_config(CALIBRATED), noise=False)
    return {"k_hd_9hz": k9, "k_hd": k0,
            "modes_slide_k9": eigenfrequencies(model, varied("transmission", stiffness=k9), "sliding"),
            "stick_sigma0": {f: eigenfrequencies(model, varied("friction", bristle_stiffness=sigma0 * f), "stick")[0]
                             for f in (0.1, 0.01)},
            "calibrated_stick": eigenfrequencies(cal_model, cal_params, "stick"),
            "calibrated_slide": eigenfrequencies(cal_model, cal_params, "sliding")}


def run(out_dir: Path, quick: bool = False) -> Result:
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    r = compute(quick)
    tol = f"within {MODE_TOLERANCE:.0%}"
    d_expect = r["slope"] + r["d_drive"]

    def near(x, ref):
        return abs(x / ref - 1) <= MODE_TOLERANCE

    hd_slide, support_slide = r["modes_slide"][0], r["modes_slide"][1]
    rows = [
        Row(f"J_E, eq. 80 fit (<= {FIT_MAX_HZ:g} Hz, sliding at 1 rpm)", r["J"], "–", "kg m^2",
            f"rigid r'Mr = {r['J_rigid']:.4g}: 5 %", abs(r["J"] / r["J_rigid"] - 1) <= 0.05),
        Row("d_E, eq. 80 fit", r["d"], SEED_DGC, "N m s/rad", "within 5 % of d_GC", abs(r["d"] / SEED_DGC - 1) <= 0.05),
        Row("  expectation dT_ss/dv(1 rpm) + d_M N^2", d_expect, "–", "N m s/rad", "fit within 5 %",
            abs(r["d"] / d_expect - 1) <= 0.05),
        Row("  eq. 80 fit residual (magnitude / phase)", f"{r['fit_rms_db']:.2g} dB / {r['fit_rms_deg']:.2g} deg", "–",
            "rms", "–", None),
        Row("  corner frequency d_E / (2 pi J_E)", r["d"] / (2 * np.pi * r["J"]), "–", "Hz", "–", None),
        Row("Harmonic Drive mode (sliding)", hd_slide, SEED_MODES["Harmonic Drive"], "Hz", tol,
            near(hd_slide, SEED_MODES["Harmonic Drive"])),
        Row("  peak of |H_sim / H_eq80| (simulated FRF)", r["peak_hd"], SEED_MODES["Harmonic Drive"], "Hz", tol,
            near(r["peak_hd"], SEED_MODES["Harmonic Drive"])),
        Row("support-structure mode (sliding)", support_slide, SEED_MODES["support structure"], "Hz", tol,
            near(support_slide, SEED_MODES["support structure"])),
        Row("  sqrt(k_S / J_BF) / 2 pi (Table 24)", r["support_alone"], "–", "Hz", "–", None),
        Row("pre-sliding (stick) modes", " / ".join(f"{x:.3g}" for x in r["modes_stick"]), "9 / 30", "Hz",
            "info: other regime", None),
        Row("  lowest peak of the simulated pre-sliding FRF", r["peak_stick"], "–", "Hz", "–", None),
        Row("  stick mode with sigma0 / 10, / 100 (not the bristles' mode)",
            " / ".join(f"{x:.3g}" for x in r["stick_sigma0"].values()), "–", "Hz", "info", None),
        Row(f"k_HD for a 9 Hz lowest stick mode (configured: {r['k_hd']:.3g})", r["k_hd_9hz"], "–", "N m/rad", "info",
            None),
        Row("  its sliding modes (HD, support)", " / ".join(f"{x:.3g}" for x in r["modes_slide_k9"]), "30 / 9",
            "Hz", "info: HD mode leaves 30", None),
        Row("test_stand_calibrated: stick / sliding modes", " / ".join(f"{x:.3g}" for x in r["calibrated_stick"])
            + " ; " + " / ".join(f"{x:.3g}" for x in r["calibrated_slide"]), "9 / 30", "Hz",
            "info: linear part unchanged", None),
        Row("sim vs linear_plant FRF, sliding, 0.1-100 Hz", r["dev_db_slide"], "–", "dB (max)", "<= 0.5 dB",
            r["dev_db_slide"] <= 0.5),
        Row("  phase", r["dev_deg_slide"], "–", "deg (max)", "<= 3 deg", r["dev_deg_slide"] <= 3.0),
        Row("sim vs linear_plant FRF, pre-sliding", r["dev_db_stick"], "–", "dB (max)", "<= 0.5 dB",
            r["dev_db_stick"] <= 0.5),
        Row("  phase", r["dev_deg_stick"], "–", "deg (max)", "<= 3 deg", r["dev_deg_stick"] <= 3.0),
        Row("all simulated runs finite", str(r["finite"]), "–", "", "True", r["finite"]),
    ]
    path = out_dir / "frequency_response.png"
    _figure(r, path)
    notes = (f"Stepped sine, open loop, {len(r['f'])} frequencies {r['f'][0]:g}-{r['f'][-1]:g} Hz; sliding at 1 rpm "
             f"(bias {r['bias']:.4g} N m at the bearing = {r['bias'] / r['N']:.3g} N m at the motor, amplitude "
             f"{AMPLITUDE_SLIDING:g} N m), pre-sliding at rest (amplitude {AMPLITUDE_STICK:g} N m). The seed prints no "
             "J_E, d_E; d_E is compared with Table 24's d_GC ~ Fv = 7.7e3, the value the seed needed to match the "
             "measured FRF (the fit includes the motor's d_M N^2 = 111). Mode tolerance 20 %: the seed's 'around', "
             "read off a log-frequency plot. Known discrepancy: " + "; ".join(KNOWN_DISCREPANCIES.values()) + ".")
    return Result(NAME, TITLE, SEED, rows, [path], notes=notes)


def _figure(r, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_m, ax_p) = plt.subplots(2, 1, figsize=(9, 8), sharex=True)
    f, fd = r["f"], r["f_dense"]

    def mag(H):
        return 20 * np.log10(np.abs(H))

    def phase(H):
        return np.rad2deg(np.unwrap(np.angle(H)))

    ax_m.plot(fd, mag(r["L_slide"]), "-", color="C0", lw=1.2, label="linear_plant, sliding (d_GC = Fv), python-control")
    ax_m.plot(f, mag(r["H_slide"]), "o", color="C0", ms=4, mfc="none", label="simulated stepped sine, sliding at 1 rpm")
    ax_m.plot(fd, mag(r["fit_dense"]), "--", color="k", lw=1.0,
              label=f"eq. 80 fit 1/(J_E s^2 + d_E s): J_E = {r['J']:.4g} kg m^2, d_E = {r['d']:.4g} N m s/rad")
    ax_m.plot(fd, mag(r["L_stick"]), "-", color="C1", lw=1.0, label="linear_plant, stick (bristle spring sigma0)")
    ax_m.plot(f, mag(r["H_stick"]), "s", color="C1", ms=3.5, mfc="none", label="simulated stepped sine, pre-sliding at rest")
    ax_p.plot(fd, phase(r["L_slide"]), "-", color="C0", lw=1.2)
    ax_p.plot(f, phase(r["H_slide"]), "o", color="C0", ms=4, mfc="none")
    ax_p.plot(fd, phase(r["fit_dense"]), "--", color="k", lw=1.0)
    ax_p.plot(fd, phase(r["L_stick"]), "-", color="C1", lw=1.0)
    ax_p.plot(f, phase(r["H_stick"]), "s", color="C1", ms=3.5, mfc="none")
    for ax in (ax_m, ax_p):
        for k, x in enumerate(r["modes_slide"]):
            ax.axvline(x, color="C0", ls=":", lw=0.9, label="eigenfrequencies, sliding" if (k == 0 and ax is ax_m) else None)
        for k, x in enumerate(r["modes_stick"]):
            ax.axvline(x, color="C1", ls=":", lw=0.9, label="eigenfrequencies, stick" if (k == 0 and ax is ax_m) else None)
        for k, x in enumerate(SEED_MODES.values()):
            ax.axvspan(x * (1 - MODE_TOLERANCE), x * (1 + MODE_TOLERANCE), color="0.85", zorder=0,
                       label="seed: 'around 9 Hz' and 'around 30 Hz' (+-20 %)" if (k == 0 and ax is ax_m) else None)
        ax.axvline(FIT_MAX_HZ, color="k", ls="-.", lw=0.6)
        ax.grid(True, which="both", alpha=0.3)
        ax.set_xscale("log")
    ax_m.text(FIT_MAX_HZ, ax_m.get_ylim()[0] + 3, " fit band ends", fontsize=7)
    ax_m.set_ylabel("|theta_band / (N tau_m)| [dB re 1 rad/(N m)]")
    ax_p.set_ylabel("phase [deg]")
    ax_p.set_xlabel("frequency [Hz]")
    ax_m.set_title("Test stand, bearing angle per bearing-referred drive torque, open loop (cf. seed Fig. 118)")
    ax_m.legend(fontsize=7, loc="lower left")
    ax_p.set_xlim(fd[0], fd[-1])
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
