"""Where the model fails: a channel's residual against time, bearing angle, velocity,
direction of motion and the neighbourhood of reversals; its spectrum in time and in
angle; the worst segments.

All views work on the decimated residual samples of `Replay` (and the tracking
channel's), with the filtered angle and velocity at the same samples.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import scipy.signal

SEGMENT_S = 1.0  # s, length of the segments ranked by rms
N_WORST = 5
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


def worst_segments(samples: list[ChannelSamples], n: int = N_WORST, length_s: float = SEGMENT_S) -> list[dict]:
    """The n non-overlapping segments of `length_s` with the largest rms residual relative to the
    channel's overall rms (so channels of different units compete), named by run, channel, times,
    angle and velocity ranges."""
    by_channel: dict[str, float] = {}
    for s in samples:
        by_channel.setdefault(s.channel, 0.0)
        by_channel[s.channel] += float(np.sum(s.residual**2))
    counts = {ch: sum(s.residual.size for s in samples if s.channel == ch) for ch in by_channel}
    overall = {ch: np.sqrt(by_channel[ch] / max(counts[ch], 1)) for ch in by_channel}
    segs = []
    for s in samples:
        m = max(2, int(round(length_s / s.dt)))
        for i0 in range(0, max(1, s.residual.size - m + 1), m):
            sl = slice(i0, min(i0 + m, s.residual.size))
            rms = float(np.sqrt(np.mean(s.residual[sl] ** 2)))
            segs.append((rms / max(overall[s.channel], 1e-300), s, sl, rms))
    segs.sort(key=lambda z: -z[0])
    out = []
    for _, s, sl, rms in segs[:n]:
        out.append({"run": s.run, "channel": s.channel, "t_start": float(s.t[sl][0]), "t_end": float(s.t[sl][-1]),
                    "rms": rms, "angle_range": [float(np.min(s.theta[sl])), float(np.max(s.theta[sl]))],
                    "velocity_range": [float(np.min(s.v[sl])), float(np.max(s.v[sl]))]})
    return out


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
