"""Signal preparation for replaying measured runs (the published IDIM-LS protocol).

Inverse dynamic identification (Gautier; Janot, Gautier and Brunot 2019 for EMPS):
- the positions are low-passed by a 4th-order Butterworth filter run forwards and
  backwards (zero phase), 100 Hz by default;
- velocities and accelerations are 4th-order central differences of the filtered positions
  (`derivative`: the acceleration's gain is 1 to 3e-4 in the analysis band);
- the measured and predicted signals are decimated together ("parallel
  decimation"): the same zero-phase anti-alias filter (scipy.signal.decimate,
  Chebyshev I of order 8 at 0.8 x the new Nyquist) and one sample in q kept, so
  the residual lives in the band the rigid model can describe (40 Hz at 1 kHz, q = 10);
- the first and last `EDGE_S` seconds of each run are dropped after decimation: the
  filters' start-up and the one-sided differences at the ends are not data.

Sampling need not be uniform in the format; a run whose steps vary by more than
0.1 % is resampled here by linear interpolation onto its median step, and the
`Prepared.resampled` flag says so (the commands print it).
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np
import scipy.signal

CUTOFF_HZ = 100.0  # Butterworth cutoff on positions (IDIM-LS protocol)
TARGET_RATE_HZ = 100.0  # decimated rate: 1 kHz / 10, a 40 Hz analysis band
EDGE_S = 0.1  # s dropped at each end of a run after decimation
MIN_ANALYSED = 8  # decimated samples a run must keep after its edges
PADLEN = 28  # samples the zero-phase filters need at least (sosfiltfilt's default pad of the order-8 decimation filter + 1)


@dataclasses.dataclass
class Prepared:
    """One run, uniformly sampled, with filtered positions and their derivatives (float64 arrays)."""

    name: str
    t: np.ndarray  # s, uniform
    dt: float  # s
    theta: np.ndarray  # rad (m), band encoder, raw
    theta_f: np.ndarray  # filtered
    v: np.ndarray  # rad/s, central differences of theta_f
    a: np.ndarray  # rad/s^2
    tau: np.ndarray | None  # N m (N), measured motor torque, raw
    theta_motor: np.ndarray | None  # rad, motor shaft, raw
    vm: np.ndarray | None  # rad/s, motor shaft, filtered + differenced
    am: np.ndarray | None
    theta_ref: np.ndarray | None
    resampled: bool
    q: int  # decimation factor
    cutoff_hz: float

    @property
    def n(self) -> int:
        return len(self.t)


def lowpass(x: np.ndarray, dt: float, cutoff_hz: float) -> np.ndarray:
    """4th-order Butterworth, zero phase (filtfilt), at cutoff_hz (capped at 0.8 Nyquist).

    The run is extended at each end by its odd reflection over EDGE_S (at least 15 samples, filtfilt's
    default), so the filter's start-up has decayed where the data begin: with the default 15 samples at
    1 kHz the last 25 ms of a run at constant speed gave accelerations of +-4 rad/s^2, which the
    decimation filter spread into the analysed samples (a load-inertia-shaped torque residual there)."""
    nyq = 0.5 / dt
    wn = min(cutoff_hz / nyq, 0.8)
    b, a = scipy.signal.butter(4, wn)
    pad = max(3 * max(len(a), len(b)), int(np.ceil(EDGE_S / dt)))
    return scipy.signal.filtfilt(b, a, x, padlen=min(pad, len(x) - 1))


def derivative(x: np.ndarray, dt: float) -> np.ndarray:
    """d/dt by the 4th-order central difference (-x[n+2] + 8 x[n+1] - 8 x[n-1] + x[n-2]) / 12 dt;
    np.gradient's (edge_order 2) at the two samples of each end: one-sided at the ends, central beside them.

    The torque balance compares the model's J a with the measured torque, which is not differentiated:
    a differentiator's gain below 1 in the band biases the fitted inertia low by as much. The 2nd-order
    central difference has the gain sin(w h)/(w h): applied twice, -0.8 % at 5 Hz sampled at 200 Hz and
    -2 % at 40 Hz sampled at 1 kHz. The 4th-order gain, (8 sin(w h) - sin(2 w h)) / (6 w h), is
    1 - (w h)^4 / 30: applied twice, -4e-5 and -2.6e-4 there. (On the demo's noise-free 1 kHz runs, whose accelerations lie
    below a few Hz, both give the inertia within 0.05 %: 324.84 and 324.78 against 325 kg m^2.)"""
    x = np.asarray(x, dtype=float)
    if x.size < 5:
        return np.gradient(x, dt) if x.size > 1 else np.zeros_like(x)
    d = np.gradient(x, dt, edge_order=2)
    d[2:-2] = (x[:-4] - 8.0 * x[1:-3] + 8.0 * x[3:-1] - x[4:]) / (12.0 * dt)
    return d


def decimation_factor(dt: float, target_rate_hz: float = TARGET_RATE_HZ) -> int:
    return max(1, int(round(1.0 / (dt * target_rate_hz))))


@functools.lru_cache(maxsize=32)
def _decimation_sos(f: int) -> np.ndarray:
    """scipy.signal.decimate's anti-alias filter for factor f (Chebyshev I, order 8, 0.05 dB, 0.8/f),
    designed once (the design took half the time of a decimation)."""
    return scipy.signal.cheby1(8, 0.05, 0.8 / f, output="sos")


def decimate(x: np.ndarray, q: int, axis: int = 0) -> np.ndarray:
    """Parallel decimation along `axis` (zero-phase Chebyshev anti-alias filter), q = 1: unchanged.
    The same numbers as scipy.signal.decimate(x, f, axis=axis, zero_phase=True) stage by stage. (Many
    signals at once, e.g. a Jacobian's columns: rows of a C-ordered array along axis -1 filter several
    times faster than columns along axis 0.)"""
    if q <= 1:
        return np.asarray(x, dtype=float)
    x = np.asarray(x, dtype=float)
    out = x
    remaining = q
    # scipy recommends factors <= 13 per stage.
    while remaining > 1:
        f = next(f for f in range(min(remaining, 13), 1, -1) if remaining % f == 0)
        filtered = scipy.signal.sosfiltfilt(_decimation_sos(f), out, axis=axis)
        out = filtered[(slice(None),) * (axis % filtered.ndim) + (slice(None, None, f),)]
        remaining //= f
    return out


def edge_samples(dt: float, q: int, edge_s: float = EDGE_S) -> int:
    return max(1, int(np.ceil(edge_s / (dt * q))))


def check_length(t, name: str, target_rate_hz: float = TARGET_RATE_HZ) -> None:
    """A MeasurementError if the run at times `t` is too short to analyse (the decimation's filters and
    edges); the commands call it while reading the runs, before any work."""
    t = np.asarray(t, dtype=float)
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 1.0
    q = decimation_factor(dt, target_rate_hz)
    need = max(PADLEN, q * (2 * edge_samples(dt, q) + MIN_ANALYSED))  # decimated: the edges dropped, MIN_ANALYSED left
    if len(t) < need:
        from ..measurement import MeasurementError

        raise MeasurementError(f"{name}: {len(t)} samples ({t[-1] - t[0]:.3g} s at {1 / dt:.4g} Hz) are too few to "
                               f"analyse: the {target_rate_hz:g} Hz decimation and its {EDGE_S:g} s edges need at "
                               f"least {need} ({need * dt:.3g} s); record a longer run")


def prepare(run, name: str | None = None, cutoff_hz: float = CUTOFF_HZ,
            target_rate_hz: float = TARGET_RATE_HZ) -> Prepared:
    """Uniform sampling, filtered positions, central-difference velocities and accelerations."""
    t = np.asarray(run["t"], dtype=float)
    steps = np.diff(t)
    dt = float(np.median(steps)) if len(steps) else 1.0
    resampled = bool(len(steps) and np.max(np.abs(steps - dt)) > 1e-3 * dt)
    cols = {k: np.asarray(run[k], dtype=float) for k in ("theta", "tau_motor", "theta_motor", "theta_ref") if k in run}
    if resampled:
        tu = t[0] + dt * np.arange(int(np.floor((t[-1] - t[0]) / dt)) + 1)
        cols = {k: np.interp(tu, t, v) for k, v in cols.items()}
        t = tu

    def derivatives(x):
        xf = lowpass(x, dt, cutoff_hz)
        v = derivative(xf, dt)
        return xf, v, derivative(v, dt)

    check_length(t, name or str(getattr(run, "path", "run")), target_rate_hz)
    theta_f, v, a = derivatives(cols["theta"])
    vm = am = None
    if "theta_motor" in cols:
        _, vm, am = derivatives(cols["theta_motor"])
    return Prepared(name=name or str(getattr(run, "path", "run")), t=t, dt=dt, theta=cols["theta"], theta_f=theta_f,
                    v=v, a=a, tau=cols.get("tau_motor"), theta_motor=cols.get("theta_motor"), vm=vm, am=am,
                    theta_ref=cols.get("theta_ref"), resampled=resampled, q=decimation_factor(dt, target_rate_hz),
                    cutoff_hz=cutoff_hz)


def noise_floor(residual: np.ndarray, dt: float) -> float:
    """Noise-floor estimate of a (decimated) residual: its white part, rms.

    The median of the Welch power spectral density over the upper part of the band
    (0.2 to 0.7 of the decimated Nyquist frequency), taken as a flat level over the
    whole band. A missing effect puts lines or a low-frequency hump into the residual;
    the median over many bins ignores both, so the floor is what no model of the
    plant could explain (sensor noise, unmodelled fast dynamics at that level)."""
    r = np.asarray(residual, dtype=float)
    if r.size < 16:
        return float(np.std(r))
    nper = int(min(256, max(16, r.size // 8)))
    f, p = scipy.signal.welch(r - r.mean(), fs=1.0 / dt, nperseg=nper, detrend="constant")
    nyq = 0.5 / dt
    band = (f >= 0.2 * nyq) & (f <= 0.7 * nyq)
    if not band.any():
        return float(np.std(r))
    # For Welch averages of many segments the distribution is close to normal: median ~ mean.
    return float(np.sqrt(np.median(p[band]) * nyq))


def effective_samples(residual: np.ndarray, max_lag: int = 200) -> float:
    """n / (1 + 2 sum rho_k): the number of independent samples in a correlated residual
    (integrated autocorrelation time, the sum cut at the first negative rho)."""
    r = np.asarray(residual, dtype=float) - np.mean(residual)
    n = r.size
    if n < 4 or not np.any(r):
        return float(n)
    spec = np.fft.rfft(r, 2 * n)
    acf = np.fft.irfft(spec * np.conj(spec))[: min(max_lag, n - 1) + 1]
    acf = acf / acf[0]
    tau = 1.0
    for rho in acf[1:]:
        if rho <= 0:
            break
        tau += 2 * rho
    return float(n / tau)
