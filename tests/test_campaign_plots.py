"""The campaign's pictures and index.html from a synthetic results Dataset (no simulation: fast).

The Dataset has the variables of a campaign judged on the cryostat (jaxsim.campaign.layout), a few
failing, flagged and non-finite scenarios, three sky strata with their weights, and margins with
NaN (not computed) and inf (beyond the bracket) values; the summary has the keys results.summarise
writes plus the optional strata, sky pass probability and margins.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import xarray as xr

from jaxsim.campaign.layout import BODIES, BUDGET_TERMS, JUDGED_ON
from jaxsim.campaign.plots import (
    BUDGET,
    CDF,
    HEATMAP,
    INDEX,
    MARGINS,
    ZENITH,
    budget,
    cdf,
    heatmap,
    index_html,
    margins,
    zenith,
)
from jaxsim.campaign.results import worst_scenarios
from jaxsim.campaign.scenarios import FLAG_BITS

PNG = b"\x89PNG\r\n\x1a\n"
STRATA = ("south", "zenith band", "north")
NOMINAL_STIFFNESS = 3e8  # N m/rad


def _quantiles(x):
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    if not x.size:
        return {"p50": None, "p90": None, "p99": None, "max": None}
    p = np.percentile(x, [50, 90, 99])
    return {"p50": float(p[0]), "p90": float(p[1]), "p99": float(p[2]), "max": float(x.max())}


def synthetic(n: int = 300, seed: int = 0, extras: bool = True):
    """(ds, summary) of a made-up campaign; `extras`: with strata, weights and margins."""
    rng = np.random.default_rng(seed)
    dec = rng.uniform(-80.0, 20.0, n)
    ha = rng.uniform(-4.0, 4.0, n)
    dec[:4], ha[:4] = -24.6 + rng.uniform(-0.3, 0.3, 4), rng.uniform(-0.02, 0.02, 4)  # through the zenith
    z = np.hypot(dec + 24.6, 12.0 * ha) + 0.02  # smallest zenith distance [deg]
    flags = np.zeros(n, np.int64)
    flags[z < 0.6] |= FLAG_BITS["zenith_limit"]
    flags[rng.choice(n, 3, replace=False)] |= FLAG_BITS["motor_saturated"]
    simulated = (flags & FLAG_BITS["zenith_limit"]) == 0
    rms = 0.8 * (10.0 / z) ** 0.6 * rng.lognormal(0.0, 0.3, n)  # grows towards the zenith: a few fail
    rms[rng.choice(np.arange(4, n), 8, replace=False)] *= rng.uniform(3.0, 6.0, 8)  # high-friction draws: fail
    ptv = rms * rng.uniform(3.0, 4.5, n)
    nonfinite = np.flatnonzero(simulated)[:1]
    flags[nonfinite] |= FLAG_BITS["non_finite"]
    rms[nonfinite] = ptv[nonfinite] = np.nan
    rms[~simulated] = ptv[~simulated] = np.nan
    ratio = np.maximum(rms / 2.0, ptv / 6.0)
    passed = simulated & (flags == 0) & (rms <= 2.0) & (ptv <= 6.0)
    data = {
        f"{JUDGED_ON}_rms": rms, f"{JUDGED_ON}_ptv": ptv, f"{JUDGED_ON}_mean": 1.0 + 0.1 * rng.standard_normal(n),
        f"{JUDGED_ON}_max_abs": 1.0 + ptv / 2,
        "cold_structure_rms": rms * 1.01, "cold_structure_ptv": ptv * 1.01, "cold_structure_mean": np.ones(n),
        "cold_structure_max_abs": 1.0 + ptv / 2,
        "requirement_ratio": ratio,
        "encoder_rms": 0.05 * rng.lognormal(0.0, 0.2, n), "encoder_ptv": 0.3 * rng.lognormal(0.0, 0.2, n),
        "encoder_max_abs": np.full(n, 0.2), "encoder_mean": np.zeros(n),
        "settle_time": rng.uniform(1.0, 3.0, n), "min_zenith_distance": z,
        "peak_torque": rng.uniform(10.0, 50.0, n), "track_ptv": np.full(n, 0.01),
    }
    share = {"servo": 0.6, "support_twist": 0.75, "cold_deflection": 0.01, "graduation": 0.05, "sensor_noise": 0.002}
    for term in BUDGET_TERMS:
        data[f"budget_{term}_rms"] = rms * share[term] * rng.lognormal(0.0, 0.1, n)
        data[f"budget_{term}_ptv"] = ptv * share[term]
    variables = {name: ("scenario", v) for name, v in data.items()}
    variables.update(flags=("scenario", flags), simulated=("scenario", simulated), passed=("scenario", passed),
                     flag_reason=("scenario", np.array(["motor saturated" if f & 4 else "" for f in flags], object)))
    if not extras:  # a design without strata: one, 'all' (results.strata_summary), no margins searched
        variables["stratum"] = ("scenario", np.zeros(n, np.int32))
    if extras:
        stratum = np.digitize(dec, [-50.0, -5.0]).astype(np.int32)
        weights = np.array([0.3, 0.5, 0.2])
        counts = np.bincount(stratum, minlength=3)
        variables["stratum"] = ("scenario", stratum)
        variables["weight"] = ("scenario", weights[stratum] / counts[stratum])
        factor = np.full(n, np.nan)
        stiffness = np.full(n, np.nan)
        some = rng.choice(np.flatnonzero(simulated), 60, replace=False)
        factor[some] = np.exp(rng.uniform(np.log(0.2), np.log(7.0), some.size))
        factor[some[:8]] = np.inf  # passes at the top of the bracket
        factor[some[8:10]] = 0.0  # fails already at its bottom
        stiffness[some] = NOMINAL_STIFFNESS * rng.lognormal(0.0, 1.0, some.size)
        stiffness[some[-5:]] = np.inf
        variables["failing_friction_factor"] = ("scenario", factor)
        variables["required_support_stiffness"] = ("scenario", stiffness)
    ds = xr.Dataset(variables, coords={"scenario": np.arange(n), "dec": ("scenario", dec), "ha": ("scenario", ha)},
                    attrs={"spec": json.dumps({"zenith_limit": 0.6, "margin_factor_max": 8.0})})
    sim = simulated
    summary = {
        "campaign": "synthetic", "config": "test_stand", "seed": seed, "n_scenarios": n,
        "n_simulated": int(sim.sum()), "n_flagged": int((flags != 0).sum()), "n_pass": int(passed.sum()),
        "pass_fraction": float(passed.mean()),
        "flag_counts": {name: int(((flags & bit) != 0).sum()) for name, bit in FLAG_BITS.items()},
        "judged_on": f"{JUDGED_ON}: {BODIES[JUDGED_ON]}",
        **{f"{body}_{stat}_arcsec": _quantiles(ds[f"{body}_{stat}"].values[sim])
           for body in BODIES for stat in ("rms", "ptv", "mean")},
        "requirement_ratio": _quantiles(ratio[sim]),
        "budget": {t: _quantiles(ds[f"budget_{t}_rms"].values[sim]) for t in BUDGET_TERMS},
        "budget_ptv": {t: _quantiles(ds[f"budget_{t}_ptv"].values[sim]) for t in BUDGET_TERMS},
        "encoder_rms_arcsec": _quantiles(ds["encoder_rms"].values[sim]),
        "encoder_ptv_arcsec": _quantiles(ds["encoder_ptv"].values[sim]),
        "settle_time_s": _quantiles(ds["settle_time"].values[sim]),
        "worst": worst_scenarios(ds),
    }
    if not extras:
        summary["strata"] = [{"name": "all", "n": n, "n_simulated": int(sim.sum()), "weight": 1.0,
                              "pass_fraction": float(passed.mean()), "ci95": [0.9, 0.99], "worst": None}]
        summary["margins"] = {"failing_friction_factor": {"n": 0, "n_inf": 0}, "required_support_stiffness":
                              {"n": 0, "n_inf": 0}}
    if extras:
        summary["strata"] = []
        for i, name in enumerate(STRATA):
            sel = stratum == i
            worst = worst_scenarios(ds, 1, among=sel)[0]
            summary["strata"].append({
                "name": name, "n": int(sel.sum()), "n_simulated": int((sel & sim).sum()), "weight": float(weights[i]),
                "pass_fraction": float(passed[sel].mean()), "ci95": [0.8 * passed[sel].mean(), 1.0],
                f"{JUDGED_ON}_rms_arcsec": _quantiles(rms[sel]), f"{JUDGED_ON}_ptv_arcsec": _quantiles(ptv[sel]),
                "worst": {k: worst[k] for k in ("scenario", "requirement_ratio", "parameters")}})
        summary["pass_probability_sky"] = float(np.sum(ds["weight"].values * passed))
        summary["pass_probability_sky_ci95"] = [0.9, 0.97]
        summary["margins"] = {
            "failing_friction_factor": {"n": 60, "n_inf": 8, "p10": 0.4, "p50": 1.5, "p90": 5.0, "min": 0.2},
            "required_support_stiffness": {"n": 60, "n_inf": 5, "p50": 3e8, "p90": 1e9, "p99": 3e9, "max": 4e9}}
        summary["support_stiffness_nominal"] = NOMINAL_STIFFNESS
    return ds, summary


def write_all(ds, summary, out):
    title = "synthetic on test_stand"
    pictures = {HEATMAP: heatmap(ds, out / HEATMAP, title), CDF: cdf(ds, out / CDF, title),
                ZENITH: zenith(ds, out / ZENITH, title), BUDGET: budget(ds, summary, out / BUDGET, title),
                MARGINS: margins(ds, summary, out / MARGINS, title)}
    return pictures, index_html(summary, pictures, out / INDEX)


def test_pictures_and_index_of_a_cryostat_campaign(tmp_path):
    ds, summary = synthetic()
    assert (~ds["passed"].values & ds["simulated"].values).sum() > 3  # some fail: outlines, red points
    pictures, index = write_all(ds, summary, tmp_path)
    for name, path in pictures.items():
        assert path is not None and path.read_bytes()[:8] == PNG, name
    text = index.read_text(encoding="utf-8")
    assert all(f'src="{name}"' in text for name in pictures)
    assert "judged on" in text and "cryostat rms about the exposure mean [arcsec]" in text
    assert "encoder rms [arcsec]" in text and "requirement ratio" in text and "The worst scenarios" in text
    assert all(name in text for name in STRATA)
    assert "pass probability over the sky: " in text and "95 % interval" in text
    assert "Error budget" in text and all(term.replace("_", " ") in text for term in BUDGET_TERMS)
    assert "Margins" in text and "required support stiffness" in text and "N m/rad" in text


def test_pictures_without_strata_margins_or_budget(tmp_path):
    """A design without strata (one, 'all': the budget goes per declination band) nor margins; without the
    budget variables no budget picture; nothing simulated: no budget either; no margins variables or none
    searched: no margins picture."""
    ds, summary = synthetic(extras=False)
    pictures, index = write_all(ds, summary, tmp_path)
    assert pictures[BUDGET] is not None and pictures[MARGINS] is None
    text = index.read_text(encoding="utf-8")
    assert "<h2>Margins</h2>" not in text and "Error budget" in text  # none searched: no margins table
    no_budget = ds.drop_vars([f"budget_{t}_rms" for t in BUDGET_TERMS])
    assert budget(no_budget, summary, tmp_path / "b.png", "t") is None
    none = ds.assign(simulated=("scenario", np.zeros(ds.sizes["scenario"], bool)))
    assert budget(none, summary, tmp_path / "b.png", "t") is None
    uncomputed = synthetic()[0].assign(failing_friction_factor=("scenario", np.full(ds.sizes["scenario"], np.nan)),
                                       required_support_stiffness=("scenario", np.full(ds.sizes["scenario"], np.nan)))
    assert margins(uncomputed, summary, tmp_path / "m.png", "t") is None
    assert margins(ds.drop_vars("stratum"), {}, tmp_path / "m.png", "t") is None
    assert not (tmp_path / "b.png").exists() and not (tmp_path / "m.png").exists()


@pytest.mark.parametrize("fixed", ["dec", "ha"])
def test_heatmap_along_the_one_that_varies(tmp_path, fixed):
    ds, _ = synthetic(extras=False)
    ds = ds.assign_coords({fixed: ("scenario", np.full(ds.sizes["scenario"], -30.0 if fixed == "dec" else 1.0))})
    assert heatmap(ds, tmp_path / HEATMAP, "t").read_bytes()[:8] == PNG


if __name__ == "__main__":  # the pictures into a directory, to look at them
    import sys
    from pathlib import Path

    out = Path(sys.argv[1] if len(sys.argv) > 1 else "campaign-plots")
    out.mkdir(parents=True, exist_ok=True)
    print(write_all(*synthetic(), out)[1])
    no_extras = out / "no-extras"
    no_extras.mkdir(exist_ok=True)
    print(write_all(*synthetic(extras=False), no_extras)[1])
