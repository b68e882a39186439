"""The sine-velocity positioning test of the test stand (seed 6.3.3, Figs. 119-121), nominal and calibrated.

The bearing follows omega(t) = V/2 (1 - cos(2 pi t / P)) from rest (V = 2.5e-3 rad/s
= 0.145 deg/s, P = 60 s: the seed's "whole range of velocities expected for the field
rotation", up to the largest rate outside a 1.5 deg zenith distance), 3 t dummy mass, the cascade of
Fig. 57. The error is theta_ref - band encoder, as the seed computed it; the start transient is
the first 10 s, the rms is taken after it.

Three results side by side: the seed's measurement (1.4 arcsec rms after a ~20 arcsec start peak),
the nominal model (`test_stand`) and the calibrated one (`test_stand_calibrated`). What closes each
gap is shown by taking the calibrated model's changes away one at a time, and the random bearing
friction's part by its spread over realisations of the field. The seed's trace itself is a figure,
not data: it enters as its two numbers.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from . import Result, Row

NAME = "positioning"
TITLE = "Relative angular positioning accuracy on the sine-velocity test: seed, nominal and calibrated model"
SEED = "seed 6.3.3, Figs. 119-121"

TRANSIENT_S = 10.0
SEED_RMS_ARCSEC = 1.4  # seed 6.3.3: "a position error in the order of 1.4 arcsec (rms)"
SEED_PEAK_ARCSEC = 20.0  # seed 6.3.3: "the peak error of about 20 arcsec while the trajectory is starting"
RMS_BAND = (0.9, 2.0)  # arcsec: the calibrated stand must land here (issue 15)
PEAK_BAND = (10.0, 30.0)  # arcsec
NOMINAL, CALIBRATED = "test_stand", "test_stand_calibrated"
REALISATIONS = 8  # random-friction seeds 0..7 for the spread
ALT_TE = "alternative: 3x the transmission error, no random friction"
ALT_RF_AMPLITUDE = 0.27  # 1: the random friction's rms with which it alone lands near the seed's 1.4 arcsec
ALT_RF = f"alternative: random friction {ALT_RF_AMPLITUDE:g}, no transmission error"


def run_test(effects=None, duration=120.0, seed=0, config=NOMINAL):
    """One run of the test on `config` with `effects` added; the trace as numpy arrays."""
    return run_variants(config, {"run": lambda p: p}, duration, seed, effects)["run"]


def run_variants(config: str, variants: dict, duration: float, seed: int = 0, effects=None) -> dict:
    """{label: trace} of the test on `config` (with `effects` added) with each variant's parameter change
    (params -> params), one vmapped batch (one compilation)."""
    import jax
    import jax.numpy as jnp

    from jaxsim.config import load_config
    from jaxsim.model import make_model
    from jaxsim.profiles import profile_params
    from jaxsim.simulate import simulate

    model, params = make_model(load_config(config), effects=effects)
    trees = [jax.tree_util.tree_map(lambda x: jnp.asarray(x, float), change(params)) for change in variants.values()]
    batch = jax.tree_util.tree_map(lambda *xs: jnp.stack(xs), *trees)
    n = int(round(duration / model.dt))
    pp = profile_params("sine-velocity")
    traces = jax.jit(jax.vmap(lambda p: simulate(model, p, "sine-velocity", pp, jax.random.PRNGKey(seed), n)))(batch)
    traces = jax.tree_util.tree_map(np.asarray, traces)
    return {label: jax.tree_util.tree_map(lambda x, i=i: x[i], traces) for i, label in enumerate(variants)}


def figures(trace) -> dict:
    """rms and PtV after the start transient, peak |e| within it (arcsec)."""
    from jaxsim.metrics import window_stats

    after = window_stats(trace.t, trace.encoder_error, TRANSIENT_S)
    start = window_stats(trace.t, trace.encoder_error, 0.0, TRANSIENT_S)
    return {"rms_arcsec": float(after["rms"]), "ptv_arcsec": float(after["ptv"]),
            "start_peak_arcsec": float(start["max_abs"])}


def _effect(name, **values):
    def change(params):
        return params.replace(effects={**params.effects, name: {**params.effects[name], **values}})
    return change


def _without(*names):
    """The effects `names` at their neutral defaults (Effect.parameters), the rest of the model kept."""
    def change(params):
        from jaxsim.effects import REGISTRY

        return params.replace(effects={**params.effects, **{n: REGISTRY[n].default_params() for n in names}})
    return change


def _scaled(name, key, factor):
    """Effect `name`'s parameter `key` times `factor` (the calibrated value scaled, not a copy of it)."""
    def change(params):
        return _effect(name, **{key: factor * np.asarray(params.effects[name][key])})(params)
    return change


def _gains_of(config: str):
    def change(params):
        from jaxsim.config import load_config

        cfg = load_config(config)
        return params.replace(controller={**params["controller"], **{k: e.value for k, e in
                                                                     cfg.sections["controller"].items()}})
    return change


def _then(*changes):
    def change(params):
        for c in changes:
            params = c(params)
        return params
    return change


CALIBRATED_EFFECTS = ("transmission_error", "random_friction", "harmonic_drive_friction", "backlash")


def ablations() -> dict:
    """The calibrated model, and it with each of its changes from the nominal taken away."""
    no_effect = _without(*CALIBRATED_EFFECTS)
    return {
        "calibrated": lambda p: p,
        "without the transmission error": _without("transmission_error"),
        "without the random friction": _without("random_friction"),
        "without the HD friction": _without("harmonic_drive_friction"),
        "without the backlash": _without("backlash"),
        "with test_stand's gains": _gains_of(NOMINAL),
        "with its gains only, no effect": no_effect,
        "with test_stand's gains, no effect (= nominal)": _then(no_effect, _gains_of(NOMINAL)),
        # Alternatives the seed's one rms cannot tell apart from the calibration: all of it from one source.
        ALT_TE: _then(_without("random_friction"), _scaled("transmission_error", "amplitude", 3.0)),
        ALT_RF: _then(_without("transmission_error"), _effect("random_friction", amplitude=ALT_RF_AMPLITUDE)),
    }


def compute(quick: bool = False) -> dict:
    duration = 40.0 if quick else 120.0
    nominal = run_variants(NOMINAL, {"nominal": lambda p: p}, duration)["nominal"]
    variants = ablations()
    n_real = 2 if quick else REALISATIONS
    for s in range(1, n_real):
        variants[f"random friction, realisation {s}"] = _effect("random_friction", seed=float(s))
    calibrated = run_variants(CALIBRATED, variants, duration)
    return {"duration": duration, "nominal": nominal, "calibrated": calibrated,
            "figures": {"nominal": figures(nominal), **{k: figures(v) for k, v in calibrated.items()}}}


def summary(c: dict) -> dict:
    """The three results (--json): seed, nominal, calibrated; and the calibrated model's ablations and spread."""
    f = c["figures"]
    realisations = [f["calibrated"]] + [v for k, v in f.items() if k.startswith("random friction, realisation")]
    rms = np.array([r["rms_arcsec"] for r in realisations])
    peak = np.array([r["start_peak_arcsec"] for r in realisations])
    return {
        "seed": {"rms_arcsec": SEED_RMS_ARCSEC, "start_peak_arcsec": SEED_PEAK_ARCSEC, "source": SEED},
        "nominal": {"config": NOMINAL, **f["nominal"]},
        "calibrated": {"config": CALIBRATED, **f["calibrated"],
                       "bands": {"rms_arcsec": list(RMS_BAND), "start_peak_arcsec": list(PEAK_BAND)}},
        "calibrated_realisations": {"n": len(realisations), "rms_arcsec": {"mean": float(rms.mean()),
                                                                          "min": float(rms.min()),
                                                                          "max": float(rms.max())},
                                    "start_peak_arcsec": {"mean": float(peak.mean()), "min": float(peak.min()),
                                                          "max": float(peak.max())}},
        "ablations": {k: v for k, v in f.items() if k not in ("nominal", "calibrated")
                      and not k.startswith("random friction, realisation")},
        "duration_s": c["duration"], "transient_s": TRANSIENT_S,
    }


def run(out_dir: Path, quick: bool = False) -> Result:
    from jaxsim.metrics import REQUIREMENT_PTV_ARCSEC, REQUIREMENT_RMS_ARCSEC

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    c = compute(quick)
    s = summary(c)
    nom, cal = s["nominal"], s["calibrated"]
    lo, hi = RMS_BAND
    plo, phi = PEAK_BAND
    rows = [
        Row("nominal: rms after the start", nom["rms_arcsec"], SEED_RMS_ARCSEC, "arcsec", "<= 2 (requirement)",
            nom["rms_arcsec"] <= REQUIREMENT_RMS_ARCSEC),
        Row("nominal: PtV after the start", nom["ptv_arcsec"], "–", "arcsec", "<= 6 (requirement)",
            nom["ptv_arcsec"] <= REQUIREMENT_PTV_ARCSEC),
        Row("nominal: start peak |e|", nom["start_peak_arcsec"], SEED_PEAK_ARCSEC, "arcsec", "information", None),
        Row("calibrated: rms after the start", cal["rms_arcsec"], SEED_RMS_ARCSEC, "arcsec", f"{lo:g}-{hi:g} (seed band)",
            lo <= cal["rms_arcsec"] <= hi),
        Row("calibrated: PtV after the start", cal["ptv_arcsec"], "–", "arcsec", "information", None),
        Row("calibrated: start peak |e|", cal["start_peak_arcsec"], SEED_PEAK_ARCSEC, "arcsec",
            f"{plo:g}-{phi:g} (seed band)", plo <= cal["start_peak_arcsec"] <= phi),
    ]
    spread = s["calibrated_realisations"]
    rows.append(Row(f"calibrated, {spread['n']} random-friction realisations: rms (mean, min-max)",
                    f"{spread['rms_arcsec']['mean']:.2f} ({spread['rms_arcsec']['min']:.2f}-"
                    f"{spread['rms_arcsec']['max']:.2f})", SEED_RMS_ARCSEC, "arcsec", "information", None))
    rows.append(Row(f"calibrated, {spread['n']} realisations: start peak (mean, min-max)",
                    f"{spread['start_peak_arcsec']['mean']:.1f} ({spread['start_peak_arcsec']['min']:.1f}-"
                    f"{spread['start_peak_arcsec']['max']:.1f})", SEED_PEAK_ARCSEC, "arcsec", "information", None))
    for label, v in s["ablations"].items():
        rows.append(Row(f"calibrated {label}: rms / start peak",
                        f"{v['rms_arcsec']:.3g} / {v['start_peak_arcsec']:.3g}", "–", "arcsec", "information", None))
    path = out_dir / "positioning.png"
    _figure(c, s, path)
    notes = ("The nominal model tracks about 100 times better than the stand measured. The calibrated one "
             "(test_stand_calibrated: slower position and velocity-integral loops, Harmonic Drive friction and "
             "transmission error, random bearing friction along the raceway, backlash) lands in the seed's bands. "
             "The rows 'calibrated without ...' take its changes away one at a time. The start peak is the slower "
             "loops' doing: the bearing sticks while the reference runs ahead, and the error builds up until the "
             "integrators reach the breakaway torque. The backlash changes nothing, because the motor-side velocity "
             "loop crosses the gap while the bearing still sticks. The rms after the start comes from the "
             "transmission error and the random friction, which the slower loops reject less. The gains and "
             "the random friction's level are identified from the two seed numbers, so the match itself is not "
             "evidence. The evidence is that every value is plausible and sourced (derot config show "
             "test_stand_calibrated). The calibrated stand's PtV after the start exceeds the 6 arcsec requirement; "
             "the seed reports only the rms. The seed's trace is a figure, not data: it is drawn as its two numbers.")
    return Result(NAME, TITLE, SEED, rows, [path], notes, summary=s, markdown=gap_table(s))


def gap_table(s: dict) -> list[str]:
    """Markdown: each measured figure of the seed, the nominal and calibrated model's, and what closed the gap
    (from the ablations; the modes from the linearised plants)."""
    from jaxsim.config import load_config
    from jaxsim.linear import eigenfrequencies
    from jaxsim.model import make_model

    modes = {}
    for name in (NOMINAL, CALIBRATED):
        model, params = make_model(load_config(name), noise=False)
        modes[name] = (eigenfrequencies(model, params, "sliding"), eigenfrequencies(model, params, "stick"))
    a, nom, cal = s["ablations"], s["nominal"], s["calibrated"]
    spread = s["calibrated_realisations"]["rms_arcsec"]
    nominal_gains, slow_loops = a["with test_stand's gains"], a["with its gains only, no effect"]

    def hz(name):
        slide, stick = modes[name]
        return f"{slide[-1]:.3g} Hz sliding (support), {stick[0]:.3g} Hz in stick"

    return [
        "### What closes the gap", "",
        "| seed (measured) | nominal model (test_stand) | calibrated model (test_stand_calibrated) | what closed it |",
        "|---|---|---|---|",
        f"| rms after the start: {SEED_RMS_ARCSEC} arcsec | {nom['rms_arcsec']:.3g} arcsec | "
        f"{cal['rms_arcsec']:.3g} arcsec ({s['calibrated_realisations']['n']} realisations of the random field: "
        f"{spread['min']:.3g}-{spread['max']:.3g}, mean {spread['mean']:.3g}) | the random friction along the raceway "
        f"(without it {a['without the random friction']['rms_arcsec']:.3g}) and the HD transmission error (without "
        f"it {a['without the transmission error']['rms_arcsec']:.3g}), passed by the slower loops (with the nominal "
        f"gains {nominal_gains['rms_arcsec']:.3g}; the slower loops alone "
        f"{slow_loops['rms_arcsec']:.3g}) |",
        f"| start peak: ~{SEED_PEAK_ARCSEC:g} arcsec | {nom['start_peak_arcsec']:.3g} arcsec | "
        f"{cal['start_peak_arcsec']:.3g} arcsec | the slower position and velocity-integral loops (alone: "
        f"{slow_loops['start_peak_arcsec']:.3g}; with the nominal gains "
        f"{nominal_gains['start_peak_arcsec']:.3g}); not the backlash "
        f"(without it {a['without the backlash']['start_peak_arcsec']:.3g}): the motor-side velocity loop crosses "
        "the gap while the bearing still sticks |",
        f"| low mode: ~9 Hz (seed 6.3.2) | {hz(NOMINAL)} | {hz(CALIBRATED)} | not closed: the nearest is the stick "
        "regime's drive mode (the motor and HD inertia on the HD and support springs, the bearing held by its "
        "bristles; not the bristles' own mode). A 9 Hz stick mode needs a softer HD (the frequency-response rows) "
        "and moves the sliding HD mode away from the seed's 30 Hz; the seed's data cannot decide |",
        "",
        "The seed's one rms cannot apportion the broadband error between its two sources. The transmission error "
        f"alone at 3 times the catalogue figure gives {a[ALT_TE]['rms_arcsec']:.3g} arcsec, the random friction "
        f"alone (rms {ALT_RF_AMPLITUDE:g}) {a[ALT_RF]['rms_arcsec']:.3g} arcsec, against the calibration's "
        f"{cal['rms_arcsec']:.3g}. A measurement at two bearing speeds would separate them: the transmission "
        "error's frequency is twice the motor speed, the random friction's the bearing speed over the correlation "
        "length. The start peak is the slower loops' doing in every variant.",
    ]


def _figure(c: dict, s: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from jaxsim import ARCSEC

    nominal, calibrated = c["nominal"], c["calibrated"]["calibrated"]
    fig, axes = plt.subplots(3, 1, figsize=(8, 8.5), gridspec_kw={"height_ratios": [1, 2.2, 1.6]})
    axes[0].plot(nominal.t, np.rad2deg(nominal.omega_ref), color="k")
    axes[0].set_ylabel("reference velocity\n[deg/s]")
    axes[0].set_title("Sine-velocity positioning test, test stand (cf. seed Figs. 119-121)")
    ax = axes[1]
    ax.plot(calibrated.t, calibrated.encoder_error / ARCSEC, lw=0.6, color="C3",
            label=f"calibrated ({s['calibrated']['rms_arcsec']:.2f} arcsec rms after {TRANSIENT_S:g} s)")
    ax.plot(nominal.t, nominal.encoder_error / ARCSEC, lw=0.8, color="C0",
            label=f"nominal ({s['nominal']['rms_arcsec']:.3f} arcsec rms)")
    ax.axhspan(-SEED_RMS_ARCSEC, SEED_RMS_ARCSEC, color="k", alpha=0.12,
               label=f"seed, measured: +-{SEED_RMS_ARCSEC} arcsec rms (trace not available as data)")
    ax.plot([1.0], [SEED_PEAK_ARCSEC], marker="v", color="k", ls="none", ms=8,
            label=f"seed: ~{SEED_PEAK_ARCSEC:g} arcsec start peak")
    ax.axvline(TRANSIENT_S, color="grey", ls=":", lw=0.8)
    ax.set_ylabel("error theta_ref - encoder\n[arcsec]")
    ax.set_xlabel("time [s]")
    ax.legend(fontsize=7, loc="upper right")
    ax = axes[2]
    labels = ["seed", "nominal"] + list(s["ablations"])
    labels.insert(2, "calibrated")
    rms = [SEED_RMS_ARCSEC, s["nominal"]["rms_arcsec"], s["calibrated"]["rms_arcsec"]] + \
        [v["rms_arcsec"] for v in s["ablations"].values()]
    peak = [SEED_PEAK_ARCSEC, s["nominal"]["start_peak_arcsec"], s["calibrated"]["start_peak_arcsec"]] + \
        [v["start_peak_arcsec"] for v in s["ablations"].values()]
    x = np.arange(len(labels))
    ax.bar(x - 0.2, rms, 0.4, color="C3", label="rms after the start [arcsec]")
    ax2 = ax.twinx()
    ax2.bar(x + 0.2, peak, 0.4, color="C7", label="start peak [arcsec]")
    ax.set_xticks(x, [lb.replace("without the ", "no ").replace("test_stand's gains", "nominal gains")
                      for lb in labels], rotation=25, ha="right", fontsize=7)
    ax.set_ylabel("rms [arcsec]", color="C3")
    ax2.set_ylabel("start peak [arcsec]", color="C7")
    ax.set_yscale("log")
    ax2.set_yscale("log")
    for axis in axes[:2]:
        axis.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
