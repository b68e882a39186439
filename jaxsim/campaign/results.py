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
    CHUNKS,
    ENGINE,
    FORMAT,
    FORMAT_VERSION,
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


def _differences(a: dict, b: dict, prefix="") -> list[str]:
    out = []
    for k in sorted(set(a) | set(b)):
        va, vb = a.get(k), b.get(k)
        if isinstance(va, dict) and isinstance(vb, dict):
            out += _differences(va, vb, f"{prefix}{k}.")
        elif va != vb:
            out.append(f"{prefix}{k}: {va!r} there, {vb!r} now")
    return out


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
        old = manifest.get("spec", {})
        diff = _differences({k: v for k, v in old.items() if k not in ("chunk_size", "source")}, spec.hash_dict())
        detail = "; ".join(diff[:6]) if diff else "the configuration's values differ"
        raise CampaignError(f"{out}: the campaign there has another spec ({detail}); refusing to resume it with "
                            "this one (start a new --out, or resume without a campaign file)")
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


def assemble(out, plan: Plan):
    """results.nc from the chunk files (all of them must be there); returns the Dataset."""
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


def worst_scenarios(ds, k: int = 10) -> list[dict]:
    """The k simulated scenarios with the largest rms (non-finite ones first), with their parameters."""
    sim = ds["simulated"].values
    rms = ds["rms"].values
    key = np.where(np.isfinite(rms), rms, np.inf)
    order = [i for i in np.argsort(-key, kind="stable") if sim[i]][:k]
    names = [n for n in ds.coords if n in VARIABLES or not isinstance(path_variable(n), str)]
    rows = []
    for i in order:
        rows.append({
            "scenario": int(ds["scenario"].values[i]),
            "rms_arcsec": float(rms[i]), "ptv_arcsec": float(ds["ptv"].values[i]),
            "max_abs_arcsec": float(ds["max_abs"].values[i]),
            "instrument_rms_arcsec": float(ds["instrument_rms"].values[i]),
            "track_ptv_arcsec": float(ds["track_ptv"].values[i]),
            "peak_torque_nm": float(ds["peak_torque"].values[i]),
            "min_zenith_distance_deg": float(ds["min_zenith_distance"].values[i]),
            "passed": bool(ds["passed"].values[i]),
            "flags": flag_names(int(ds["flags"].values[i])),
            "flag_reason": str(ds["flag_reason"].values[i]),
            "parameters": {name: float(ds[name].values[i]) for name in names},
        })
    return rows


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
    return {
        "n_scenarios": n,
        "n_flagged": n_flagged,
        "n_pass": n_pass,
        "pass_fraction": n_pass / n if n else None,
        "rms_arcsec": _quantiles(ds["rms"].values[sim]),
        "ptv_arcsec": _quantiles(ds["ptv"].values[sim]),
        "worst": worst_scenarios(ds),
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
        "instrument_rms_arcsec": _quantiles(ds["instrument_rms"].values[sim]),
        "instrument_std_arcsec": _quantiles(ds["instrument_std"].values[sim]),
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

    rate = summary["scenario_steps_per_s"]
    lines = [
        f"{summary['campaign']}: {summary['n_scenarios']} scenarios on {summary['config']} (seed {summary['seed']}), "
        f"{summary['n_simulated']} simulated, {summary['n_flagged']} flagged "
        f"({', '.join(f'{k} {v}' for k, v in summary['flag_counts'].items() if v) or 'none'})",
        f"pass (rms <= {REQUIREMENT_RMS_ARCSEC:g}, PtV <= {REQUIREMENT_PTV_ARCSEC:g} arcsec, unflagged): "
        f"{summary['n_pass']} = {100 * (summary['pass_fraction'] or 0):.1f} %",
        f"encoder rms [arcsec]: {q(summary['rms_arcsec'])}",
        f"encoder PtV [arcsec]: {q(summary['ptv_arcsec'])}",
        f"instrument rms [arcsec]: {q(summary['instrument_rms_arcsec'])}",
        f"wall {summary['wall_s']:.1f} s; {rate:.3g} scenario-steps/s" if rate else f"wall {summary['wall_s']:.1f} s",
    ]
    return "\n".join(lines)


def binned_table(ds, by: str, edges, metric: str = "rms") -> list[dict]:
    """Per bin of variable (or metric) `by`: count, median / p90 / max of `metric`, pass fraction
    (simulated scenarios only)."""
    x = ds[by].values
    y = ds[metric].values
    sim = ds["simulated"].values
    passed = ds["passed"].values
    rows = []
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        sel = sim & (x >= lo) & (x < hi)
        vals = y[sel]
        vals = vals[np.isfinite(vals)]
        rows.append({"lo": float(lo), "hi": float(hi), "n": int(sel.sum()),
                     "p50": float(np.median(vals)) if vals.size else None,
                     "p90": float(np.percentile(vals, 90)) if vals.size else None,
                     "max": float(vals.max()) if vals.size else None,
                     "pass_fraction": float(passed[sel].mean()) if sel.any() else None})
    return rows


def format_table(rows: list[dict], by: str, unit: str, metric: str = "rms") -> str:
    def f(v, fmt=".3g"):
        return "-" if v is None else format(v, fmt)

    lines = [f"{by + ' [' + unit + ']':>28s} {'n':>6s} {metric + ' p50':>10s} {'p90':>8s} {'max':>8s} {'pass':>7s}"]
    for r in rows:
        pf = "-" if r["pass_fraction"] is None else f"{100 * r['pass_fraction']:.0f} %"
        lines.append(f"{f(r['lo'], '.4g'):>13s} .. {f(r['hi'], '.4g'):<11s} {r['n']:6d} {f(r['p50']):>10s} "
                     f"{f(r['p90']):>8s} {f(r['max']):>8s} {pf:>7s}")
    return "\n".join(lines)
