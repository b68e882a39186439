"""Where the model fails: a channel's residual against time, bearing angle, velocity,
direction of motion and the neighbourhood of reversals; its spectrum in time and in
angle; the worst segments (the residual cut where its level or variance changes,
`jaxsim.diagnosis.segments`, ranked by excess over the noise floor).

All views work on the decimated residual samples of `Replay` (and the tracking
channel's), with the filtered angle, velocity and acceleration at the same samples.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import scipy.signal
import scipy.stats

from .segments import segment
from .signals import noise_floor

N_WORST = 8
MIN_EXCESS = 1.25  # rms over the floor a segment needs to count as above it (the floor is an estimate)
SIGNIFICANCE = 1e-3  # false-alarm probability of a segment at the floor being called above it
REVERSAL_WINDOW_S = 0.5  # s either side of a velocity sign change


@dataclasses.dataclass
class ChannelSamples:
    """One channel of one run on the decimated samples."""

    run: str
    channel: str
    t: np.ndarray
    theta: np.ndarray
    v: np.ndarray
    residual: np.ndarray
    dt: float
    a: np.ndarray | None = None  # rad/s^2 (m/s^2), acceleration


def near_reversal(t: np.ndarray, v: np.ndarray, window: float = REVERSAL_WINDOW_S) -> np.ndarray:
    """True within `window` s of a change of the sign of the velocity (ignoring |v| in the noise)."""
    thresh = 0.02 * np.max(np.abs(v)) if v.size else 0.0
    s = np.sign(np.where(np.abs(v) > thresh, v, 0.0))
    last, changes = 0.0, []
    for k, sk in enumerate(s):
        if sk != 0:
            if last != 0 and sk != last:
                changes.append(t[k])
            last = sk
    mask = np.zeros(t.size, bool)
    for tc in changes:
        mask |= np.abs(t - tc) <= window
    return mask


def binned_rms(x: np.ndarray, r: np.ndarray, bins: int = 24) -> dict:
    if x.size == 0 or np.ptp(x) == 0:
        return {"centers": [float(np.mean(x)) if x.size else 0.0], "rms": [float(np.sqrt(np.mean(r**2)))]}
    edges = np.linspace(x.min(), x.max(), bins + 1)
    k = np.clip(np.digitize(x, edges) - 1, 0, bins - 1)
    centers, rms, mean = [], [], []
    for b in range(bins):
        sel = k == b
        if sel.any():
            centers.append(float(0.5 * (edges[b] + edges[b + 1])))
            rms.append(float(np.sqrt(np.mean(r[sel] ** 2))))
            mean.append(float(np.mean(r[sel])))
    return {"centers": centers, "rms": rms, "mean": mean}


def angle_spectrum(theta: np.ndarray, r: np.ndarray, period: float = 2 * np.pi) -> tuple[np.ndarray, np.ndarray]:
    """Amplitude spectrum of r against angle (cycles per `period`), from monotonic stretches covering
    at least a quarter period, resampled on a uniform angle grid."""
    dtheta = np.diff(theta)
    if theta.size < 16:
        return np.zeros(0), np.zeros(0)
    direction = np.sign(dtheta)
    runs, start = [], 0
    for k in range(1, direction.size + 1):
        if k == direction.size or direction[k] != direction[start]:
            if abs(theta[k] - theta[start]) >= period / 4:
                runs.append((start, k + 1))
            start = k
    if not runs:
        return np.zeros(0), np.zeros(0)
    i0, i1 = max(runs, key=lambda ab: abs(theta[ab[1] - 1] - theta[ab[0]]))
    th, rr = theta[i0:i1], r[i0:i1]
    order = np.argsort(th)
    th, rr = th[order], rr[order]
    n = 1 << int(np.ceil(np.log2(max(th.size, 16))))
    grid = np.linspace(th[0], th[-1], n)
    y = np.interp(grid, th, rr)
    y = y - y.mean()
    span = th[-1] - th[0]
    amp = 2 * np.abs(np.fft.rfft(y * np.hanning(n))) / (0.5 * n)
    cycles = np.fft.rfftfreq(n, d=span / n) * period
    return cycles, amp


def time_spectrum(r: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    nper = int(min(512, max(16, r.size // 4)))
    if r.size < 16:
        return np.zeros(0), np.zeros(0)
    return scipy.signal.welch(r - r.mean(), fs=1.0 / dt, nperseg=nper)


def _segment_record(s: ChannelSamples, sl: slice, floor: float, tau: float) -> dict:
    r = s.residual[sl]
    m = r.size
    rms = float(np.sqrt(np.mean(r**2)))
    excess = rms / floor if floor > 0 else float("inf")
    # chi-square of the segment's energy against the floor's, in effective samples
    m_eff = max(1.0, m / tau)
    significant = bool(excess >= MIN_EXCESS and m_eff * excess**2 > scipy.stats.chi2.ppf(1 - SIGNIFICANCE, m_eff))
    half = 0.5 * s.dt
    acc = s.a[sl] if s.a is not None else None
    return {"run": s.run, "channel": s.channel,
            "t_start": float(max(s.t[sl.start] - half, s.t[0])), "t_end": float(min(s.t[sl.stop - 1] + half, s.t[-1])),
            "rms": rms, "mean": float(np.mean(r)), "noise_floor": float(floor), "excess_over_floor": float(excess),
            "significant": significant,
            "angle_range": [float(np.min(s.theta[sl])), float(np.max(s.theta[sl]))],
            "velocity_range": [float(np.min(s.v[sl])), float(np.max(s.v[sl]))],
            "acceleration_range": [float(np.min(acc)), float(np.max(acc))] if acc is not None else None}


def channel_segments(s: ChannelSamples, floor: float | None = None) -> list[dict]:
    """Every segment of one run's residual on one channel (`segments.segment`: change points of its
    level and variance), in time order, each with its rms, its excess over the run's noise floor and
    whether that excess is significant (see `worst_segments`)."""
    if s.residual.size == 0:
        return []
    floor = noise_floor(s.residual, s.dt) if floor is None else float(floor)
    seg = segment(s.residual, s.dt, floor)
    return [_segment_record(s, sl, seg.floor, seg.tau) for sl in seg.slices]


def worst_segments(samples: list[ChannelSamples], n: int = N_WORST,
                   floors: list[float] | None = None) -> list[dict]:
    """The n segments most above the noise floor, over every run and channel.

    Each run's residual on each channel is cut where its level or variance changes
    (`jaxsim.diagnosis.segments`); a segment's excess is its rms over the noise floor of that run's
    residual (`signals.noise_floor`, or `floors[i]` for samples[i]), a ratio, so channels of
    different units compete. Ranking: the segments whose excess is significant first (rms at least
    `MIN_EXCESS` x the floor, and its energy above the floor's at `SIGNIFICANCE` by a chi-square in
    the segment's effective samples, the length over the residual's integrated autocorrelation time),
    by excess, largest first; then the others by excess. Each is named by run, channel, times
    (the segment covers its samples' intervals, t_start to t_end in s), rms, mean, floor, excess and
    significance, and the ranges of angle, velocity and acceleration over it."""
    segs = []
    for i, s in enumerate(samples):
        segs.extend(channel_segments(s, None if floors is None else floors[i]))
    segs.sort(key=lambda d: (not d["significant"], -d["excess_over_floor"]))
    return segs[:n]


def channel_views(samples: list[ChannelSamples], axis: str) -> dict:
    """The where-it-fails views of one channel over its runs (for the table and the plots)."""
    t = np.concatenate([s.t for s in samples])
    th = np.concatenate([s.theta for s in samples])
    v = np.concatenate([s.v for s in samples])
    r = np.concatenate([s.residual for s in samples])
    rev = np.concatenate([near_reversal(s.t, s.v) for s in samples])

    def rms(mask):
        return float(np.sqrt(np.mean(r[mask] ** 2))) if mask.any() else None

    angle = np.mod(th, 2 * np.pi) if axis == "rotary" else th
    return {
        "against_time": binned_rms(t, r),
        "against_angle": binned_rms(angle, r),
        "against_velocity": binned_rms(v, r),
        "by_direction": {"positive": rms(v > 0), "negative": rms(v < 0),
                         "mean_positive": float(np.mean(r[v > 0])) if (v > 0).any() else None,
                         "mean_negative": float(np.mean(r[v < 0])) if (v < 0).any() else None},
        "near_reversals": {"rms_near": rms(rev), "rms_elsewhere": rms(~rev), "fraction_near": float(rev.mean())},
    }
