"""A campaign's pictures: PNGs beside results.nc and an index.html that shows them (issue 4, item 5).

    from jaxsim.campaign.plots import write_pictures
    paths = write_pictures(dataset, summary, "out/sky-sweep")

- `heatmap.png`: the encoder rms over declination x hour angle, the worst case over the
  friction draws in each cell (the Sobol points are binned into a grid; a grid design keeps
  its own values as cells); flagged scenarios are marked, cells whose worst case exceeds
  2 arcsec are outlined. When only one of the two varies: the worst rms along it.
- `cdf.png`: the distribution (empirical CDF) of the encoder rms against the 2 arcsec line
  and of the peak-to-valley against the 6 arcsec line (simulated scenarios).
- `zenith.png`: rms against the smallest zenith distance of the track.
- `worst_traces.png`: the encoder error over time of the few worst scenarios, re-simulated
  with their trace recorded (`jaxsim.simulate.simulate(record=True)`, the same model, the
  same per-scenario parameters from `scenarios.scenario_inputs` and the same noise key),
  with the +-2 arcsec lines.
- `index.html`: the summary table, the pictures, the worst scenarios and the flag counts.

Matplotlib runs headless (Agg). Every file is written atomically (jaxsim.files.atomic_write).
"""

from __future__ import annotations

import html
import json
import math
from functools import partial
from pathlib import Path

import numpy as np

from ..files import atomic_write
from ..metrics import REQUIREMENT_PTV_ARCSEC, REQUIREMENT_RMS_ARCSEC
from .layout import MANIFEST, SUMMARY
from .scenarios import FLAG_BITS

HEATMAP, CDF, ZENITH, TRACES, INDEX = "heatmap.png", "cdf.png", "zenith.png", "worst_traces.png", "index.html"
DEFAULT_TRACES = 3  # worst scenarios re-simulated (3..5 is readable)
MAX_TRACES = 5
MAX_BINS = 24  # per axis of the heat map
MAX_GRID_VALUES = 40  # a variable with at most this many distinct values keeps them as cells
DPI = 110
FLAG_STYLE = {  # flag -> (marker, colour, label)
    "zenith_limit": ("x", "black", "zenith limit (not simulated)"),
    "altitude_limit": (".", "0.45", "altitude limit (not simulated)"),
    "motor_saturated": ("^", "tab:purple", "motor saturated"),
    "non_finite": ("*", "magenta", "non-finite"),
}


def _pyplot():
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path) -> Path:
    plt = _pyplot()
    atomic_write(path, lambda tmp: fig.savefig(tmp, format="png", dpi=DPI, bbox_inches="tight"))
    plt.close(fig)
    return path


def _flags(ds) -> np.ndarray:
    return np.asarray(ds["flags"].values, np.int64)


def _varies(x: np.ndarray) -> bool:
    x = x[np.isfinite(x)]
    return x.size > 1 and float(x.max()) > float(x.min())


# ------------------------------------------------------------------------------------------ cells

def cell_edges(values: np.ndarray, n_bins: int) -> tuple[np.ndarray, bool]:
    """Cell edges along one variable: its own values when it has few distinct ones (a grid axis,
    or listed values), else `n_bins` equal bins over its range. Returns (edges, discrete)."""
    v = np.unique(values[np.isfinite(values)])
    if v.size <= MAX_GRID_VALUES and (v.size <= n_bins or v.size < 0.5 * values.size):
        if v.size == 1:
            return np.array([v[0] - 0.5, v[0] + 0.5]), True
        mid = 0.5 * (v[1:] + v[:-1])
        return np.concatenate([[v[0] - (mid[0] - v[0])], mid, [v[-1] + (v[-1] - mid[-1])]]), True
    lo, hi = float(v[0]), float(v[-1])
    return np.linspace(lo, hi, n_bins + 1), False


def _cell_index(values: np.ndarray, edges: np.ndarray) -> np.ndarray:
    return np.clip(np.searchsorted(edges, values, side="right") - 1, 0, len(edges) - 2)


def worst_over_cells(x: np.ndarray, y: np.ndarray, z: np.ndarray, x_edges, y_edges):
    """Per cell (y rows, x columns): the largest z (NaN where the cell has none) and the count."""
    ix, iy = _cell_index(x, x_edges), _cell_index(y, y_edges)
    worst = np.full((len(y_edges) - 1, len(x_edges) - 1), -np.inf)
    count = np.zeros(worst.shape, np.int64)
    ok = np.isfinite(z)
    np.maximum.at(worst, (iy[ok], ix[ok]), z[ok])
    np.add.at(count, (iy[ok], ix[ok]), 1)
    worst[count == 0] = np.nan
    return worst, count


def _bins_per_axis(n_points: int) -> int:
    return int(np.clip(round(math.sqrt(max(n_points, 1) / 4)), 4, MAX_BINS))


# ---------------------------------------------------------------------------------------- pictures

def _rms_scale(values: np.ndarray):
    """(cmap name, norm): centred on the requirement (green below 2 arcsec, yellow at it, red above)
    when some cell reaches it, else a plain scale over the values (all pass: the detail is the news)."""
    from matplotlib.colors import Normalize, TwoSlopeNorm

    v = values[np.isfinite(values)]
    hi = float(v.max()) if v.size else 0.0
    if hi >= REQUIREMENT_RMS_ARCSEC:
        return "RdYlGn_r", TwoSlopeNorm(vcenter=REQUIREMENT_RMS_ARCSEC, vmin=0.0,
                                        vmax=max(hi, 1.5 * REQUIREMENT_RMS_ARCSEC))
    return "viridis", Normalize(vmin=0.0, vmax=hi if hi > 0 else 1.0)


def _plain_log_ticks(axis) -> None:
    """Log axis labels as plain numbers (1, 2, 5 per decade over up to two decades, else 1 and 3)."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    lo, hi = sorted(axis.get_view_interval())
    decades = math.log10(hi / lo) if lo > 0 and hi > 0 else 3.0
    axis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0) if decades <= 2.2 else (1.0, 3.0)))
    axis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    axis.set_minor_formatter(NullFormatter())


def _mark_flags(ax, ds, x_name: str, y_name: str | None) -> None:
    flags = _flags(ds)
    for name, bit in FLAG_BITS.items():
        sel = (flags & bit) != 0
        if not sel.any():
            continue
        marker, colour, label = FLAG_STYLE[name]
        x = ds[x_name].values[sel]
        y = ds[y_name].values[sel] if y_name else ds["rms"].values[sel]
        if y_name is None:
            y = np.where(np.isfinite(y), y, REQUIREMENT_RMS_ARCSEC)
        ax.scatter(x, y, marker=marker, s=14 if marker != "." else 6, c=colour, alpha=0.7, linewidths=0.8,
                   label=f"{label}: {int(sel.sum())}", zorder=3)


def heatmap(ds, path: Path, title: str) -> Path | None:
    """Worst encoder rms over dec x ha cells (or along the one that varies); None if neither varies."""
    plt = _pyplot()
    dec, ha = ds["dec"].values, ds["ha"].values
    sim = ds["simulated"].values
    rms = np.where(sim, ds["rms"].values, np.nan)
    nonfinite = sim & ~np.isfinite(rms)
    varies = {"dec": _varies(dec), "ha": _varies(ha)}
    if not any(varies.values()):
        return None
    fig, ax = plt.subplots(figsize=(8.2, 5.6))
    if all(varies.values()):
        nb = _bins_per_axis(int(sim.sum()))
        x_edges, _ = cell_edges(ha, nb)
        y_edges, _ = cell_edges(dec, nb)
        worst, count = worst_over_cells(ha, dec, rms, x_edges, y_edges)
        bad, _ = worst_over_cells(ha, dec, nonfinite.astype(float), x_edges, y_edges)
        cmap_name, norm = _rms_scale(worst)
        cmap = plt.get_cmap(cmap_name).with_extremes(bad="0.92")
        mesh = ax.pcolormesh(x_edges, y_edges, np.ma.masked_invalid(worst), cmap=cmap, norm=norm,
                             edgecolors="face", linewidth=0.2)
        bar = fig.colorbar(mesh, ax=ax, extend="neither")
        bar.set_label("worst encoder rms over the friction draws in the cell [arcsec]")
        if norm.vmax >= REQUIREMENT_RMS_ARCSEC:
            bar.ax.axhline(REQUIREMENT_RMS_ARCSEC, color="k", lw=1.2)
        for iy, ix in zip(*np.nonzero(np.nan_to_num(worst, nan=-1) > REQUIREMENT_RMS_ARCSEC), strict=True):
            ax.add_patch(plt.Rectangle((x_edges[ix], y_edges[iy]), x_edges[ix + 1] - x_edges[ix],
                                       y_edges[iy + 1] - y_edges[iy], fill=False, ec="k", lw=1.0, zorder=2))
        for iy, ix in zip(*np.nonzero(np.nan_to_num(bad, nan=0) > 0), strict=True):
            ax.text(0.5 * (x_edges[ix] + x_edges[ix + 1]), 0.5 * (y_edges[iy] + y_edges[iy + 1]), "!",
                    ha="center", va="center", color="magenta", fontsize=10, fontweight="bold", zorder=4)
        cells = count[count > 0]
        _mark_flags(ax, ds, "ha", "dec")
        ax.set_xlim(x_edges[0], x_edges[-1])
        ax.set_ylim(y_edges[0], y_edges[-1])
        ax.set_xlabel("hour angle at the exposure start [h]")
        ax.set_ylabel("declination [deg]")
        note = (f"{worst.shape[0]} x {worst.shape[1]} cells, {cells.min() if cells.size else 0}.."
                f"{cells.max() if cells.size else 0} simulated scenarios per cell; "
                + (f"outlined: worst > {REQUIREMENT_RMS_ARCSEC:g} arcsec" if norm.vmax >= REQUIREMENT_RMS_ARCSEC
                   else f"every cell below {REQUIREMENT_RMS_ARCSEC:g} arcsec") + "; grey: none simulated")
        ax.set_title(f"{title}\n{note}", fontsize=9)
    else:
        name = "dec" if varies["dec"] else "ha"
        x = ds[name].values
        unit, label = ("deg", "declination") if name == "dec" else ("h", "hour angle at the exposure start")
        edges, _ = cell_edges(x, _bins_per_axis(int(sim.sum())) * 2)
        worst, _ = worst_over_cells(x, np.zeros_like(x), rms, edges, np.array([-1.0, 1.0]))
        ax.scatter(x[sim], rms[sim], s=8, c="tab:blue", alpha=0.4, label="each simulated scenario")
        centres = 0.5 * (edges[1:] + edges[:-1])
        ax.step(centres, worst[0], where="mid", color="tab:red", lw=1.5, label="worst over the friction draws")
        ax.axhline(REQUIREMENT_RMS_ARCSEC, color="k", ls="--", lw=1, label=f"{REQUIREMENT_RMS_ARCSEC:g} arcsec")
        _mark_flags(ax, ds, name, None)
        ax.set_xlabel(f"{label} [{unit}]")
        ax.set_ylabel("encoder rms over the exposure [arcsec]")
        ax.set_ylim(bottom=0)
        ax.set_title(f"{title}\n(the other of dec / ha is fixed)", fontsize=9)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=7, loc="best", framealpha=0.8)
    return _save(fig, path)


def _ecdf(ax, values, label, style):
    v = np.sort(values[np.isfinite(values)])
    if v.size:
        ax.step(v, np.arange(1, v.size + 1) / v.size, where="post", label=label, **style)
    return v


def cdf(ds, path: Path, title: str) -> Path | None:
    plt = _pyplot()
    sim = ds["simulated"].values
    if not sim.any():
        return None
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.4))
    for ax, metric, limit, extra, what in (
            (axes[0], "rms", REQUIREMENT_RMS_ARCSEC, "instrument_std", "rms"),
            (axes[1], "ptv", REQUIREMENT_PTV_ARCSEC, "instrument_ptv", "peak-to-valley")):
        v = _ecdf(ax, ds[metric].values[sim], f"encoder {what}", {"color": "tab:blue", "lw": 1.6})
        w = _ecdf(ax, ds[extra].values[sim], "instrument " + ("std (about its mean)" if metric == "rms" else what),
              {"color": "tab:orange", "lw": 1.0, "ls": "--"})
        frac = float(np.mean(v <= limit)) if v.size else float("nan")
        ax.axvline(limit, color="k", lw=1.2, ls=":", label=f"{limit:g} arcsec: {100 * frac:.1f} % within")
        both = np.concatenate([v, w])
        positive = both[both > 0]
        if v.size and np.all(v > 0):  # errors span decades: a log axis, the limit in view
            ax.set_xscale("log")
            ax.set_xlim(positive.min() / 1.5, max(positive.max(), limit) * 1.5)
            _plain_log_ticks(ax.xaxis)
        ax.set_xlabel(f"{what} of the error over the exposure [arcsec]")
        ax.set_ylabel("fraction of the simulated scenarios [1]")
        ax.set_ylim(0, 1.02)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="lower right")
    n_sim, n = int(sim.sum()), int(ds.sizes["scenario"])
    fig.suptitle(f"{title}: {n_sim} of {n} scenarios simulated", fontsize=10)
    return _save(fig, path)


def zenith(ds, path: Path, title: str) -> Path | None:
    plt = _pyplot()
    sim = ds["simulated"].values
    z = ds["min_zenith_distance"].values
    if not sim.any() or not _varies(z):
        return None
    fig, ax = plt.subplots(figsize=(7.5, 4.4))
    rms = ds["rms"].values
    passed = ds["passed"].values
    for sel, style, label in ((sim & passed, {"s": 7, "c": "tab:green", "alpha": 0.5}, "passed"),
                              (sim & ~passed, {"s": 9, "c": "tab:red", "alpha": 0.7}, "failed or flagged")):
        if sel.any():
            ax.scatter(z[sel], rms[sel], label=f"{label}: {int(sel.sum())}", **style)
    ax.axhline(REQUIREMENT_RMS_ARCSEC, color="k", ls="--", lw=1, label=f"{REQUIREMENT_RMS_ARCSEC:g} arcsec")
    limit = json.loads(ds.attrs.get("spec", "{}")).get("zenith_limit")
    if limit is not None:
        ax.axvline(limit, color="0.4", ls=":", lw=1, label=f"zenith limit {limit:g} deg")
    ax.set_xscale("log")
    _plain_log_ticks(ax.xaxis)
    positive = rms[sim & np.isfinite(rms) & (rms > 0)]
    if positive.size:
        ax.set_yscale("log")
        ax.set_ylim(positive.min() / 1.5, max(positive.max(), REQUIREMENT_RMS_ARCSEC) * 1.5)
        _plain_log_ticks(ax.yaxis)
    ax.set_xlabel("smallest zenith distance of the track [deg]")
    ax.set_ylabel("encoder rms over the exposure [arcsec]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title, fontsize=9)
    return _save(fig, path)


# ------------------------------------------------------------------------------------ worst traces

def spec_of(ds, out_dir=None):
    """The campaign spec behind a results Dataset (its `spec` attribute, else DIR/campaign.json)."""
    from .spec import from_dict

    if "spec" in ds.attrs:
        return from_dict(json.loads(ds.attrs["spec"]), "results.nc")
    if out_dir is not None and (Path(out_dir) / MANIFEST).exists():
        return from_dict(json.loads((Path(out_dir) / MANIFEST).read_text(encoding="utf-8"))["spec"], "campaign.json")
    raise ValueError("the results carry no campaign spec (attribute 'spec') and no campaign.json is given")


_TRACE_FN = None


def _trace_fn():
    global _TRACE_FN
    if _TRACE_FN is None:
        import jax

        from ..params import merge
        from ..simulate import simulate
        from .scenarios import PROFILE

        @partial(jax.jit, static_argnames=("model", "n_ticks"))
        def run(model, const, varying, pp_const, pp_var, keys, n_ticks):
            def one(v, ppv, key):
                tr = simulate(model, merge(const, v), PROFILE, {**pp_const, **ppv}, key, n_ticks, record=True)
                return tr.encoder_error, tr.instrument_error, tr.tau_command

            return jax.vmap(one)(varying, pp_var, keys)

        _TRACE_FN = run
    return _TRACE_FN


def worst_traces(ds, spec, k: int = DEFAULT_TRACES, scenarios=None) -> list[dict]:
    """Re-simulate the k worst simulated scenarios (or `scenarios`) with the trace recorded.

    Each: {scenario, t (s from the exposure start, pre-roll negative), encoder_error,
    instrument_error (arcsec), tau_command (N m), rms / ptv / max_abs over the exposure from
    the trace, and the campaign's rms / ptv of that scenario}."""
    from .. import ARCSEC
    from .results import worst_scenarios
    from .scenarios import make_plan, profile_constants, scenario_inputs

    if scenarios is None:
        scenarios = [w["scenario"] for w in worst_scenarios(ds, k)]
    scenarios = [int(s) for s in scenarios][:MAX_TRACES]
    if not scenarios:
        return []
    plan = make_plan(spec)
    ids = np.asarray(scenarios, np.int64)
    varying, pp_var, keys = scenario_inputs(plan, ids)
    n_ticks = plan.n_pre + plan.n_exp
    enc, ins, tau = _trace_fn()(plan.model, plan.params, varying, profile_constants(spec), pp_var, keys, n_ticks)
    enc, ins, tau = (np.asarray(a) for a in (enc, ins, tau))
    t = (np.arange(n_ticks) - plan.n_pre) * plan.model.dt
    row = {int(s): i for i, s in enumerate(ds["scenario"].values)}
    out = []
    for j, s in enumerate(scenarios):
        e = enc[j] / ARCSEC
        ex = e[plan.n_pre:]
        i = row.get(s)
        out.append({"scenario": s, "t": t, "encoder_error": e, "instrument_error": ins[j] / ARCSEC,
                    "tau_command": tau[j], "rms": float(np.sqrt(np.mean(ex**2))), "ptv": float(ex.max() - ex.min()),
                    "max_abs": float(np.abs(ex).max()),
                    "campaign_rms": float(ds["rms"].values[i]) if i is not None else float("nan"),
                    "campaign_ptv": float(ds["ptv"].values[i]) if i is not None else float("nan"),
                    "parameters": {name: float(ds[name].values[i]) for name in ("dec", "ha")} if i is not None else {},
                    "flag_reason": str(ds["flag_reason"].values[i]) if i is not None else ""})
    return out


def traces_picture(traces: list[dict], path: Path, title: str, pre_roll: float) -> Path | None:
    plt = _pyplot()
    if not traces:
        return None
    fig, axes = plt.subplots(len(traces), 1, figsize=(10, 2.3 * len(traces) + 0.6), sharex=True, squeeze=False)
    for ax, tr in zip(axes[:, 0], traces, strict=True):
        t, e = tr["t"], tr["encoder_error"]
        exposure = t >= -1e-12
        ax.axvspan(t[0], 0.0, color="0.9", lw=0, label="pre-roll (not evaluated)" if pre_roll > 0 else None)
        ax.plot(t, e, lw=0.6, color="tab:blue", label="encoder error")
        ax.plot(t, tr["instrument_error"], lw=0.6, color="tab:orange", alpha=0.7,
                label="instrument error (support twist included)")
        for sign in (1, -1):
            ax.axhline(sign * REQUIREMENT_RMS_ARCSEC, color="k", ls="--", lw=0.9,
                       label=f"±{REQUIREMENT_RMS_ARCSEC:g} arcsec" if sign > 0 else None)
        finite = e[exposure][np.isfinite(e[exposure])]
        if finite.size:
            span = max(float(np.abs(finite).max()), REQUIREMENT_RMS_ARCSEC) * 1.25
            ax.set_ylim(-span, span)
        p = tr["parameters"]
        where = f"dec {p['dec']:.2f} deg, ha {p['ha']:.3f} h" if p else ""
        ax.set_title(f"scenario {tr['scenario']} ({where}): rms {tr['rms']:.3g} arcsec, PtV {tr['ptv']:.3g} arcsec "
                     f"over the exposure (campaign: rms {tr['campaign_rms']:.3g}, PtV {tr['campaign_ptv']:.3g})"
                     + (f"\n{tr['flag_reason']}" if tr["flag_reason"] else ""), fontsize=8)
        ax.set_ylabel("error [arcsec]")
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=7, loc="upper right", ncol=2, framealpha=0.85)
    axes[-1, 0].set_xlabel("time from the exposure start [s]")
    fig.suptitle(f"{title}: the {len(traces)} worst scenarios (re-simulated with the trace recorded)", fontsize=10)
    return _save(fig, path)


# ------------------------------------------------------------------------------------------ index

def _fmt(v, fmt=".3g"):
    if v is None:
        return "-"
    if isinstance(v, float):
        return format(v, fmt)
    return html.escape(str(v))


def index_html(summary: dict, pictures: dict[str, Path | None], path: Path) -> Path:
    def q(d):
        return " / ".join(_fmt(d.get(k)) for k in ("p50", "p90", "p99", "max")) if d else "-"

    rows = [
        ("campaign", summary.get("campaign")), ("description", summary.get("description")),
        ("configuration", summary.get("config")), ("seed", summary.get("seed")),
        ("scenarios", summary.get("n_scenarios")), ("simulated", summary.get("n_simulated")),
        ("flagged", f"{summary.get('n_flagged')} ("
                    + ", ".join(f"{k} {v}" for k, v in (summary.get("flag_counts") or {}).items() if v) + ")"),
        ("passed (rms ≤ 2, PtV ≤ 6 arcsec, unflagged)",
         f"{summary.get('n_pass')} = {_fmt(100 * (summary.get('pass_fraction') or 0), '.1f')} %"),
        ("passed of the unflagged", f"{_fmt(100 * (summary.get('pass_fraction_unflagged') or 0), '.1f')} %"),
        ("encoder rms [arcsec] p50 / p90 / p99 / max", q(summary.get("rms_arcsec"))),
        ("encoder PtV [arcsec] p50 / p90 / p99 / max", q(summary.get("ptv_arcsec"))),
        ("instrument rms [arcsec] p50 / p90 / p99 / max", q(summary.get("instrument_rms_arcsec"))),
        ("peak torque [N m] p50 / p90 / p99 / max", q(summary.get("peak_torque_nm"))),
        ("exposure / pre-roll [s]", f"{_fmt(summary.get('exposure_s'))} / {_fmt(summary.get('pre_roll_s'))}"),
        ("wall time [s]", _fmt(summary.get("wall_s"), ".1f")),
        ("scenario-steps/s", _fmt(summary.get("scenario_steps_per_s"))),
        ("version", " ".join(f"{k} {v}" for k, v in (summary.get("version") or {}).items())),
    ]
    dask = summary.get("dask")
    if dask:
        rows.insert(-1, ("Dask", f"{dask.get('workers')} worker(s) ({dask.get('scheduler')}); "
                                 f"{_fmt(dask.get('scenario_steps_per_s_wall'))} scenario-steps/s over the wall"))
    table = "\n".join(f"<tr><th>{html.escape(k)}</th><td>{_fmt(v)}</td></tr>" for k, v in rows)
    worst = summary.get("worst") or []
    wrows = "\n".join(
        f"<tr><td>{w['scenario']}</td><td>{_fmt(w['rms_arcsec'])}</td><td>{_fmt(w['ptv_arcsec'])}</td>"
        f"<td>{_fmt(w['parameters'].get('dec'), '.2f')}</td><td>{_fmt(w['parameters'].get('ha'), '.3f')}</td>"
        f"<td>{_fmt(w['min_zenith_distance_deg'], '.3g')}</td><td>{'yes' if w['passed'] else 'no'}</td>"
        f"<td>{html.escape(w.get('flag_reason') or '')}</td></tr>" for w in worst)
    captions = {
        HEATMAP: "Worst encoder rms over the friction draws, per declination × hour-angle cell; flagged scenarios "
                 "marked; cells above 2 arcsec outlined.",
        CDF: "Distribution of the encoder rms (2 arcsec line) and peak-to-valley (6 arcsec line) over the "
             "simulated scenarios.",
        ZENITH: "Encoder rms against the smallest zenith distance of the track.",
        TRACES: "Encoder error over time of the worst scenarios, re-simulated with the trace recorded, "
                "with the ±2 arcsec lines.",
    }
    figs = "\n".join(f'<figure><img src="{html.escape(p.name)}" alt="{html.escape(name)}">'
                     f"<figcaption>{html.escape(captions.get(name, ''))}</figcaption></figure>"
                     for name, p in pictures.items() if p is not None)
    title = html.escape(f"derot campaign {summary.get('campaign', '')}")
    text = f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{title}</title>
<style>body{{font-family:sans-serif;max-width:1150px;margin:1em auto;padding:0 1em}}
table{{border-collapse:collapse;margin:0.5em 0 1.5em}}th,td{{border:1px solid #ccc;padding:2px 8px;text-align:left;
font-size:0.9em}}th{{background:#f3f3f3}}img{{max-width:100%}}figure{{margin:1em 0}}
figcaption{{font-size:0.85em;color:#444}}</style></head>
<body><h1>{title}</h1>
<p>Results: <a href="results.nc">results.nc</a> (every scenario), <a href="{SUMMARY}">{SUMMARY}</a>.</p>
<h2>Summary</h2><table>{table}</table>
<h2>Pictures</h2>{figs}
<h2>The worst scenarios</h2>
<table><tr><th>scenario</th><th>rms [arcsec]</th><th>PtV [arcsec]</th><th>dec [deg]</th><th>ha [h]</th>
<th>min zenith distance [deg]</th><th>passed</th><th>flags</th></tr>
{wrows}</table>
</body></html>
"""
    atomic_write(path, lambda tmp: tmp.write_text(text, encoding="utf-8"))
    return path


def write_pictures(ds, summary: dict, out_dir, traces: int = DEFAULT_TRACES, spec=None, log=None) -> list[Path]:
    """The campaign's PNGs and index.html in `out_dir`; returns their paths (index.html last).

    `traces`: how many of the worst scenarios to re-simulate and plot (0: none; at most MAX_TRACES).
    `spec`: the campaign spec (default: from the Dataset's attributes)."""
    log = log or (lambda msg: None)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    title = f"{summary.get('campaign', 'campaign')} on {summary.get('config', '?')}"
    pictures: dict[str, Path | None] = {
        HEATMAP: heatmap(ds, out_dir / HEATMAP, title),
        CDF: cdf(ds, out_dir / CDF, title),
        ZENITH: zenith(ds, out_dir / ZENITH, title),
    }
    k = min(max(int(traces), 0), MAX_TRACES)
    if k:
        spec = spec or spec_of(ds, out_dir)
        found = worst_traces(ds, spec, k)
        pictures[TRACES] = traces_picture(found, out_dir / TRACES, title, spec.pre_roll)
        for tr in found:
            log(f"pictures: scenario {tr['scenario']} re-simulated: rms {tr['rms']:.4g} arcsec "
                f"(campaign {tr['campaign_rms']:.4g})")
    paths = [p for p in pictures.values() if p is not None]
    paths.append(index_html(summary, pictures, out_dir / INDEX))
    return paths
