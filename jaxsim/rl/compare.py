"""The held-out comparison of `derot compensators`: compensators x scenarios, statistics, pictures."""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import numpy as np

from ..metrics import REQUIREMENT_PTV_ARCSEC, REQUIREMENT_RMS_ARCSEC
from .episode import OBSERVATION
from .evaluate import Compensator, evaluate_compensator
from .policies import load_policy
from .scenarios import HELD_OUT_SEED, REGIMES, ScenarioSet, regime_names, training_spec
from .stats import paired_comparison, quantiles

DATA = Path(__file__).parent / "data"
ORACLE = "lugre_exact"  # the oracle bound's name in the tables
BASELINES = ("classical", "lugre")  # what a learned compensator must beat (lugre: the nominal model's)
EASY = "easy_sky"  # the regime a learned compensator must not lose on; the others are the hard ones
ALPHA = 0.01  # the target's significance level (issue 17: p < 0.01)


def shipped_models() -> list[Path]:
    """The compensator checkpoints shipped with the package (jaxsim/rl/data/*.npz)."""
    return sorted(DATA.glob("*.npz"))


def held_out_ids(n: int, seed: int = HELD_OUT_SEED, campaign=None, pre_roll: float = 10.0,
                 exposure: float = 120.0) -> tuple[dict, np.ndarray]:
    """Scenario sets per compensation ("none", "lugre") of the held-out plan and its simulated rows: the first n
    of each regime (stratum), the regimes' conditions taken over the held-out exposure window."""
    size = int(np.ceil(n * 1.05)) + 16
    for _ in range(6):
        sets = {c: ScenarioSet(training_spec(campaign, seed, size * max(1, len(_regimes(campaign))), c, pre_roll,
                                             exposure)) for c in ("none", "lugre")}
        ss = sets["none"]
        reg = ss.regime(ss.ids)
        picked = [ss.ids[reg == r][:n] for r in regime_names(ss.spec)]
        if all(len(p) >= n for p in picked):
            return sets, np.sort(np.concatenate(picked))
        size *= 2
    raise ValueError(f"fewer than {n} simulated scenarios in a regime of the held-out space")


def _regimes(campaign) -> list[str]:
    return regime_names(training_spec(campaign, HELD_OUT_SEED, 1))


def load_compensators(models: list[str | Path], held_out_seed: int) -> list[Compensator]:
    comps = [Compensator("classical", "none"), Compensator("lugre", "lugre"),
             Compensator(ORACLE, "lugre", exact=True)]
    names = {c.name for c in comps}
    for m in models:
        if not Path(m).is_file():
            raise ValueError(f"--models {m}: no such file (a compensator checkpoint .npz of derot rl train --algo "
                             "diffsim, or an SB3 model .zip with its .json)")
        if Path(m).suffix.lower() not in (".npz", ".zip"):
            raise ValueError(f"--models {m}: not a compensator: a checkpoint .npz (derot rl train --algo diffsim) "
                             "or an SB3 model .zip (--algo sac|td3|ppo)")
        try:
            policy = load_policy(m)
        except (ValueError, OSError, KeyError, zipfile.BadZipFile) as exc:
            raise ValueError(f"--models {m}: cannot be read as a compensator ({type(exc).__name__}: "
                             f"{str(exc).splitlines()[0] if str(exc) else 'damaged'})") from None
        env = policy.meta.get("env", {})
        width = int(np.shape(policy.layers[0][0])[0]) if policy.layers else -1
        if width != len(OBSERVATION):
            raise ValueError(f"--models {m}: takes {width} observation columns, the environment has "
                             f"{len(OBSERVATION)} ({', '.join(o[0] for o in OBSERVATION)}): trained on another "
                             "version of Derotator-v0; retrain it (derot rl train)")
        if int(env.get("scenario_seed", -1)) == held_out_seed:
            raise ValueError(f"{m}: trained on scenario seed {held_out_seed}, the held-out seed; not a held-out test")
        name = Path(m).stem
        while name in names:
            name += "'"
        names.add(name)
        comps.append(Compensator(name, env.get("compensation", "none"), policy))
    return comps


def _summary(m, k=None) -> dict:
    k = np.ones(len(m.rms), bool) if k is None else k
    return {"rms_arcsec": quantiles(m.rms[k]), "ptv_arcsec": quantiles(m.ptv[k]),
            "pass_fraction": float(np.mean(m.passed[k])) if k.any() else None,
            "finite_fraction": float(np.mean(m.finite[k])) if k.any() else None,
            "saturated_fraction": float(np.mean(m.saturated[k])) if k.any() else None}


def _pairs(metrics: dict, k=None) -> list[dict]:
    """Every compensator against the classical controller and against the LuGre compensator with nominal
    parameters, on the cryostat rms (and its PtV: `ptv`)."""
    out = []
    names = list(metrics)
    for base in ("classical", "lugre"):
        for name in names:
            if name == base or (base == "lugre" and name == "classical"):
                continue
            a, b = metrics[name], metrics[base]
            sel = slice(None) if k is None else k
            q = paired_comparison(name, a.rms[sel], base, b.rms[sel])
            q["ptv"] = paired_comparison(name, a.ptv[sel], base, b.ptv[sel])
            out.append(q)
    return out


def run_comparison(models, n: int, pre_roll: float = 10.0, exposure: float = 120.0, seed: int = HELD_OUT_SEED,
                   lanes: int = 1024, progress: bool = True, campaign=None) -> dict:
    """Evaluate classical, lugre (nominal), lugre_exact (the oracle) and each model on the same held-out
    scenarios, n per regime; the JSON result."""
    from ..progress import progress_bar

    comps = load_compensators(models, seed)
    sets, ids = held_out_ids(n, seed, campaign, pre_roll, exposure)
    metrics = {}
    for comp in comps:
        with progress_bar(len(ids), comp.name, "scen", disable=not progress,
                          bar_format="{l_bar}{bar}| {n:.0f}/{total} scenarios [{elapsed}<{remaining}]{postfix}") as bar:
            metrics[comp.name] = evaluate_compensator(comp, sets, ids, pre_roll, exposure, lanes=lanes,
                                                      progress=bar.advance)
    ss = sets["none"]
    regime = ss.regime(ids)
    described = {name: text for name, _, text in REGIMES}
    result = {
        "scenarios": int(len(ids)),
        "held_out_seed": int(seed),
        "pre_roll_s": pre_roll,
        "exposure_s": exposure,
        "judged_on": "cryostat: preset track minus the cryostat's angle against the ground, support twist included; "
                     "rms about the exposure mean and PtV over the exposure",
        "requirement": {"rms_arcsec": REQUIREMENT_RMS_ARCSEC, "ptv_arcsec": REQUIREMENT_PTV_ARCSEC},
        "oracle": {ORACLE: "LuGre compensation with each scenario's own LuGre levels (an oracle bound, not a "
                           "compensator a derotator could have)"},
        "compensators": {
            name: {**_summary(m), "encoder_rms_arcsec": quantiles(m.encoder_rms),
                   "action_rms": float(np.mean(m.action_rms)),
                   "model": str(next((c.policy.meta.get("command", "") for c in comps if c.name == name and c.policy),
                                     ""))}
            for name, m in metrics.items()},
        "pairs": _pairs(metrics),
        "regimes": {
            r: {"n": int(np.sum(regime == r)), "description": described.get(r, r),
                "compensators": {name: _summary(m, regime == r) for name, m in metrics.items()},
                "pairs": _pairs(metrics, regime == r)}
            for r in regime_names(ss.spec)},
    }
    result["verdict"] = verdict(result, [c.name for c in comps if c.policy is not None])
    result["_metrics"] = metrics
    result["_ids"] = ids
    result["_regime"] = regime
    return result


def verdict(result: dict, learned: list[str], alpha: float = ALPHA) -> dict:
    """Per learned compensator, against the target: on each hard regime (every regime but EASY) it *wins* when
    its cryostat rms is lower than both baselines' (paired Wilcoxon p < alpha and median difference < 0); on
    EASY it *loses* when it is worse than either (p < alpha, median difference > 0). It meets the target when
    it wins every hard regime and does not lose on EASY."""
    regimes = result["regimes"]
    hard = [r for r in regimes if r != EASY]
    out = {}
    for name in learned:
        def against(r, sign, name=name):
            pairs = {q["b"]: q for q in regimes[r]["pairs"] if q["a"] == name}
            return [b for b in BASELINES if b in pairs and pairs[b]["wilcoxon_p"] is not None
                    and pairs[b]["wilcoxon_p"] < alpha and sign * pairs[b]["median_diff_arcsec"] > 0]

        wins = [r for r in hard if len(against(r, -1)) == len(BASELINES)]
        loses = against(EASY, +1) if EASY in regimes else []
        out[name] = {"hard_regimes_won": wins, "hard_regimes_lost": [r for r in hard if against(r, +1)],
                     "easy_sky_lost_to": loses,
                     "meets_target": bool(hard) and len(wins) == len(hard) and EASY in regimes and not loses}
    return out


def write_outputs(result: dict, out: str | Path) -> list[Path]:
    """results.json, scenarios.csv (per scenario: its regime, then per compensator the cryostat rms about the
    exposure mean and PtV, passed, the encoder error's rms), cdf.png, paired_differences.png in directory `out`."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    metrics, ids = result["_metrics"], result["_ids"]
    files = [out / "results.json", out / "scenarios.csv", out / "cdf.png", out / "paired_differences.png"]
    files[0].write_text(json.dumps(public(result), indent=2) + "\n")
    cols = ["scenario", "regime"] + [f"{n}_{q}" for n in metrics
                                      for q in ("rms_arcsec", "ptv_arcsec", "passed", "encoder_rms_arcsec")]
    rows = [cols]
    for i, s in enumerate(ids):
        row = [str(int(s)), str(result["_regime"][i])]
        for m in metrics.values():  # arcsec, 9 digits: comparable
            row += [f"{m.rms[i]:.9g}", f"{m.ptv[i]:.9g}", str(int(m.passed[i])), f"{m.encoder_rms[i]:.9g}"]
        rows.append(row)
    files[1].write_text("\n".join(",".join(r) for r in rows) + "\n")
    _plot_cdf(metrics, files[2])
    _plot_pairs(metrics, files[3])
    return files


def public(result: dict) -> dict:
    return {k: v for k, v in result.items() if not k.startswith("_")}


def _plot_cdf(metrics, path):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(10, 4))
    FigureCanvasAgg(fig)
    for j, (attr, limit, label) in enumerate((("rms", REQUIREMENT_RMS_ARCSEC, "rms"),
                                              ("ptv", REQUIREMENT_PTV_ARCSEC, "PtV"))):
        ax = fig.add_subplot(1, 2, j + 1)
        for name, m in metrics.items():
            x = np.sort(getattr(m, attr)[np.isfinite(getattr(m, attr))])
            ax.step(x, np.arange(1, len(x) + 1) / len(x), where="post",
                    label=f"{name} ({100 * np.mean(getattr(m, attr) <= limit):.1f} % <= {limit:g})")
        ax.axvline(limit, color="k", ls="--", lw=0.8)
        ax.set_xscale("log")
        ax.set_xlabel(f"cryostat-error {label} over the exposure (arcsec)")
        ax.set_ylabel("fraction of held-out scenarios")
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=100)


def _plot_pairs(metrics, path):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    names = list(metrics)
    base = names[0]
    others = names[1:]
    fig = Figure(figsize=(5 * max(1, len(others)), 4))
    FigureCanvasAgg(fig)
    for j, name in enumerate(others):
        ax = fig.add_subplot(1, max(1, len(others)), j + 1)
        a, b = metrics[name].rms, metrics[base].rms
        ax.scatter(b, a - b, s=4, alpha=0.5)
        ax.axhline(0, color="k", lw=0.8)
        med = np.nanmedian(a - b)
        ax.axhline(med, color="r", lw=0.8, label=f"median {med:+.3g} arcsec")
        ax.set_xscale("log")
        ax.set_xlabel(f"{base} rms (arcsec)")
        ax.set_ylabel(f"{name} rms - {base} rms (arcsec)")
        ax.set_yscale("symlog", linthresh=1e-4)
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
