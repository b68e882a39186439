"""A campaign's pictures: PNGs beside results.nc and an index.html that shows them (issue 4, item 5).

    from jaxsim.campaign.plots import write_pictures
    paths = write_pictures(dataset, summary, "out/sky-sweep")

What is judged is the cryostat error (jaxsim.campaign.layout.JUDGED_ON): the preset track minus the
cryostat's angle against the ground, support twist included; its rms about the exposure mean against
2 arcsec and its peak-to-valley against 6 arcsec. The band encoder's error (what the loop servoes) is
shown as a diagnostic only.

- `heatmap.png`: the cryostat rms over declination x hour angle, the worst case over the
  friction draws in each cell (the Sobol points are binned into a grid; a grid design keeps
  its own values as cells); flagged scenarios are marked, cells where a simulated scenario
  fails (rms or PtV, or flagged) are outlined. When only one of the two varies: the worst rms along it.
- `cdf.png`: the distribution (empirical CDF) of the cryostat rms against the 2 arcsec line
  and of its peak-to-valley against the 6 arcsec line (simulated scenarios), the encoder's dashed.
- `zenith.png`: the cryostat rms against the smallest zenith distance of the track.
- `budget.png`: the error budget (jaxsim.simulate.ERROR_SIGNALS): each term's rms for the worst
  simulated scenarios, and its median per sky stratum (else per declination band).
- `margins.png` (when the campaign computed them): the friction factor at which a scenario
  fails over the sky, and the support stiffness it needs against the smallest zenith distance.
- `worst_traces.png`: the cryostat error (and, thin, the encoder error) over time of the few
  worst scenarios, re-simulated with their trace recorded (`jaxsim.simulate.simulate(record=True)`,
  the same model, the same per-scenario parameters from `scenarios.scenario_inputs` and the same
  noise key), with the exposure mean +-2 arcsec lines.
- `index.html`: the summary table, the strata, the error budget, the margins, the pictures, the
  worst scenarios and the flag counts.

Matplotlib runs headless (Agg). Every file is written atomically (jaxsim.files.atomic_write).
Variables or summary keys a campaign lacks (strata, weights, margins) leave their picture or
table out.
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
from .layout import BODIES, BUDGET_TERMS, JUDGED_ON, MANIFEST, MARGIN_METRICS, SUMMARY
from .results import worst_rows
from .scenarios import FLAG_BITS
from .spec import CampaignSpec

HEATMAP, CDF, ZENITH, TRACES, INDEX = "heatmap.png", "cdf.png", "zenith.png", "worst_traces.png", "index.html"
BUDGET, MARGINS = "budget.png", "margins.png"
DEFAULT_TRACES = 3  # worst scenarios re-simulated (3..5 is readable)
MAX_TRACES = 5
MAX_BINS = 24  # per axis of the heat map
MAX_GRID_VALUES = 40  # a variable with at most this many distinct values keeps them as cells
BUDGET_WORST = 12  # scenarios in the budget's left panel
BUDGET_BANDS = 6  # declination bands of the budget's right panel when the design has no strata
LOG_SPAN = 30.0  # a bar axis spanning more than this factor goes logarithmic
DPI = 110
RMS, PTV, MEAN = f"{JUDGED_ON}_rms", f"{JUDGED_ON}_ptv", f"{JUDGED_ON}_mean"  # the judged body's variables
JUDGED = JUDGED_ON.replace("_", " ")  # "cryostat", for labels
ENCODER_LABEL = "encoder (the loop's own sensor; not judged)"
FLAG_STYLE = {  # flag -> (marker, colour, label)
    "zenith_limit": ("x", "black", "zenith limit (not simulated)"),
    "altitude_limit": (".", "0.45", "altitude limit (not simulated)"),
    "motor_saturated": ("^", "tab:purple", "motor saturated"),
    "non_finite": ("*", "magenta", "non-finite"),
}
TERM_COLOURS = dict(zip(BUDGET_TERMS, ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple"),
                        strict=False))
MARGIN_STATS = ("min", "p10", "p50", "p90", "p99", "max")  # the order of their columns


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


def _bool(ds, name: str) -> np.ndarray:
    # a NetCDF round trip may bring booleans back as integers: ~ must see booleans
    return np.asarray(ds[name].values, bool)


def _values(ds, name: str) -> np.ndarray | None:
    """A float variable of the results, None where this campaign has none (older or other designs)."""
    return np.asarray(ds[name].values, np.float64) if name in ds.variables else None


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
    """Log axis labels as plain numbers: 1, 2, 5 per decade over up to two decades, 1 and 3 up to four,
    decades only beyond (wider axes ran their labels together)."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    lo, hi = sorted(axis.get_view_interval())
    decades = math.log10(hi / lo) if lo > 0 and hi > 0 else 3.0
    subs = (1.0, 2.0, 5.0) if decades <= 2.2 else (1.0, 3.0) if decades <= 4.2 else (1.0,)
    axis.set_major_locator(LogLocator(subs=subs))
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
        y = ds[y_name].values[sel] if y_name else ds[RMS].values[sel]
        if y_name is None:  # unsimulated / non-finite ones have no rms: drawn on the requirement line
            y = np.where(np.isfinite(y), y, REQUIREMENT_RMS_ARCSEC)
        ax.scatter(x, y, marker=marker, s=14 if marker != "." else 6, c=colour, alpha=0.7, linewidths=0.8,
                   label=f"{label}: {int(sel.sum())}", zorder=3)


def heatmap(ds, path: Path, title: str) -> Path | None:
    """Worst cryostat rms over dec x ha cells (or along the one that varies); None if neither varies.

    The colour is the rms alone (against its 2 arcsec); the outline says a scenario of the cell fails,
    which also catches a PtV beyond 6 arcsec or a flag under an rms that looks fine."""
    plt = _pyplot()
    dec, ha = ds["dec"].values, ds["ha"].values
    sim = _bool(ds, "simulated")
    failed = sim & ~_bool(ds, "passed")
    rms = np.where(sim, ds[RMS].values, np.nan)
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
        fails, _ = worst_over_cells(ha, dec, np.where(sim, failed.astype(float), np.nan), x_edges, y_edges)
        cmap_name, norm = _rms_scale(worst)
        cmap = plt.get_cmap(cmap_name).with_extremes(bad="0.92")
        mesh = ax.pcolormesh(x_edges, y_edges, np.ma.masked_invalid(worst), cmap=cmap, norm=norm,
                             edgecolors="face", linewidth=0.2)
        bar = fig.colorbar(mesh, ax=ax, extend="neither")
        bar.set_label(f"worst {JUDGED} rms (about the exposure mean) over the friction draws in the cell [arcsec]",
                      fontsize=8)
        if norm.vmax >= REQUIREMENT_RMS_ARCSEC:
            bar.ax.axhline(REQUIREMENT_RMS_ARCSEC, color="k", lw=1.2)
        for iy, ix in zip(*np.nonzero(np.nan_to_num(fails, nan=0) > 0), strict=True):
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
                + (f"outlined: one fails (rms > {REQUIREMENT_RMS_ARCSEC:g} / PtV > "
                   f"{REQUIREMENT_PTV_ARCSEC:g} arcsec, or flagged)" if failed.any()
                   else "no simulated scenario fails") + "; grey: none simulated")
        ax.set_title(f"{title}\n{note}", fontsize=9)
    else:
        name = "dec" if varies["dec"] else "ha"
        x = ds[name].values
        unit, label = ("deg", "declination") if name == "dec" else ("h", "hour angle at the exposure start")
        edges, _ = cell_edges(x, _bins_per_axis(int(sim.sum())) * 2)
        worst, _ = worst_over_cells(x, np.zeros_like(x), rms, edges, np.array([-1.0, 1.0]))
        ax.scatter(x[sim], rms[sim], s=8, c="tab:blue", alpha=0.4, label="each simulated scenario")
        if failed.any():
            ax.scatter(x[failed], np.where(np.isfinite(rms[failed]), rms[failed], REQUIREMENT_RMS_ARCSEC), s=22,
                       facecolors="none", edgecolors="tab:red", linewidths=0.8,
                       label=f"failed (rms, PtV or flagged): {int(failed.sum())}", zorder=3)
        centres = 0.5 * (edges[1:] + edges[:-1])
        ax.step(centres, worst[0], where="mid", color="tab:red", lw=1.5, label="worst over the friction draws")
        ax.axhline(REQUIREMENT_RMS_ARCSEC, color="k", ls="--", lw=1, label=f"{REQUIREMENT_RMS_ARCSEC:g} arcsec")
        _mark_flags(ax, ds, name, None)
        ax.set_xlabel(f"{label} [{unit}]")
        ax.set_ylabel(f"{JUDGED} rms (about the exposure mean) [arcsec]")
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
    sim = _bool(ds, "simulated")
    if not sim.any():
        return None
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.4))
    for ax, stat, limit, what, xlabel in (
            (axes[0], "rms", REQUIREMENT_RMS_ARCSEC, "rms (about the exposure mean)",
             "rms of the error about its exposure mean [arcsec]"),
            (axes[1], "ptv", REQUIREMENT_PTV_ARCSEC, "peak-to-valley",
             "peak-to-valley of the error over the exposure [arcsec]")):
        v = _ecdf(ax, ds[f"{JUDGED_ON}_{stat}"].values[sim], f"{JUDGED} {what} (judged)",
                  {"color": "tab:blue", "lw": 1.6})
        encoder = _values(ds, f"encoder_{stat}")
        w = (_ecdf(ax, encoder[sim], ENCODER_LABEL, {"color": "0.45", "lw": 1.0, "ls": "--"})
             if encoder is not None else np.zeros(0))
        frac = float(np.mean(v <= limit)) if v.size else float("nan")
        ax.axvline(limit, color="k", lw=1.2, ls=":", label=f"{limit:g} arcsec: {100 * frac:.1f} % within")
        both = np.concatenate([v, w])
        positive = both[both > 0]
        if v.size and np.all(v > 0):  # errors span decades: a log axis, the limit in view
            ax.set_xscale("log")
            ax.set_xlim(positive.min() / 1.5, max(positive.max(), limit) * 1.5)
            _plain_log_ticks(ax.xaxis)
        ax.set_xlabel(xlabel)
        ax.set_ylabel("fraction of the simulated scenarios [1]")
        ax.set_ylim(0, 1.02)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="lower right")
    n_sim, n = int(sim.sum()), int(ds.sizes["scenario"])
    fig.suptitle(f"{title}: {n_sim} of {n} scenarios simulated; judged: the {JUDGED} against the ground",
                 fontsize=10)
    return _save(fig, path)


def zenith(ds, path: Path, title: str) -> Path | None:
    plt = _pyplot()
    sim = _bool(ds, "simulated")
    z = ds["min_zenith_distance"].values
    if not sim.any() or not _varies(z):
        return None
    fig, ax = plt.subplots(figsize=(7.5, 4.4))
    rms = ds[RMS].values
    passed = _bool(ds, "passed")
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
    ax.set_ylabel(f"{JUDGED} rms (about the exposure mean) [arcsec]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title, fontsize=9)
    return _save(fig, path)


# ------------------------------------------------------------------------------------------ budget

def _budget_rms(ds) -> dict[str, np.ndarray] | None:
    """{term: its rms per scenario} of the error budget, None where the results have no budget."""
    terms = {term: _values(ds, f"budget_{term}_rms") for term in BUDGET_TERMS}
    return terms if all(v is not None for v in terms.values()) else None


def _median(x: np.ndarray) -> float:
    x = x[np.isfinite(x)]
    return float(np.median(x)) if x.size else float("nan")


def _regions(ds, summary: dict, sim: np.ndarray) -> tuple[list[tuple[str, np.ndarray]], str]:
    """The sky regions of the budget's right panel: [(label, mask of simulated rows)] and what they are.
    The design's strata where it has them (they are what the pass probability is weighted over), else
    BUDGET_BANDS declination bands (else hour-angle bands, else everything)."""
    strata = summary.get("strata") or []
    if "stratum" in ds.variables and len(strata) > 1:  # a design without strata has one, 'all': bands say more
        index = np.asarray(ds["stratum"].values, np.int64)
        out = []
        for i in np.unique(index[sim]):
            name = strata[i].get("name", f"stratum {i}") if 0 <= i < len(strata) else f"stratum {i}"
            out.append((str(name), sim & (index == i)))
        return out, "per stratum of the design"
    for name, unit, fmt in (("dec", "deg", ".0f"), ("ha", "h", ".2f")):
        x = np.asarray(ds[name].values, np.float64)
        if _varies(x[sim]):
            edges = np.linspace(float(np.nanmin(x[sim])), float(np.nanmax(x[sim])), BUDGET_BANDS + 1)
            cell = _cell_index(x, edges)
            return ([(f"{name} {edges[i]:{fmt}}..{edges[i + 1]:{fmt}} {unit}", sim & (cell == i))
                     for i in range(BUDGET_BANDS) if (sim & (cell == i)).any()],
                    f"per {'declination' if name == 'dec' else 'hour-angle'} band")
    return [("all simulated", sim)], "over all simulated scenarios"


def _grouped_bars(ax, groups: list[tuple[str, dict[str, float], float]], lo: float) -> None:
    """Horizontal bars, one group per (label, {term: value}, judged rms), the judged rms a black marker;
    bars start at `lo` (the axis' left end: 0 on a linear axis, the view's bottom on a log one)."""
    h = 0.8 / len(BUDGET_TERMS)
    for g, (_, values, judged) in enumerate(groups):
        for j, term in enumerate(BUDGET_TERMS):
            v = values[term]
            if np.isfinite(v) and v > lo:
                ax.barh(g + (j - (len(BUDGET_TERMS) - 1) / 2) * h, v - lo, left=lo, height=h,
                        color=TERM_COLOURS[term])
        if np.isfinite(judged) and judged > lo:
            ax.plot(judged, g, "D", color="k", ms=5, zorder=3)
    ax.set_yticks(range(len(groups)), [label for label, _, _ in groups], fontsize=7)
    ax.set_ylim(len(groups) - 0.5, -0.5)  # the first (worst) group on top
    ax.axvline(REQUIREMENT_RMS_ARCSEC, color="k", ls="--", lw=1)
    ax.grid(axis="x", alpha=0.3)


def budget(ds, summary: dict, path: Path, title: str) -> Path | None:
    """The error budget: each term's rms for the BUDGET_WORST worst simulated scenarios (left) and its
    median per sky region (right); None if nothing was simulated or the results have no budget."""
    plt = _pyplot()
    from matplotlib.patches import Patch

    terms = _budget_rms(ds)
    sim = _bool(ds, "simulated")
    if terms is None or not sim.any():
        return None
    rms = np.asarray(ds[RMS].values, np.float64)
    ratio = np.asarray(ds["requirement_ratio"].values, np.float64)
    rows = worst_rows(ds, BUDGET_WORST)
    worst = [(f"{int(ds['scenario'].values[i])} " + (f"(ratio {ratio[i]:.2f})" if np.isfinite(ratio[i])
                                                     else "(non-finite)"),
              {t: terms[t][i] for t in BUDGET_TERMS}, rms[i]) for i in rows]
    regions, how = _regions(ds, summary, sim)
    median = [(f"{label} (n {int(sel.sum())})", {t: _median(terms[t][sel]) for t in BUDGET_TERMS},
               _median(rms[sel])) for label, sel in regions]
    shown = np.array([v for _, d, j in worst + median for v in (*d.values(), j)], np.float64)
    positive = shown[np.isfinite(shown) & (shown > 0)]
    hi = max(float(positive.max()) if positive.size else 0.0, REQUIREMENT_RMS_ARCSEC)
    log = positive.size > 0 and hi / float(positive.min()) > LOG_SPAN  # small terms would be invisible
    lo = float(positive.min()) / 2 if log else 0.0
    height = 0.42 * max(len(worst), len(median)) + 1.8
    fig, axes = plt.subplots(1, 2, figsize=(13, height), sharex=True)
    _grouped_bars(axes[0], worst, lo)
    _grouped_bars(axes[1], median, lo)
    if log:
        axes[0].set_xscale("log")
    axes[0].set_xlim(lo if log else 0.0, hi * (2.0 if log else 1.08))
    if log:
        _plain_log_ticks(axes[0].xaxis)
    zero = log and any(d[t] == 0 for _, d, _ in worst + median for t in BUDGET_TERMS)
    for ax in axes:
        ax.set_xlabel("rms about the exposure mean [arcsec]" + (" (terms at 0 not drawn)" if zero else ""))
    axes[0].set_ylabel("scenario (requirement ratio [1])", fontsize=8)
    axes[0].set_title(f"the {len(worst)} worst simulated scenarios (largest max(rms / 2, PtV / 6))", fontsize=9)
    axes[1].set_title(f"median {how}", fontsize=9)
    # one legend for both panels, built here: a group may lack a term (non-finite, or 0 on a log axis)
    handles = [Patch(color=TERM_COLOURS[t], label=t.replace("_", " ")) for t in BUDGET_TERMS] + [
        plt.Line2D([], [], marker="D", color="k", ls="none", ms=5, label=f"{JUDGED} rms (judged)"),
        plt.Line2D([], [], color="k", ls="--", lw=1, label=f"{REQUIREMENT_RMS_ARCSEC:g} arcsec requirement")]
    fig.legend(handles=handles, loc="lower center", ncol=len(handles), fontsize=8, frameon=False,
               bbox_to_anchor=(0.5, -0.02))
    fig.suptitle(f"{title}: error budget (jaxsim.simulate.ERROR_SIGNALS); {JUDGED} = servo + graduation + "
                 "support twist as signals (their rms do not add)", fontsize=9)
    fig.tight_layout()
    return _save(fig, path)


# ----------------------------------------------------------------------------------------- margins

def _friction_bracket(ds) -> tuple[float, float]:
    # the search's bracket 1/F..F (inf: passes at F, 0: fails already at 1/F); F the spec's, else the default
    top = float(json.loads(ds.attrs.get("spec", "{}")).get("margin_factor_max") or CampaignSpec.margin_factor_max)
    return 1.0 / top, top


def _friction_panel(ax, fig, ds, factor: np.ndarray) -> None:
    from matplotlib.colors import LogNorm
    from matplotlib.ticker import FuncFormatter

    ha, dec = ds["ha"].values, ds["dec"].values
    lo, hi = _friction_bracket(ds)
    finite, above, below = np.isfinite(factor) & (factor > 0), np.isposinf(factor), factor == 0
    rest = np.isnan(factor)
    if rest.any():  # the sky's coverage, for where the computed ones sit
        ax.scatter(ha[rest], dec[rest], s=3, c="0.85", label=f"not searched: {int(rest.sum())}", zorder=1)
    if finite.any():  # red: fails below the nominal friction (factor 1), green: a margin above it
        points = ax.scatter(ha[finite], dec[finite], c=np.clip(factor[finite], lo, hi), s=16, cmap="RdYlGn",
                            norm=LogNorm(lo, hi), edgecolors="0.3", linewidths=0.3, zorder=2,
                            label=f"fails at this factor: {int(finite.sum())}")
        ticks = [2.0**k for k in range(math.floor(math.log2(lo)), math.ceil(math.log2(hi)) + 1)
                 if lo * (1 - 1e-9) <= 2.0**k <= hi * (1 + 1e-9)]
        bar = fig.colorbar(points, ax=ax, ticks=ticks)
        bar.ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
        bar.ax.minorticks_off()  # the factors of 2 alone: a log bar's minor labels crowd them
        bar.set_label("friction factor at which the scenario stops passing [1]", fontsize=8)
    if above.any():
        ax.scatter(ha[above], dec[above], marker="^", s=22, c="k", zorder=3,
                   label=f"inf: passes at {hi:g}x: {int(above.sum())}")
    if below.any():
        ax.scatter(ha[below], dec[below], marker="v", s=22, c="darkred", zorder=3,
                   label=f"0: fails already at {lo:g}x: {int(below.sum())}")
    ax.set_xlabel("hour angle at the exposure start [h]")
    ax.set_ylabel("declination [deg]")
    ax.set_title("failing friction factor (the friction_factor variable; 1: fails at the nominal friction)",
                 fontsize=9)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=7, loc="best", framealpha=0.8)


def _stiffness_panel(ax, ds, stiffness: np.ndarray, nominal) -> None:
    z = np.asarray(ds["min_zenith_distance"].values, np.float64)
    passed = _bool(ds, "passed")
    finite = np.isfinite(stiffness) & (stiffness > 0) & (z > 0)
    above = np.isposinf(stiffness) & (z > 0)
    reference = [*stiffness[finite], *([float(nominal)] if nominal else [])] or [1e9]
    top = max(reference) * 3  # where "none up to the bracket" is drawn: above every finite value
    for sel, colour, label in ((finite & passed, "tab:green", "passes as configured"),
                               (finite & ~passed, "tab:red", "fails as configured")):
        if sel.any():
            ax.scatter(z[sel], stiffness[sel], s=12, c=colour, alpha=0.7, label=f"{label}: {int(sel.sum())}")
    if above.any():
        ax.scatter(z[above], np.full(int(above.sum()), top), marker="^", s=22, c="k",
                   label=f"none up to the bracket (inf): {int(above.sum())}")
    if nominal:
        ax.axhline(float(nominal), color="k", ls="--", lw=1, label=f"configured {float(nominal):.3g} N m/rad")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_ylim(min(reference) / 3, top * 2)
    _plain_log_ticks(ax.xaxis)
    ax.set_xlabel("smallest zenith distance of the track [deg]")
    ax.set_ylabel("required support stiffness [N m/rad]")
    ax.set_title("support stiffness at which the scenario meets the requirement", fontsize=9)
    ax.grid(alpha=0.3, which="both")
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=7, loc="best", framealpha=0.8)


def margins(ds, summary: dict, path: Path, title: str) -> Path | None:
    """The margins where the campaign computed them: the failing friction factor over ha x dec (left)
    and the required support stiffness against the smallest zenith distance (right); None where the
    results have neither (NaN: not computed; inf: beyond the search bracket)."""
    plt = _pyplot()
    factor = _values(ds, "failing_friction_factor")
    stiffness = _values(ds, "required_support_stiffness")
    has = {"friction": factor is not None and (~np.isnan(factor)).any(),
           "stiffness": stiffness is not None and (~np.isnan(stiffness)).any()}
    if not any(has.values()):
        return None
    fig, axes = plt.subplots(1, 2, figsize=(13, 5.0), layout="constrained")  # room for the colour bar
    for ax, key in zip(axes, has, strict=True):
        if not has[key]:
            ax.text(0.5, 0.5, "not computed in this campaign", ha="center", va="center", transform=ax.transAxes)
            ax.set_axis_off()
    if has["friction"]:
        _friction_panel(axes[0], fig, ds, factor)
    if has["stiffness"]:
        _stiffness_panel(axes[1], ds, stiffness, summary.get("support_stiffness_nominal"))
    fig.suptitle(f"{title}: margins (NaN: not searched; inf: beyond the search bracket)", fontsize=10)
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
    instrument_error (the cryostat's: Trace.instrument_error, arcsec), tau_command (N m),
    rms (about the exposure mean) / ptv / mean / max_abs of the cryostat error over the exposure
    from the trace, encoder_rms, and the campaign's cryostat rms / ptv of that scenario
    (campaign_rms, campaign_ptv)}."""
    from .. import ARCSEC
    from .results import worst_scenarios
    from .runner import campaign_model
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
    model = campaign_model(plan, varying)  # the campaign's own tick
    enc, ins, tau = _trace_fn()(model, plan.params, varying, profile_constants(spec), pp_var, keys, n_ticks)
    enc, ins, tau = (np.asarray(a) for a in (enc, ins, tau))
    t = (np.arange(n_ticks) - plan.n_pre) * plan.model.dt
    row = {int(s): i for i, s in enumerate(ds["scenario"].values)}

    def campaign(name, i):
        return float(ds[name].values[i]) if i is not None else float("nan")

    out = []
    for j, s in enumerate(scenarios):
        e, c = enc[j] / ARCSEC, ins[j] / ARCSEC
        ce, ee = c[plan.n_pre:], e[plan.n_pre:]  # the exposure: what the campaign judges
        i = row.get(s)
        out.append({"scenario": s, "t": t, "encoder_error": e, "instrument_error": c,
                    "tau_command": tau[j], "rms": float(np.std(ce)), "ptv": float(ce.max() - ce.min()),
                    "mean": float(np.mean(ce)), "max_abs": float(np.abs(ce).max()),
                    "encoder_rms": float(np.sqrt(np.mean(ee**2))),
                    "campaign_rms": campaign(RMS, i), "campaign_ptv": campaign(PTV, i),
                    "parameters": {name: float(ds[name].values[i]) for name in ("dec", "ha")} if i is not None else {},
                    "flag_reason": str(ds["flag_reason"].values[i]) if i is not None else ""})
    return out


def traces_picture(traces: list[dict], path: Path, title: str, pre_roll: float) -> Path | None:
    plt = _pyplot()
    if not traces:
        return None
    fig, axes = plt.subplots(len(traces), 1, figsize=(10, 2.3 * len(traces) + 0.6), sharex=True, squeeze=False)
    for ax, tr in zip(axes[:, 0], traces, strict=True):
        t, c = tr["t"], tr["instrument_error"]
        exposure = t >= -1e-12
        ax.axvspan(t[0], 0.0, color="0.9", lw=0, label="pre-roll (not evaluated)" if pre_roll > 0 else None)
        ax.plot(t, tr["encoder_error"], lw=0.5, color="0.45", alpha=0.8,
                label="encoder error (the loop's own sensor; not judged)")
        ax.plot(t, c, lw=0.8, color="tab:blue", label=f"{JUDGED} error (support twist included; judged)")
        finite = c[exposure][np.isfinite(c[exposure])]
        if finite.size:  # the cryostat error sits on a static offset (~1 arcsec): centre on its mean
            mean = float(finite.mean())
            ax.axhline(mean, color="k", ls=":", lw=0.9, label="exposure mean (static offset, not judged)")
            for sign in (1, -1):
                ax.axhline(mean + sign * REQUIREMENT_RMS_ARCSEC, color="k", ls="--", lw=0.9,
                           label=f"exposure mean ±{REQUIREMENT_RMS_ARCSEC:g} arcsec" if sign > 0 else None)
            half = max(REQUIREMENT_PTV_ARCSEC / 2, 1.15 * float(np.abs(finite - mean).max()))
            ax.set_ylim(mean - half, mean + half)
        p = tr["parameters"]
        where = f"dec {p['dec']:.2f} deg, ha {p['ha']:.3f} h" if p else ""
        ax.set_title(f"scenario {tr['scenario']} ({where}): {JUDGED} rms (about the exposure mean) {tr['rms']:.3g}, "
                     f"PtV {tr['ptv']:.3g}, mean {tr.get('mean', float('nan')):.3g} arcsec "
                     f"(campaign: rms {tr['campaign_rms']:.3g}, PtV {tr['campaign_ptv']:.3g} arcsec)"
                     + (f"\n{tr['flag_reason']}" if tr["flag_reason"] else ""), fontsize=8)
        ax.set_ylabel("error [arcsec]")
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("time from the exposure start [s]")
    fig.suptitle(f"{title}: the {len(traces)} worst scenarios (re-simulated with the trace recorded)", fontsize=10)
    fig.tight_layout()
    # below the panels: inside one it would hide the error it explains
    fig.legend(*axes[0, 0].get_legend_handles_labels(), loc="upper center", ncol=3, fontsize=7, frameon=False,
               bbox_to_anchor=(0.5, 0.0))
    return _save(fig, path)


# ------------------------------------------------------------------------------------------ index

def _fmt(v, fmt=".3g"):
    if v is None:
        return "-"
    if isinstance(v, float):
        return format(v, fmt)
    return html.escape(str(v))


def _pct(v, fmt=".1f") -> str:
    return _fmt(100 * v, fmt) if isinstance(v, (int, float)) and not isinstance(v, bool) else "-"


QUANTILES = ("p50", "p90", "p99", "max")


def _q(d: dict | None) -> str:
    return " / ".join(_fmt(d.get(k)) for k in QUANTILES) if d else "-"


def _table(header: list[str], rows: list[list[str]]) -> str:
    """An HTML table; the cells are already escaped / formatted."""
    head = "".join(f"<th>{html.escape(h)}</th>" for h in header)
    body = "\n".join("<tr>" + "".join(f"<td>{c}</td>" for c in row) + "</tr>" for row in rows)
    return f"<table><tr>{head}</tr>\n{body}</table>"


def _summary_rows(summary: dict) -> list[tuple[str, object]]:
    req = f"rms ≤ {REQUIREMENT_RMS_ARCSEC:g}, PtV ≤ {REQUIREMENT_PTV_ARCSEC:g} arcsec"
    rows = [
        ("campaign", summary.get("campaign")), ("description", summary.get("description")),
        ("configuration", summary.get("config")), ("seed", summary.get("seed")),
        ("scenarios", summary.get("n_scenarios")), ("simulated", summary.get("n_simulated")),
        ("flagged", f"{summary.get('n_flagged')} ("
                    + ", ".join(f"{k} {v}" for k, v in (summary.get("flag_counts") or {}).items() if v) + ")"),
        ("judged on", summary.get("judged_on", JUDGED_ON)),
        (f"passed ({JUDGED} {req}, unflagged)",
         f"{summary.get('n_pass')} = {_pct(summary.get('pass_fraction'))} %"),
        ("passed of the unflagged [%]", _pct(summary.get("pass_fraction_unflagged"))),
    ]
    if summary.get("pass_probability_sky") is not None:
        rows.append(("pass probability over the sky [%] (95 % interval)", _sky_probability(summary, bare=True)))
    rows += [
        (f"{JUDGED} rms about the exposure mean [arcsec] p50 / p90 / p99 / max", _q(summary.get(f"{RMS}_arcsec"))),
        (f"{JUDGED} PtV [arcsec] p50 / p90 / p99 / max", _q(summary.get(f"{PTV}_arcsec"))),
        (f"{JUDGED} mean (static offset, not judged) [arcsec] p50 / p90 / p99 / max",
         _q(summary.get(f"{MEAN}_arcsec"))),
        *((f"{body.replace('_', ' ')} rms about the exposure mean (not judged) [arcsec] p50 / p90 / p99 / max",
           _q(summary.get(f"{body}_rms_arcsec"))) for body in BODIES if body != JUDGED_ON),
        (f"requirement ratio max(rms / {REQUIREMENT_RMS_ARCSEC:g}, PtV / {REQUIREMENT_PTV_ARCSEC:g}) [1] "
         "p50 / p90 / p99 / max", _q(summary.get("requirement_ratio"))),
        ("encoder rms [arcsec] (the loop's own sensor; diagnostic, not judged) p50 / p90 / p99 / max",
         _q(summary.get("encoder_rms_arcsec"))),
        ("settle time after the slew [s] p50 / p90 / p99 / max", _q(summary.get("settle_time_s"))),
        ("peak torque [N m] p50 / p90 / p99 / max", _q(summary.get("peak_torque_nm"))),
        ("exposure / pre-roll [s]", f"{_fmt(summary.get('exposure_s'))} / {_fmt(summary.get('pre_roll_s'))}"),
        ("wall time [s]", _fmt(summary.get("wall_s"), ".1f")),
        ("scenario-steps/s", _fmt(summary.get("scenario_steps_per_s"))),
        ("version", " ".join(f"{k} {v}" for k, v in (summary.get("version") or {}).items())),
    ]
    dask = summary.get("dask")
    if dask:
        rows.insert(-1, ("Dask", f"{dask.get('workers')} worker(s) ({dask.get('scheduler')}); "
                                 f"{_fmt(dask.get('scenario_steps_per_s_wall'))} scenario-steps/s over the wall"))
    return rows


def _interval(ci) -> str:
    return f"{_pct(ci[0])}–{_pct(ci[1])}" if isinstance(ci, (list, tuple)) and len(ci) == 2 else "-"


def _sky_probability(summary: dict, bare: bool = False) -> str:
    p, ci = summary.get("pass_probability_sky"), summary.get("pass_probability_sky_ci95")
    text = f"{_pct(p)} % (95 % interval {_interval(ci)} %)"
    return text if bare else f"<p>pass probability over the sky: {text}</p>"


def _strata_section(summary: dict) -> str:
    strata = summary.get("strata") or []
    if not strata and summary.get("pass_probability_sky") is None:
        return ""
    rows = []
    for s in strata:
        worst = s.get("worst") or {}
        rms = s.get(f"{RMS}_arcsec") or {}
        rows.append([_fmt(s.get("name")), _fmt(s.get("n")), _fmt(s.get("n_simulated")), _fmt(s.get("weight")),
                     _pct(s.get("pass_fraction")),
                     _interval(s.get("ci95")), _fmt(rms.get("p50")), _fmt(rms.get("p99")),
                     _fmt(worst.get("scenario")), _fmt(worst.get("requirement_ratio"))])
    table = _table(["stratum", "scenarios [1]", "simulated [1]", "weight [1]", "pass fraction [%]",
                    "95 % interval [%]",
                    f"{JUDGED} rms p50 [arcsec]", f"{JUDGED} rms p99 [arcsec]", "worst scenario",
                    "its requirement ratio [1]"], rows) if rows else ""
    line = _sky_probability(summary) if summary.get("pass_probability_sky") is not None else ""
    return f"<h2>Strata</h2>{line}\n{table}"


def _budget_section(summary: dict) -> str:
    rms, ptv = summary.get("budget") or {}, summary.get("budget_ptv") or {}
    if not rms:
        return ""
    rows = [[html.escape(term.replace("_", " ")), *(_fmt((rms.get(term) or {}).get(k)) for k in QUANTILES),
             *(_fmt((ptv.get(term) or {}).get(k)) for k in QUANTILES)] for term in (*BUDGET_TERMS, *(
                 t for t in rms if t not in BUDGET_TERMS))]
    header = ["term", *(f"rms {k} [arcsec]" for k in QUANTILES), *(f"PtV {k} [arcsec]" for k in QUANTILES)]
    return ("<h2>Error budget</h2><p>Each term's rms about the exposure mean and its peak-to-valley over the "
            f"simulated scenarios. {JUDGED} = servo + graduation + support twist (as signals: their rms do not "
            "add); the cold deflection adds to the cold structure's error, the sensor noise only to the encoder's "
            "reading.</p>" + _table(header, rows))


def _margins_section(summary: dict) -> str:
    found = {k: v for k, v in (summary.get("margins") or {}).items() if v and v.get("n")}
    if not found:  # none searched (a spec without margin_worst / margin_regular)
        return ""
    parts = ["<h2>Margins</h2>"]
    nominal = summary.get("support_stiffness_nominal")
    for name, stats in found.items():
        label = name.replace("_", " ")
        unit, meaning = MARGIN_METRICS.get(name, ("?", ""))
        keys = [k for k in MARGIN_STATS if k in stats]
        header = ["searched [scenarios]", "inf [scenarios]", *(f"{k} [{unit}]" for k in keys)]
        row = [_fmt(stats.get("n")), _fmt(stats.get("n_inf")), *(_fmt(stats.get(k)) for k in keys)]
        extra = (f" Configured: {_fmt(float(nominal))} {unit}."
                 if name == "required_support_stiffness" and nominal else "")
        parts.append(f"<h3>{html.escape(label)}</h3><p>{html.escape(meaning)}.{html.escape(extra)}</p>"
                     + _table(header, [row]))
    return "\n".join(parts)


def _worst_section(summary: dict) -> str:
    def cell(w, key, fmt=".3g"):
        return _fmt(w.get(key), fmt)

    rows = [[_fmt(w.get("scenario")), cell(w, "requirement_ratio"), cell(w, f"{RMS}_arcsec"),
             cell(w, f"{PTV}_arcsec"), cell(w, f"{MEAN}_arcsec"), cell(w, "encoder_rms_arcsec"),
             _fmt((w.get("parameters") or {}).get("dec"), ".2f"), _fmt((w.get("parameters") or {}).get("ha"), ".3f"),
             cell(w, "min_zenith_distance_deg"), "yes" if w.get("passed") else "no",
             html.escape(w.get("flag_reason") or ", ".join(w.get("flags") or []))]
            for w in summary.get("worst") or []]
    return "<h2>The worst scenarios</h2>" + _table(
        ["scenario", "requirement ratio [1]", f"{JUDGED} rms [arcsec]", f"{JUDGED} PtV [arcsec]",
         f"{JUDGED} mean [arcsec]", "encoder rms [arcsec]", "dec [deg]", "ha [h]", "min zenith distance [deg]",
         "passed", "flags"], rows)


CAPTIONS = {
    HEATMAP: f"Worst {JUDGED} rms (about the exposure mean) over the friction draws, per declination × hour-angle "
             f"cell; flagged scenarios marked; cells where a simulated scenario fails (rms > "
             f"{REQUIREMENT_RMS_ARCSEC:g} or PtV > {REQUIREMENT_PTV_ARCSEC:g} arcsec, or flagged) outlined.",
    CDF: f"Distribution of the {JUDGED} rms about the exposure mean ({REQUIREMENT_RMS_ARCSEC:g} arcsec line) and "
         f"peak-to-valley ({REQUIREMENT_PTV_ARCSEC:g} arcsec line) over the simulated scenarios; dashed: the "
         f"{ENCODER_LABEL}.",
    ZENITH: f"{JUDGED.capitalize()} rms about the exposure mean against the smallest zenith distance of the track.",
    BUDGET: f"Error budget: each term's rms about the exposure mean (arcsec) for the worst simulated scenarios "
            f"(left; black: the {JUDGED} rms) and its median per sky region (right), with the "
            f"{REQUIREMENT_RMS_ARCSEC:g} arcsec line.",
    MARGINS: "Margins: the friction factor at which each searched scenario stops passing, over "
             "the sky (left; triangles: it still passes at the top of the bracket), and the support stiffness it "
             "needs against the smallest zenith distance (right; dashed: the configured stiffness).",
    TRACES: f"{JUDGED.capitalize()} error (preset track minus the {JUDGED} against the ground; thin grey: the "
            "encoder error) over time of the worst scenarios, re-simulated with the trace recorded, with the exposure "
            f"mean ±{REQUIREMENT_RMS_ARCSEC:g} arcsec lines.",
}


def index_html(summary: dict, pictures: dict[str, Path | None], path: Path) -> Path:
    table = "\n".join(f"<tr><th>{html.escape(k)}</th><td>{_fmt(v)}</td></tr>" for k, v in _summary_rows(summary))
    figs = "\n".join(f'<figure><img src="{html.escape(p.name)}" alt="{html.escape(name)}">'
                     f"<figcaption>{html.escape(CAPTIONS.get(name, ''))}</figcaption></figure>"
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
{_strata_section(summary)}
{_budget_section(summary)}
{_margins_section(summary)}
<h2>Pictures</h2>{figs}
{_worst_section(summary)}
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
        BUDGET: budget(ds, summary, out_dir / BUDGET, title),
        MARGINS: margins(ds, summary, out_dir / MARGINS, title),
    }
    k = min(max(int(traces), 0), MAX_TRACES)
    if k:
        spec = spec or spec_of(ds, out_dir)
        log(f"pictures: re-simulating the {k} worst scenarios with the trace recorded "
            f"({spec.pre_roll + spec.exposure:g} s each; a compilation of its own, ~10-30 s)")
        found = worst_traces(ds, spec, k)
        pictures[TRACES] = traces_picture(found, out_dir / TRACES, title, spec.pre_roll)
        for tr in found:
            log(f"pictures: scenario {tr['scenario']} re-simulated: {JUDGED} rms {tr['rms']:.4g} arcsec "
                f"(campaign {tr['campaign_rms']:.4g}), PtV {tr['ptv']:.4g} arcsec (campaign {tr['campaign_ptv']:.4g})")
    paths = [p for p in pictures.values() if p is not None]
    paths.append(index_html(summary, pictures, out_dir / INDEX))
    return paths
