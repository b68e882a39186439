"""What a residual looks like, when no library effect explains it: its signature.

A residual left above its noise floor is regressed, one group of generic terms at a time, on
what it could follow (least squares on the decimated samples; each group alone, so the shares
need not sum to one):

    angle_periodic   cos k theta, sin k theta, k = 1..ANGLE_HARMONICS     (rotary axes)
    angle_trend      Legendre P0..P3 of the absolute angle (position)     (spring-like, non-periodic)
    velocity_odd     v, v^3 (scaled)                                      (damping-like)
    velocity_even    |v|, v^2                                             (the same sign both ways)
    velocity_sign    tanh(v / v_s)                                        (a constant level against the motion)
    acceleration     a                                                    (inertia-like)
    offset           a constant
    time_trend       Legendre P1, P2 of time, per run                     (drift within a run)
    time_lines       cos, sin 2 pi f t at the residual's spectral lines, per run
    direction        sign(v) x (1, the angle harmonics) (rotary) or sign(v) x P0..P3 (linear)
                                                                          (changes with the direction at one angle)
    direction_time   sign(v) x Legendre P0..P2 of time, per run           (a friction-like level drifting in time)
    repeatability    the residual binned by angle, fitted on half the runs, tested on the others
                     (cross-validated: is it the same at the same angle?)

A group's *share* is the fraction of the excess energy (RSS - n floor^2) it explains, clipped
to [0, 1]. Every group but the base-like ones (velocity sign and odd, acceleration, offset) is
fitted with the base-like columns beside it, and its share is of the excess those leave: the base
refit has absorbed part of any missing effect. Its *score* is the BIC gain of its columns with the
effective sample count, on the scale of a library candidate's (`fitting.bic_score`).
`Analysis.diagnose` names a library effect only when its score on its channel beats the best
generic group's (`workflow.GENERIC_MARGIN`): an effect outside the library is then described
here, not blamed on a library effect that mimics part of it. A channel left above its floor is
reported as `unexplained`, with its signature and a one-sentence `hint`.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import scipy.signal

ANGLE_HARMONICS = 8  # per-revolution harmonics of the angle_periodic and direction groups
TREND_DEGREE = 3  # Legendre degree of angle_trend
MAX_LINES = 4  # spectral lines tried in time_lines
LINE_FACTOR = 20.0  # a line stands this many times above the spectrum's median
SIGN_WIDTH = 5e-3  # the sign's smoothing, a fraction of the largest |v| (1.5e-3 rad/s on the demo's 0.3 rad/s runs)
HINT_SHARE_TOLERANCE = 0.03  # the hint names the simplest group explaining this close to the most
REPEAT_BINS = 256  # angle bins of the repeatability test (fewer where the samples are few)
PARAMETRIC = ("angle_periodic", "angle_trend", "velocity_odd", "velocity_even", "velocity_sign", "acceleration",
              "offset", "time_trend", "time_lines", "direction", "direction_time")
BASE_LIKE = ("velocity_sign", "velocity_odd", "acceleration")  # what the base refit (Fc, Fv, inertia) can still move


@dataclasses.dataclass
class RunResidual:
    """One run of one channel on the decimated samples: what the residual may follow."""

    t: np.ndarray  # s
    theta: np.ndarray  # rad (m), bearing
    v: np.ndarray  # rad/s (m/s)
    a: np.ndarray  # rad/s^2 (m/s^2)
    residual: np.ndarray
    dt: float  # s, decimated step


def _legendre(x: np.ndarray, lo: float, hi: float, degrees) -> list[np.ndarray]:
    u = 2 * (x - lo) / (hi - lo) - 1 if hi > lo else np.zeros_like(x)
    return [np.polynomial.legendre.Legendre.basis(d)(u) for d in degrees]


def _direction(v: np.ndarray, vmax: float) -> np.ndarray:
    """sign(v), smoothed over SIGN_WIDTH x the largest speed (the filtered velocity crosses zero through noise)."""
    return np.tanh(v / (SIGN_WIDTH * vmax))


def _harmonics(theta: np.ndarray, k_max: int) -> list[np.ndarray]:
    return [f(k * theta) for k in range(1, k_max + 1) for f in (np.cos, np.sin)]


def spectral_lines(runs: list[RunResidual], max_lines: int = MAX_LINES) -> list[float]:
    """Frequencies (Hz) of lines standing LINE_FACTOR above the median of the runs' mean spectrum,
    strongest first, at least two bins apart; 0 Hz and the lowest bins (trends) excluded."""
    usable = [r for r in runs if r.residual.size >= 64]
    if not usable:
        return []
    dt = usable[0].dt
    nper = int(min(1024, min(r.residual.size for r in usable)))
    specs = []
    for r in usable:
        f, p = scipy.signal.welch(r.residual - r.residual.mean(), fs=1.0 / r.dt, nperseg=nper)
        specs.append(np.interp(np.fft.rfftfreq(nper, dt), f, p))
    f = np.fft.rfftfreq(nper, dt)
    p = np.mean(specs, axis=0)
    floor = np.median(p[1:]) if p.size > 2 else 0.0
    order = np.argsort(p)[::-1]
    bins: list[int] = []
    hz: list[float] = []
    for i in order:
        if p[i] < LINE_FACTOR * floor or len(bins) >= max_lines:
            break
        if i < 3 or i >= p.size - 1 or any(abs(i - j) <= 2 for j in bins):
            continue
        # The peak refined by a parabola through the log spectrum at three bins.
        a, b, c = (np.log(p[j] + 1e-300) for j in (i - 1, i, i + 1))
        den = a - 2 * b + c
        shift = 0.5 * (a - c) / den if den != 0 else 0.0
        bins.append(int(i))
        hz.append(float((i + shift) * (f[1] - f[0])))
    return hz


def _columns(group: str, runs: list[RunResidual], axis: str, lines_hz: list[float]) -> list[np.ndarray]:
    """The group's design columns over the concatenated runs (empty: the group does not apply)."""
    th = np.concatenate([r.theta for r in runs])
    v = np.concatenate([r.v for r in runs])
    a = np.concatenate([r.a for r in runs])
    vmax = float(np.max(np.abs(v))) if v.size else 0.0
    amax = float(np.max(np.abs(a))) if a.size else 0.0
    rotary = axis == "rotary"

    def per_run(make):
        cols = []
        bounds = np.cumsum([0] + [r.residual.size for r in runs])
        for i, r in enumerate(runs):
            for c in make(r):
                full = np.zeros(bounds[-1])
                full[bounds[i]:bounds[i + 1]] = c
                cols.append(full)
        return cols

    if group == "angle_periodic":
        return _harmonics(th, ANGLE_HARMONICS) if rotary else []
    if group == "angle_trend":  # with its constant: a spring about an angle other than the range's middle
        return _legendre(th, th.min(), th.max(), range(TREND_DEGREE + 1)) if np.ptp(th) > 0 else []
    if vmax == 0:
        if group.startswith("velocity") or group == "direction":
            return []
    if group == "velocity_odd":
        return [v / vmax, (v / vmax) ** 3]
    if group == "velocity_even":
        return [np.abs(v) / vmax, (v / vmax) ** 2]
    if group == "velocity_sign":
        return [_direction(v, vmax)]
    if group == "acceleration":
        return [a / amax] if amax > 0 else []
    if group == "offset":
        return [np.ones_like(v)]
    if group == "time_trend":
        return per_run(lambda r: _legendre(r.t, r.t[0], r.t[-1], (1, 2)) if r.t.size > 3 else [])
    if group == "time_lines":
        return per_run(lambda r: [f(2 * np.pi * hz * r.t) for hz in lines_hz for f in (np.cos, np.sin)])
    if group == "direction_time":  # a friction-like level drifting within each run
        return per_run(lambda r: [_direction(r.v, vmax) * c for c in _legendre(r.t, r.t[0], r.t[-1], (0, 1, 2))]
                       if r.t.size > 3 else [])
    if group == "direction":
        sign = _direction(v, vmax)
        base = [np.ones_like(th)] + (_harmonics(th, ANGLE_HARMONICS) if rotary
                                     else _legendre(th, th.min(), th.max(), range(1, TREND_DEGREE + 1)))
        return [sign * c for c in base]
    raise ValueError(f"unknown signature group {group!r}")


def _rss_fit(cols: list[np.ndarray], r: np.ndarray) -> tuple[float, int]:
    """(RSS after least squares on the columns, rank)."""
    X = np.column_stack(cols)
    scale = np.sqrt(np.mean(X**2, axis=0))
    X = X[:, scale > 0] / scale[scale > 0]
    coef, _, rank, _ = np.linalg.lstsq(X, r, rcond=1e-10)
    e = r - X @ coef
    return float(e @ e), int(rank)


def _repeatability_share(runs: list[RunResidual], axis: str, floor_energy: float) -> float | None:
    """The share of the excess that the other half of the data predicts at the same angle.

    The residual's mean in bins of the angle (and, apart, of angle and direction: friction changes sign)
    is taken from one half (the runs split by parity; one run: its two halves in time) and evaluated on the
    other half where the bin was seen (at least a quarter of the samples). Bins of the absolute angle and,
    on a rotary axis, of the angle modulo a turn (a spring and a periodic load are both repeatable); the
    larger share. None: no half of the data passes where the other does (runs that each start at the same
    angle and leave it in opposite directions), so repeatability cannot be told."""
    if len(runs) >= 2:
        fold = np.concatenate([np.full(r.residual.size, i % 2) for i, r in enumerate(runs)])
    else:
        n = runs[0].residual.size
        fold = (np.arange(n) >= n // 2).astype(int)
    th = np.concatenate([r.theta for r in runs])
    v = np.concatenate([r.v for r in runs])
    r = np.concatenate([r.residual for r in runs])
    n_bins = int(max(8, min(REPEAT_BINS, r.size // 40)))
    floor_per_sample = floor_energy / max(r.size, 1)
    best = None
    views = [(th, float(th.min()), float(th.max()))] + ([(np.mod(th, 2 * np.pi), 0.0, 2 * np.pi)] if axis == "rotary"
                                                        else [])
    for (x, lo, hi), by_direction in ((view, d) for view in views for d in (False, True)):
        k = np.clip(((x - lo) / max(hi - lo, 1e-300) * n_bins).astype(int), 0, n_bins - 1) * 2
        if by_direction:
            k = k + (v < 0)
        pred = np.zeros_like(r)
        seen = np.zeros(r.size, bool)
        for f in (0, 1):
            train, test = fold != f, fold == f
            c = np.bincount(k[train], None, 2 * n_bins)
            mean = np.bincount(k[train], r[train], 2 * n_bins) / np.maximum(c, 1)
            pred[test] = mean[k[test]]
            seen[test] = c[k[test]] > 0
        if seen.sum() < max(16, r.size // 4):  # too little of the data seen twice to tell
            continue
        rs, es = r[seen], (r - pred)[seen]
        excess = float(rs @ rs) - floor_per_sample * seen.sum()
        share = float(np.clip((rs @ rs - es @ es) / excess, 0.0, 1.0)) if excess > 0 else 0.0
        best = share if best is None else max(best, share)
    return best


def signature(runs: list[RunResidual], axis: str, floor_energy: float, n_eff: float) -> dict:
    """{'shares': {group: share}, 'scores': {group: BIC gain}, 'lines_hz': [...], 'excess_fraction'}
    of one channel's residual over its runs."""
    r = np.concatenate([x.residual for x in runs])
    rss0 = float(r @ r)
    excess = max(rss0 - floor_energy, 0.0)
    lines = spectral_lines(runs)
    shares, scores, columns = {}, {}, {}
    log_n = np.log(max(n_eff, 2.0))
    # The base's own terms (a friction level against the motion, viscous, inertia) fitted beside every other group,
    # as a library candidate is fitted with the base beside it: the base refit has absorbed part of a missing
    # effect (a spring's mean over each direction), and a group is judged on what it adds to the base.
    nuisance = [c for g in BASE_LIKE for c in _columns(g, runs, axis, lines)]
    rss_base, _ = _rss_fit(nuisance, r) if nuisance else (rss0, 0)
    excess_base = max(rss_base - floor_energy, 0.0)
    for g in PARAMETRIC:
        cols = _columns(g, runs, axis, lines)
        if not cols:
            continue
        if g in BASE_LIKE or g == "offset":
            rss, k = _rss_fit(cols, r)
            shares[g] = float(np.clip((rss0 - rss) / excess, 0.0, 1.0)) if excess > 0 else 0.0
        else:
            rss, k = _rss_fit(cols + nuisance, r)
            shares[g] = float(np.clip((rss_base - rss) / excess_base, 0.0, 1.0)) if excess_base > 0 else 0.0
        scores[g] = float(-(n_eff * np.log(max(rss, 1e-300) / max(rss0, 1e-300)) + k * log_n))
        columns[g] = len(cols)
    shares["repeatability"] = _repeatability_share(runs, axis, floor_energy) if excess > 0 else 0.0
    return {"shares": shares, "scores": scores, "columns": columns, "lines_hz": lines,
            "excess_fraction": float(excess / rss0) if rss0 > 0 else 0.0}


def best_generic(sig: dict) -> tuple[str | None, float]:
    """(group, score) of the best-scoring parametric group."""
    if not sig["scores"]:
        return None, -np.inf
    g = max(sig["scores"], key=sig["scores"].get)
    return g, sig["scores"][g]


# The hints of the groups whose sentence needs only the channel and the axis's word for the angle.
_HINTS = {
    "velocity_sign": "a constant {what} against the motion: a friction level the model has wrong",
    "velocity_odd": "a {what} growing with velocity and changing sign with it: damping the model lacks",
    "velocity_even": "a {what} of one sign in both directions, growing with speed: a load or a scale error, not friction",
    "acceleration": "a {what} proportional to the acceleration: an inertia the model has wrong",
    "offset": "a constant {what} offset in every run: a sensor bias or a static load",
    "direction_time": ("a {what} that changes sign with the direction of motion and drifts with time within each run: "
                       "a drag that follows a temperature or a warming lubricant"),
    "time_trend": ("a {what} that drifts with time within each run, not with {angle} or velocity: a temperature or a "
                   "slowly changing load"),
}
_WHAT = {"torque": "torque", "kinematic": "motor-against-bearing angle", "tracking": "tracking error"}


def hint(channel: str, sig: dict, axis: str) -> str:
    """One plain sentence from the signature: what the residual follows, and what that suggests."""
    s = sig["shares"]
    what = _WHAT.get(channel, channel)
    angle = "angle" if axis == "rotary" else "position"
    # The largest share leads (at least 30 %), ties within HINT_SHARE_TOLERANCE to the group with the fewest columns
    # (a friction level explains as much as the direction x angle harmonics that contain it). Not the score: on a
    # smooth residual the effective sample count is small and the score then favours the group with fewest
    # columns even where it explains much less (a drift in time that also shows in runs that barely move).
    columns = sig.get("columns", {})
    best_share = max((s[g] for g in PARAMETRIC if g in s), default=0.0)
    ranked = sorted((g for g in PARAMETRIC if g in s and s[g] >= max(0.3, best_share - HINT_SHARE_TOLERANCE)),
                    key=lambda g: (columns.get(g, 0), -s[g]))
    if not ranked:
        most = max((g for g in PARAMETRIC if g in s), key=lambda g: s[g], default=None)
        return (f"a {what} error that follows none of {angle}, velocity, acceleration or time "
                f"(most: {most or 'none'}, {100 * s.get(most, 0.0):.0f} % of the excess): "
                "short events or broadband; see compare's worst segments")
    top = ranked[0]
    # Does it change with the direction of motion at the same angle? direction beats its direction-blind twin.
    blind = s.get("angle_periodic" if axis == "rotary" else "angle_trend", 0.0)
    both_ways = s.get("direction", 0.0) <= blind + 0.1
    repeat = s.get("repeatability")
    repeat_text = ("repeatability not testable: no two runs pass the same angle" if repeat is None else
                   "repeatable at the same angle" if repeat >= 0.5 else "not repeatable at the same angle")
    if top == "angle_trend":
        return (f"a {what} that grows with {angle} (not periodic), "
                + ("the same in both directions: spring-like (a cable wrap, an unbalance over a short arc), "
                   if both_ways else "different in the two directions: hysteresis over the stroke, ")
                + "not in the library")
    if top == "angle_periodic":
        return (f"a {what} periodic in the bearing angle, the same in both directions ({repeat_text}): an unbalance "
                "or a position-dependent load, not friction (friction changes sign with the direction)")
    if top == "direction":
        return (f"a {what} that changes sign with the direction of motion and varies with {angle} ({repeat_text}): "
                "friction that depends on the position")
    if top in _HINTS:
        return _HINTS[top].format(what=what, angle=angle)
    if top == "time_lines":
        lines = ", ".join(f"{f:.3g}" for f in sig["lines_hz"])
        return f"a {what} with spectral lines at {lines} Hz not tied to the {angle}: a vibration or an electrical disturbance"
    return f"a {what} error following {top}"
