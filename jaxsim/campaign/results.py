"""A campaign's directory: chunk files, resume, results.nc and summary.json.

    DIR/campaign.json          the spec, its hash, the chunk layout (written first)
    DIR/chunks/chunk_00042.nc  one finished chunk (scenarios 42*chunk_size ...), NetCDF
    DIR/results.nc             every scenario: variables as coordinates, metrics as variables
    DIR/summary.json           the summary (keys: docs/campaigns.md)

(The names: jaxsim.campaign.layout.) Every file is written to a temporary name in the same
directory, flushed to disk and renamed (jaxsim.files.atomic_write), so a reader sees a
whole file or none, after a crash too. A
resumed campaign (`resume=True`) keeps the chunk files that open and belong to its
spec (hash), drops partial or damaged ones, and computes the rest; results.nc is
assembled from the chunks alone, so it is the same whether or not the campaign was
interrupted.
"""

from __future__ import annotations

import dataclasses
import json
import subprocess
from pathlib import Path

import numpy as np

from ..files import atomic_write, write_json
from ..metrics import REQUIREMENT_PTV_ARCSEC, REQUIREMENT_RMS_ARCSEC
from .layout import (
    BODIES,
    BUDGET_TERMS,
    CHUNKS,
    ENGINE,
    FORMAT,
    FORMAT_VERSION,
    JUDGED_ON,
    MANIFEST,
    METRICS,
    RESULTS,
    STATES,
    SUMMARY,
    chunk_ids,
    chunk_path,
    n_chunks,
)
from .scenarios import FLAG_BITS, Plan
from .spec import VARIABLES, CampaignError, CampaignSpec, path_variable, variable


def version_info() -> dict:
    """{"package": derot version, "git": revision (+"-dirty" with uncommitted changes) or "unknown"}."""
    from .. import __version__

    here = Path(__file__).resolve().parent
    try:
        rev = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=here,
                             timeout=5).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], capture_output=True,
                               text=True, cwd=here, timeout=5).stdout.strip()
        rev = (rev + ("-dirty" if dirty else "")) if rev else "unknown"
    except (OSError, subprocess.SubprocessError):
        rev = "unknown"
    return {"package": __version__, "git": rev}


# --------------------------------------------------------------------------------- the directory

def _manifest(plan: Plan, spec: CampaignSpec) -> dict:
    return {"format": FORMAT, "format_version": FORMAT_VERSION, "spec_hash": plan.hash, "spec": spec.to_dict(),
            "chunk_size": spec.chunk_size, "n_chunks": n_chunks(spec), "n_scenarios": spec.n,
            "config": plan.config.name, "version": version_info()}


def read_manifest(out) -> dict:
    path = Path(out) / MANIFEST
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise CampaignError(f"{out}: no campaign to resume ({MANIFEST} missing)") from None
    except (OSError, ValueError) as exc:
        raise CampaignError(f"{path}: cannot be read: {exc}") from None
    if data.get("format") != FORMAT:
        raise CampaignError(f"{path}: not a derot campaign manifest")
    return data


def recorded_lanes(out) -> int:
    """The lanes the campaign in `out` ran with (its campaign.json; refused as read_manifest refuses)."""
    lanes = read_manifest(out).get("spec", {}).get("lanes")
    if not isinstance(lanes, int) or lanes < 1:
        raise CampaignError(f"{Path(out) / MANIFEST}: no lanes recorded; resume it with its own campaign file")
    return lanes


def _differences(a: dict, b: dict, prefix="") -> list[str]:
    out = []
    for k in sorted(set(a) | set(b)):
        va, vb = a.get(k), b.get(k)
        if isinstance(va, dict) and isinstance(vb, dict):
            out += _differences(va, vb, f"{prefix}{k}.")
        elif va != vb:
            out.append(f"{prefix}{k}: {va!r} there, {vb!r} now")
    return out


def _spec_differences(manifest: dict, spec: CampaignSpec) -> list[str]:
    """How `spec` differs from the spec recorded in `manifest` (chunk layout and source aside)."""
    ignore = {"chunk_size", "source"} | ({"lanes"} if spec.lanes == 0 else set())  # 0: the recorded lanes
    old = {k: v for k, v in manifest.get("spec", {}).items() if k not in ignore}
    return _differences(old, {k: v for k, v in spec.hash_dict().items() if k not in ignore})


def _other_spec(out, detail: str) -> CampaignError:
    return CampaignError(f"{out}: the campaign there has another spec ({detail}); refusing to resume it with "
                         "this one (start a new --out, or resume without a campaign file)")


def check_resumable(out, spec: CampaignSpec) -> None:
    """Before the plan is made (seconds of work): refuse to resume `out` with a spec that differs from
    the one recorded there. The configuration's values are compared later, against the plan's hash."""
    diff = _spec_differences(read_manifest(out), spec)
    if diff:
        raise _other_spec(out, "; ".join(diff[:6]))


def prepare_output(out, plan: Plan, spec: CampaignSpec, resume: bool, log) -> tuple[CampaignSpec, set[int]]:
    """Create (or check, when resuming) the directory; returns (spec with the chunk layout, finished chunks)."""
    out = Path(out)
    manifest_path = out / MANIFEST
    if not resume:
        if manifest_path.exists() or any((out / CHUNKS).glob("chunk_*.nc")):
            raise CampaignError(f"{out} already holds a campaign; resume it with --resume, or choose another --out")
        out.mkdir(parents=True, exist_ok=True)
        write_json(manifest_path, _manifest(plan, spec))
        return spec, set()
    manifest = read_manifest(out)
    if manifest.get("spec_hash") != plan.hash:
        diff = _spec_differences(manifest, spec)
        raise _other_spec(out, "; ".join(diff[:6]) if diff else "the configuration's values differ")
    size = int(manifest["chunk_size"])
    if spec.chunk_size and spec.chunk_size != size and plan.spec.chunk_size:
        log(f"resume: keeping the directory's chunk size {size} (asked: {spec.chunk_size})")
    spec = dataclasses.replace(spec, chunk_size=size)
    for stale in (out / CHUNKS).glob(".chunk_*.part"):
        stale.unlink(missing_ok=True)  # a write interrupted before its rename
    done = set()
    for index in range(n_chunks(spec)):
        path = chunk_path(out, index)
        if not path.exists():
            continue
        if read_chunk(path, plan, spec, index) is not None:
            done.add(index)
        else:
            log(f"resume: {path.name} is damaged or belongs elsewhere; computing it again")
            path.unlink()
    return spec, done


# ------------------------------------------------------------------------------------- datasets

def chunk_dataset(plan: Plan, arrays: dict, attrs: dict):
    """The xarray Dataset of one chunk's scenarios (the same layout as results.nc)."""
    import xarray as xr

    ids = np.asarray(arrays["scenario"], np.int64)
    coords = {"scenario": ("scenario", ids, {"meaning": "scenario number (row of the design)"})}
    for name in plan.spec.variables():
        var = variable(name)
        coords[name] = ("scenario", plan.design[name][ids], {"units": var.unit, "meaning": var.meaning})
    data = {}
    for name, (unit, meaning) in METRICS.items():
        data[name] = ("scenario", np.asarray(arrays[name], np.float64), {"units": unit, "meaning": meaning})
    for name, meaning in STATES.items():
        data[name] = ("scenario", np.asarray(arrays[name], bool), {"meaning": meaning})
    data["stratum"] = ("scenario", np.asarray(arrays["stratum"], np.int32),
                       {"meaning": "index of the scenario's stratum (summary.json strata; 0 without strata)"})
    data["weight"] = ("scenario", np.asarray(arrays["weight"], np.float64),
                      {"units": "1", "meaning": "sampling weight: the stratum's share of the base distribution / "
                                                "its scenarios (sum 1 over the design)"})
    bits = " ".join(f"{k}={v}" for k, v in FLAG_BITS.items())
    data["flags"] = ("scenario", np.asarray(arrays["flags"], np.int32), {"meaning": f"bit mask: {bits}"})
    data["flag_reason"] = ("scenario", np.asarray(arrays["flag_reason"], dtype=str).astype(object),
                           {"meaning": "why the scenario is flagged ('' if not)"})
    return xr.Dataset(data, coords=coords, attrs=attrs)


def _write_dataset(path: Path, ds) -> None:
    atomic_write(path, lambda tmp: ds.to_netcdf(tmp, engine=ENGINE))


def write_chunk(out, plan: Plan, index: int, arrays: dict, wall_s: float) -> Path:
    """Write chunk `index` atomically; its attributes tie it to the spec (hash) and the layout."""
    attrs = {"spec_hash": plan.hash, "chunk_index": index, "chunk_size": plan.spec.chunk_size,
             "n_scenarios": len(arrays["scenario"]), "wall_s": float(wall_s)}
    path = chunk_path(out, index)
    _write_dataset(path, chunk_dataset(plan, arrays, attrs))
    return path


def read_chunk(path: Path, plan: Plan, spec: CampaignSpec, index: int):
    """The chunk's Dataset if it opens and belongs to this spec and layout, else None."""
    import xarray as xr

    try:
        with xr.open_dataset(path, engine=ENGINE) as ds:
            ds = ds.load()
    except Exception:  # noqa: BLE001 - any unreadable file is recomputed
        return None
    a = ds.attrs
    ids = chunk_ids(spec, index)
    if (a.get("spec_hash") != plan.hash or int(a.get("chunk_index", -1)) != index
            or int(a.get("chunk_size", -1)) != spec.chunk_size or ds.sizes.get("scenario") != len(ids)
            or not np.array_equal(ds["scenario"].values, ids)):
        return None
    return ds


def results_attrs(plan: Plan) -> dict:
    spec = plan.spec
    v = version_info()
    return {"title": f"derot campaign {spec.name}", "description": spec.description, "config": plan.config.name,
            "seed": spec.seed, "n_scenarios": spec.n, "exposure_s": spec.exposure, "pre_roll_s": spec.pre_roll,
            "requirement_rms_arcsec": REQUIREMENT_RMS_ARCSEC, "requirement_ptv_arcsec": REQUIREMENT_PTV_ARCSEC,
            "spec_hash": plan.hash, "spec": json.dumps(spec.hash_dict(), sort_keys=True),
            "derot_version": v["package"], "git_revision": v["git"]}


def assemble(out, plan: Plan, extra=None):
    """results.nc from the chunk files (all of them must be there) and `extra` (a function of that Dataset
    giving variables to add: the margins); returns the Dataset."""
    import xarray as xr

    parts = []
    chunk_wall = 0.0
    for index in range(n_chunks(plan.spec)):
        ds = read_chunk(chunk_path(out, index), plan, plan.spec, index)
        if ds is None:
            raise CampaignError(f"{chunk_path(out, index)}: missing or damaged; run again with --resume")
        chunk_wall += float(ds.attrs["wall_s"])
        parts.append(ds)
    ds = xr.concat(parts, dim="scenario", combine_attrs="drop_conflicts")
    for var in ds.variables.values():
        var.encoding = {}  # the first chunk's encoding (e.g. its longest flag_reason as a string width) must not win
    ds.attrs = results_attrs(plan)
    if extra is not None:
        ds = ds.merge(extra(ds), combine_attrs="override")
    _write_dataset(Path(out) / RESULTS, ds)
    ds.attrs["_chunk_wall_s"] = chunk_wall  # not written: the time depends on the run
    return ds


# -------------------------------------------------------------------------------------- summary

def _quantiles(x: np.ndarray) -> dict:
    x = x[np.isfinite(x)]
    if not x.size:
        return {"p50": None, "p90": None, "p99": None, "max": None}
    p = np.percentile(x, [50, 90, 99])
    return {"p50": float(p[0]), "p90": float(p[1]), "p99": float(p[2]), "max": float(x.max())}


def flag_names(flags: int) -> list[str]:
    return [name for name, bit in FLAG_BITS.items() if flags & bit]


def worst_rows(ds, k: int, among=None) -> list[int]:
    """Row indices of the k simulated scenarios furthest from the requirement (largest requirement_ratio,
    non-finite ones first); `among`: a boolean mask of the candidates (default: all)."""
    sim = np.asarray(ds["simulated"].values, bool)
    if among is not None:
        sim = sim & among
    ratio = ds["requirement_ratio"].values
    key = np.where(np.isfinite(ratio), ratio, np.inf)
    return [int(i) for i in np.argsort(-key, kind="stable") if sim[i]][:k]


def worst_scenarios(ds, k: int = 10, among=None) -> list[dict]:
    """The rows of `worst_rows` with their metrics and parameters."""
    ratio = ds["requirement_ratio"].values
    order = worst_rows(ds, k, among)
    names = [n for n in ds.coords if n in VARIABLES or not isinstance(path_variable(n), str)]
    rows = []
    for i in order:
        rows.append({
            "scenario": int(ds["scenario"].values[i]),
            "requirement_ratio": float(ratio[i]),
            **{f"{m}_arcsec": float(ds[m].values[i]) for m in (
                f"{JUDGED_ON}_rms", f"{JUDGED_ON}_ptv", f"{JUDGED_ON}_mean", "encoder_rms", "track_ptv")},
            "peak_torque_nm": float(ds["peak_torque"].values[i]),
            "min_zenith_distance_deg": float(ds["min_zenith_distance"].values[i]),
            "passed": bool(ds["passed"].values[i]),
            "flags": flag_names(int(ds["flags"].values[i])),
            "flag_reason": str(ds["flag_reason"].values[i]),
            "parameters": {name: float(ds[name].values[i]) for name in names},
        })
    return rows


Z95 = 1.959963984540054  # two-sided 95 % normal quantile


def wilson(k: int, n: int) -> list[float] | None:
    """95 % Wilson score interval of a binomial proportion k / n (None without trials)."""
    if n <= 0:
        return None
    p, z2 = k / n, Z95 * Z95
    centre = (p + z2 / (2 * n)) / (1 + z2 / n)
    half = Z95 * np.sqrt(p * (1 - p) / n + z2 / (4 * n * n)) / (1 + z2 / n)
    return [float(max(0.0, centre - half)), float(min(1.0, centre + half))]


def strata_summary(plan: Plan, ds) -> tuple[list[dict], float | None, list[float] | None]:
    """(one entry per stratum, the pass probability over the base distribution, its 95 % interval).

    Stratified estimate p = sum_s w_s p_s over the strata's weights w_s (their shares of the observable
    pool; jaxsim.campaign.sampling). Its variance: sum_s w_s^2 p~_s (1 - p~_s) / n_s, with p~_s = (k_s + 1) /
    (n_s + 2) so that a stratum that passed or failed throughout still counts, plus the weights' own
    (a multinomial of the pool): (sum_s w_s p_s^2 - p^2) / N_obs (the pool's observable candidates). Normal
    interval, clipped to [0, 1]. The pass probability is over the observable sky (the limits' tracks are not
    observed).
    Scenarios not simulated (flagged by a limit) count as not passing. Without strata: one, 'all'."""
    spec = plan.spec
    names = [st.name for st in spec.strata] if spec.strata else ["all"]
    stratum = ds["stratum"].values
    passed = ds["passed"].values
    sim = ds["simulated"].values
    if plan.strata is not None:
        weights, pool = plan.strata.weights, plan.strata.n_observable
    else:
        weights, pool = np.array([1.0]), None
    rows, p_sky, var = [], 0.0, 0.0
    for i, name in enumerate(names):
        sel = stratum == i
        n, k = int(sel.sum()), int(passed[sel].sum())
        p = k / n if n else float("nan")
        pt = (k + 1) / (n + 2)
        p_sky += weights[i] * (p if n else 0.0)
        var += weights[i] ** 2 * pt * (1 - pt) / max(n, 1)
        worst = worst_scenarios(ds, 1, among=sel)
        rows.append({"name": name, "n": n, "n_simulated": int((sel & sim).sum()), "weight": float(weights[i]),
                     "pool_count": int(plan.strata.pool_counts[i]) if plan.strata is not None else None,
                     "pass_fraction": p if n else None, "ci95": wilson(k, n),
                     f"{JUDGED_ON}_rms_arcsec": _quantiles(ds[f"{JUDGED_ON}_rms"].values[sel & sim]),
                     f"{JUDGED_ON}_ptv_arcsec": _quantiles(ds[f"{JUDGED_ON}_ptv"].values[sel & sim]),
                     "worst": worst[0] if worst else None})
    if pool:
        var += max(sum(w * r["pass_fraction"] ** 2 for w, r in zip(weights, rows, strict=True)
                       if r["pass_fraction"] is not None) - p_sky**2, 0.0) / pool
    half = Z95 * float(np.sqrt(var))
    return rows, float(p_sky), [max(0.0, p_sky - half), min(1.0, p_sky + half)]


def margins_summary(ds) -> dict | None:
    if "failing_friction_factor" not in ds:
        return None
    out = {}
    for name, qs in (("failing_friction_factor", (10, 50, 90)), ("required_support_stiffness", (50, 90, 99))):
        v = ds[name].values
        done = ~np.isnan(v)
        finite = v[done & np.isfinite(v)]
        entry = {"n": int(done.sum()), "n_inf": int((done & np.isinf(v)).sum())}
        # nearest rank: the values hold inf (no interpolation across it)
        entry.update({f"p{q}": (float(np.percentile(v[done], q, method="nearest")) if done.any() else None)
                      for q in qs})
        entry["min" if name == "failing_friction_factor" else "max"] = (
            (float(finite.min()) if name == "failing_friction_factor" else float(finite.max())) if finite.size else None)
        out[name] = entry
    return out


def summarise(plan: Plan, ds, wall_s: float, computed: int, resumed: int) -> dict:
    spec = plan.spec
    flags = ds["flags"].values
    sim = ds["simulated"].values
    n = int(ds.sizes["scenario"])
    n_pass = int(ds["passed"].values.sum())
    n_flagged = int((flags != 0).sum())
    n_sim = int(sim.sum())
    steps = n_sim * (plan.n_pre + plan.n_exp)
    compute_s = float(ds.attrs.get("_chunk_wall_s", float("nan")))
    try:
        import jax

        devices = [str(d) for d in jax.devices()]
    except Exception:  # noqa: BLE001
        devices = []
    strata, p_sky, p_ci = strata_summary(plan, ds)
    return {
        "n_scenarios": n,
        "n_flagged": n_flagged,
        "n_pass": n_pass,
        "pass_fraction": n_pass / n if n else None,
        "judged_on": f"{JUDGED_ON}: {BODIES[JUDGED_ON]}; rms about the exposure mean and peak-to-valley of the "
                     "preset track minus its angle (seed 3.1), the mean not judged",
        **{f"{body}_{stat}_arcsec": _quantiles(ds[f"{body}_{stat}"].values[sim])
           for body in BODIES for stat in ("rms", "ptv", "mean")},
        "requirement_ratio": _quantiles(ds["requirement_ratio"].values[sim]),
        "budget": {term: _quantiles(ds[f"budget_{term}_rms"].values[sim]) for term in BUDGET_TERMS},
        "budget_ptv": {term: _quantiles(ds[f"budget_{term}_ptv"].values[sim]) for term in BUDGET_TERMS},
        "worst": worst_scenarios(ds),
        "strata": strata,
        "pass_probability_sky": p_sky,
        "pass_probability_sky_ci95": p_ci,
        "margins": margins_summary(ds),
        "support_stiffness_nominal": (float(plan.params["support"]["stiffness"]) if "support" in plan.params
                                      else None),
        "wall_s": wall_s,
        "scenario_steps_per_s": steps / compute_s if compute_s > 0 else None,
        "config": plan.config.name,
        "seed": spec.seed,
        "version": version_info(),
        # beyond the keys
        "campaign": spec.name,
        "description": spec.description,
        "spec_hash": plan.hash,
        "n_simulated": n_sim,
        "pass_fraction_unflagged": n_pass / (n - n_flagged) if n > n_flagged else None,
        "flag_counts": {name: int(((flags & bit) != 0).sum()) for name, bit in FLAG_BITS.items()},
        "encoder_rms_arcsec": _quantiles(ds["encoder_rms"].values[sim]),
        "encoder_ptv_arcsec": _quantiles(ds["encoder_ptv"].values[sim]),
        "settle_time_s": _quantiles(ds["settle_time"].values[sim]),
        "track_ptv_arcsec": _quantiles(ds["track_ptv"].values),
        "peak_torque_nm": _quantiles(ds["peak_torque"].values[sim]),
        "peak_velocity_deg_per_s": _quantiles(ds["peak_velocity"].values[sim]),
        "requirement": {"rms_arcsec": REQUIREMENT_RMS_ARCSEC, "ptv_arcsec": REQUIREMENT_PTV_ARCSEC},
        "exposure_s": spec.exposure,
        "pre_roll_s": spec.pre_roll,
        "scenario_steps": steps,
        "compute_s": compute_s,
        "chunks": {"n": n_chunks(spec), "size": spec.chunk_size, "lanes": spec.lanes, "computed": computed,
                   "resumed": resumed},
        "devices": devices,
        "units": {name: variable(name).unit for name in plan.spec.variables()},
    }


def write_summary(out, summary: dict) -> Path:
    return write_json(Path(out) / SUMMARY, summary)


def format_summary(summary: dict) -> str:
    """A few lines for the terminal."""
    def q(d):
        return "  ".join(f"{k} {v:.3g}" if v is not None else f"{k} -" for k, v in d.items())

    lines = [
        f"{summary['campaign']}: {summary['n_scenarios']} scenarios on {summary['config']} (seed {summary['seed']}), "
        f"{summary['n_simulated']} simulated, {summary['n_flagged']} flagged "
        f"({', '.join(f'{k} {v}' for k, v in summary['flag_counts'].items() if v) or 'none'})",
        f"judged on the {JUDGED_ON}: preset track minus its angle against the ground, support twist included "
        "(seed 3.1)",
        f"pass ({JUDGED_ON} rms about the exposure mean <= {REQUIREMENT_RMS_ARCSEC:g} arcsec, PtV <= "
        f"{REQUIREMENT_PTV_ARCSEC:g} arcsec, unflagged): {summary['n_pass']} of {summary['n_scenarios']} scenarios "
        f"= {100 * (summary['pass_fraction'] or 0):.1f} %",
        f"{JUDGED_ON} rms [arcsec]: {q(summary[f'{JUDGED_ON}_rms_arcsec'])}",
        f"{JUDGED_ON} PtV [arcsec]: {q(summary[f'{JUDGED_ON}_ptv_arcsec'])}",
        f"{JUDGED_ON} mean (static offset, not judged) [arcsec]: {q(summary[f'{JUDGED_ON}_mean_arcsec'])}",
        "error budget, rms about the exposure mean [arcsec]:",
        *(f"  {term:16s} {q(v)}" for term, v in summary["budget"].items()),
        f"encoder rms (the loop's own sensor, diagnostic) [arcsec]: {q(summary['encoder_rms_arcsec'])}",
        *format_strata(summary),
        *format_margins(summary.get("margins")),
        _format_time(summary),
    ]
    return "\n".join(lines)


def _format_time(summary: dict) -> str:
    """This run's wall time, and the chunks' simulation time and rate, said to be the chunks' own (a resumed
    campaign's chunks were simulated by an earlier run)."""
    rate, chunks = summary["scenario_steps_per_s"], summary["chunks"]
    line = f"wall {summary['wall_s']:.1f} s"
    if not chunks["computed"]:
        line += f" (nothing simulated now: all {chunks['resumed']} chunk(s) were finished)"
    elif chunks["resumed"]:
        line += f" ({chunks['computed']} chunk(s) simulated now, {chunks['resumed']} resumed)"
    if rate:
        line += (f"; the chunks' simulation {summary['compute_s']:.1f} s, {rate:.3g} scenario-steps/s "
                 f"({chunks['lanes']} lanes per compiled call)")
    return line


def format_strata(summary: dict) -> list[str]:
    strata = summary.get("strata") or []
    if len(strata) < 2:
        return []
    p, ci = summary["pass_probability_sky"], summary["pass_probability_sky_ci95"]
    lines = [f"pass probability over the observable sky of the base distribution (strata weighted): {100 * p:.2f} % "
             f"(95 % interval {100 * ci[0]:.2f} .. {100 * ci[1]:.2f} %)",
             f"{'stratum':>22s} {'n':>6s} {'weight [%]':>10s} {'pass [%]':>9s} {'95 % interval [%]':>18s} "
             f"{'rms p50 [arcsec]':>16s} {'rms max':>8s} {'worst':>6s}"]
    for r in strata:
        pf = "-" if r["pass_fraction"] is None else f"{100 * r['pass_fraction']:.1f}"
        ci = "-" if r["ci95"] is None else f"{100 * r['ci95'][0]:.1f} .. {100 * r['ci95'][1]:.1f}"
        rq = r[f"{JUDGED_ON}_rms_arcsec"]
        worst = r["worst"]["scenario"] if r["worst"] else "-"
        lines.append(f"{r['name']:>22s} {r['n']:6d} {100 * r['weight']:10.3g} {pf:>9s} {ci:>18s} "
                     f"{rq['p50'] if rq['p50'] is not None else float('nan'):16.3g} "
                     f"{rq['max'] if rq['max'] is not None else float('nan'):8.3g} {worst!s:>6s}")
    return lines


def format_margins(margins: dict | None) -> list[str]:
    if not margins or not margins["failing_friction_factor"]["n"]:
        return []
    f, k = margins["failing_friction_factor"], margins["required_support_stiffness"]

    def g(v, fmt=".3g"):
        return "-" if v is None else format(v, fmt)

    return [f"margins on {f['n']} scenarios: failing friction factor [1] p10 {g(f['p10'])} p50 {g(f['p50'])} "
            f"p90 {g(f['p90'])} (inf: passes at the top of the search, {f['n_inf']} scenarios)",
            f"  required support stiffness k_S [N m/rad] p50 {g(k['p50'])} p90 {g(k['p90'])} p99 {g(k['p99'])} "
            f"max finite {g(k['max'])} ({k['n_inf']} need more than the search's top)"]


def binned_table(ds, by: str, edges, metric: str = f"{JUDGED_ON}_rms") -> list[dict]:
    """Per bin of variable (or metric) `by`: count, median / p90 / max of `metric` over the design's simulated
    scenarios, and the pass fraction weighted by the scenarios' sampling weights (`weight`: a stratified design
    oversamples the hard regions; the weights give each bin's fraction over the base distribution)."""
    x = ds[by].values
    y = ds[metric].values
    sim = ds["simulated"].values
    passed = ds["passed"].values
    w = ds["weight"].values if "weight" in ds else np.ones(len(x))
    rows = []
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        sel = (x >= lo) & (x < hi)
        vals = y[sel & sim]
        vals = vals[np.isfinite(vals)]
        rows.append({"lo": float(lo), "hi": float(hi), "n": int((sel & sim).sum()),
                     "p50": float(np.median(vals)) if vals.size else None,
                     "p90": float(np.percentile(vals, 90)) if vals.size else None,
                     "max": float(vals.max()) if vals.size else None,
                     "pass_fraction": float(np.sum(w[sel] * passed[sel]) / np.sum(w[sel])) if sel.any() else None})
    return rows


def format_table(rows: list[dict], by: str, unit: str, metric: str = f"{JUDGED_ON}_rms") -> str:
    def f(v, fmt=".3g"):
        return "-" if v is None else format(v, fmt)

    lines = [f"{by + ' [' + unit + ']':>28s} {'n':>6s} {metric + ' p50 [arcsec]':>22s} {'p90':>8s} {'max':>8s} "
             f"{'pass (weighted)':>15s}"]
    for r in rows:
        pf = "-" if r["pass_fraction"] is None else f"{100 * r['pass_fraction']:.0f} %"
        lines.append(f"{f(r['lo'], '.4g'):>13s} .. {f(r['hi'], '.4g'):<11s} {r['n']:6d} {f(r['p50']):>22s} "
                     f"{f(r['p90']):>8s} {f(r['max']):>8s} {pf:>15s}")
    return "\n".join(lines)
