"""Change-point segmentation of a residual by its level (mean) and variance.

The residual r[0:n] (one run, one channel, on the decimated samples) is cut into segments of
constant mean and variance by minimising the penalised Gaussian cost

    sum over segments of C(a, b) / tau  +  beta * (number of segments),
    C(a, b) = m (log v' + v / v'),  m = b - a,  v = the segment's variance,  v' = max(v, floor^2)

(-2 log-likelihood of a Gaussian with its own mean and a variance no smaller than the noise floor's:
no segment is credited for being quieter than what no model can explain, and a segment of one or
two samples has a finite cost).

Correlation. The residual of a missing effect is correlated, not white: the likelihood of n
correlated samples counts each independent sample about tau times (tau the integrated
autocorrelation time, `signals.effective_samples`), so a stationary but correlated residual (a
periodic residual of a missing angle-periodic friction) would be chopped into hundreds of pieces.
The costs are therefore counted in effective samples (divided by tau) and the penalty is BIC's in
effective samples, beta = 3 log(n / tau) (a mean, a variance and a change point per segment).
The autocorrelation is summed over lags up to `MAX_LAG_S` (2 s): correlation within it is the
residual's texture, changes slower than it are what the segments describe. tau is estimated twice:
first from the whole residual, where level changes themselves make it look correlated (a step
lasting minutes gives a tau of hundreds), then from the residual less the means of that first
segmentation, and the segmentation redone with it.

Search, O(n log n) in numpy on cumulative sums (no loop over samples):
1. candidates: at each of two bandwidths per octave h = 2 .. n/4, the likelihood ratio of a change
   between the h samples before and the h after each sample (a moving-sum scan); its local maxima
   (within +-h/2) above a low threshold are candidate change points. A 50 ms pulse is seen at
   h ~ 2-8 samples, a level change over minutes at h of thousands;
2. optimal partitioning (exact dynamic programming with PELT pruning) over the candidates:
   the penalised cost above, with whole-segment costs (a short pulse in a long quiet stretch
   earns its full gain there, which no single scan window gives it);
3. each change point moved to its best position within +-`REFINE` samples between its neighbours
   (the scans' local maxima of a smeared edge can sit a few samples beside it);
4. short events: the same search on the residual less its running median over `EVENT_WINDOW_S`
   (1 s), keeping its segments shorter than half the window. In a correlated residual a pulse is
   small against the spread of the segment around it and the tau above discounts it further; the
   median takes the slow part out and leaves pulses and bursts, with their edges, where they are.
   Their edges join those of 1-3 (unless within `SAME_EDGE` samples of one).
At most `MAX_SEGMENTS` come from each search (the penalty doubled until it holds).

Limits. The edges of a level step or a pulse a few times the floor come out within a sample
(10 ms at 100 Hz); those of a change of variance within about two (a burst's samples near its
edges may be small by chance, and the decimation's anti-alias filter spreads each over +-2 samples).
A step hidden in a much larger periodic residual is placed only to within a fraction of its period,
and level changes that recur within seconds (a square wave a few times the floor, of a period up to
some 20 s) look like the texture of a correlated residual and are left whole.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import scipy.ndimage

from .signals import effective_samples, noise_floor

PENALTY_PER_SEGMENT = 3.0  # BIC: a mean, a variance and a change point, each log(n_eff)
CANDIDATE_THRESHOLD = 8.0  # scan likelihood ratio (effective samples) a candidate needs; well below beta
MIN_BANDWIDTH = 2  # samples either side of a candidate in the finest scan
MAX_CANDIDATES = 4000  # the dynamic programme is O(K^2) at worst
MAX_SEGMENTS = 100  # per residual
REFINE = 10  # samples a change point may move in the final refinement (the scans' maxima can sit beside it)
SAME_EDGE = 2  # samples: an event's edge this close to a level change point is that point
EVENT_WINDOW_S = 1.0  # s, running median taken out before the search for short events (see _events)
MAX_LAG_S = 2.0  # s, longest lag of the autocorrelation sum: correlation within it is texture, slower changes are segments


@dataclasses.dataclass
class Segmentation:
    """Segments of one residual: segment k is samples bounds[k]:bounds[k + 1]."""

    bounds: np.ndarray  # int, 0 = bounds[0] < ... < bounds[-1] = n
    tau: float  # integrated autocorrelation time the costs were divided by (samples)
    floor: float  # noise floor (rms) the variances were bounded by
    penalty: float  # beta per segment, in effective-sample cost units

    @property
    def slices(self) -> list[slice]:
        return [slice(int(a), int(b)) for a, b in zip(self.bounds[:-1], self.bounds[1:], strict=True)]


class _Cost:
    """Segment costs from cumulative sums of the residual in units of the floor (v' = max(v, 1))."""

    def __init__(self, x: np.ndarray):
        x = x - np.mean(x)  # centred: the cumulative sums lose no digits to a large mean
        self.s1 = np.concatenate([[0.0], np.cumsum(x)])
        self.s2 = np.concatenate([[0.0], np.cumsum(x * x)])

    @staticmethod
    def _of(m, d1, d2):
        mu = d1 / m
        v = np.maximum(d2 / m - mu * mu, 0.0)
        vp = np.maximum(v, 1.0)
        return m * (np.log(vp) + v / vp)

    def __call__(self, a, b):
        return self._of(np.asarray(b - a, dtype=float), self.s1[b] - self.s1[a], self.s2[b] - self.s2[a])

    def windows(self, h: int) -> np.ndarray:
        """Costs of every window of h samples, [i, i + h) for i = 0 .. n - h (slices, no gathers)."""
        return self._of(float(h), self.s1[h:] - self.s1[:-h], self.s2[h:] - self.s2[:-h])

    def means(self, bounds: np.ndarray) -> np.ndarray:
        m = np.diff(bounds).astype(float)
        return (self.s1[bounds[1:]] - self.s1[bounds[:-1]]) / m


def _bandwidths(n: int) -> list[int]:
    """2, 3, 4, 6, 8, 12, ... up to n / 4: two per octave, each one's double among them (its windows reused)."""
    hs, k = [], 0
    while True:
        for h in (MIN_BANDWIDTH << k, 3 * (MIN_BANDWIDTH << k) // 2):
            if h > n // 4:
                return hs
            hs.append(h)
        k += 1


def _scan(cost: _Cost, n: int, max_bandwidth: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Local maxima of the moving-window likelihood ratio at every bandwidth: (positions, ratio, bandwidth),
    a position p meaning a change between samples p - 1 and p; the ratio in raw (not effective) samples."""
    pos, val, width = [], [], []
    windows: dict[int, np.ndarray] = {}  # h -> the cost of [i, i + h) for every i; a scale's 2h is a later h

    for h in _bandwidths(min(n, 4 * max_bandwidth)):
        for w in (h, 2 * h):
            if w not in windows:
                windows[w] = cost.windows(w)
        t = np.arange(h, n - h + 1)
        half = windows.pop(h)
        lr = windows[2 * h] - half[: n - 2 * h + 1] - half[h:]
        # Local maxima within +-h/2: a pulse of L samples has two edges L apart, and at h >= L a +-h window let
        # only the larger one through (a 50 ms pulse at a reversal kept its start and lost its end, where the
        # finer scans' ratios are small: each of their windows fits its own mean and variance).
        peak = scipy.ndimage.maximum_filter1d(lr, size=2 * (h // 2) + 1, mode="constant", cval=-np.inf)
        sel = (lr >= peak) & (lr > CANDIDATE_THRESHOLD)
        pos.append(t[sel])
        val.append(lr[sel])
        width.append(np.full(int(sel.sum()), h))
    if not pos:
        return np.zeros(0, int), np.zeros(0), np.zeros(0, int)
    return np.concatenate(pos), np.concatenate(val), np.concatenate(width)


def _partition(cost: _Cost, points: np.ndarray, tau: float, beta: float) -> np.ndarray:
    """Optimal partitioning over the change points `points` (sorted, 0 and n included), PELT pruning
    (valid: C(a, c) >= C(a, b) + C(b, c), a minimum over the parameters of a sum)."""
    k = points.size
    f = np.empty(k)
    f[0] = -beta
    last = np.zeros(k, int)
    active = np.array([0])
    for j in range(1, k):
        vals = f[active] + cost(points[active], points[j]) / tau
        best = int(np.argmin(vals))
        f[j] = vals[best] + beta
        last[j] = active[best]
        active = np.append(active[vals <= f[j]], j)
    out = [k - 1]
    while out[-1] != 0:
        out.append(last[out[-1]])
    return points[np.array(out[::-1])]


def _refine(cost: _Cost, bounds: np.ndarray) -> np.ndarray:
    """Each change point to its best position within +-REFINE samples, its neighbours held (every move
    lowers the cost), until none moves."""
    b = bounds.copy()
    for _ in range(4):
        before = b.copy()
        for i in range(1, b.size - 1):
            lo, hi = max(b[i - 1] + 1, b[i] - REFINE), min(b[i + 1] - 1, b[i] + REFINE)
            p = np.arange(lo, hi + 1)
            b[i] = p[np.argmin(cost(b[i - 1], p) + cost(p, b[i + 1]))]
        if np.array_equal(b, before):
            break
    return b


def _tau(x: np.ndarray, dt: float) -> float:
    max_lag = int(max(1, min(x.size // 10, MAX_LAG_S / dt)))
    return max(1.0, x.size / effective_samples(x, max_lag=max_lag))


def _levels(x: np.ndarray, dt: float, max_segments: int, max_bandwidth: int | None = None):
    """(bounds, tau, beta): change points of level and variance of x (in units of the floor)."""
    n = x.size
    cost = _Cost(x)
    pos, lr, width = _scan(cost, n, max_bandwidth or n)

    def solve(tau: float) -> tuple[np.ndarray, float]:
        beta = PENALTY_PER_SEGMENT * np.log(max(n / tau, 2.0))
        # Correlation inflates a ratio over windows of h samples by at most h: a short-scale candidate
        # (a pulse's edge) is kept in a residual correlated over longer times; the partition judges it.
        sel = lr / np.minimum(tau, width) > CANDIDATE_THRESHOLD
        cand_pos, cand_lr = pos[sel], lr[sel]
        if cand_pos.size > MAX_CANDIDATES:
            cand_pos = cand_pos[np.argpartition(-cand_lr, MAX_CANDIDATES)[:MAX_CANDIDATES]]
        points = np.unique(np.concatenate([[0, n], cand_pos]))
        while True:
            bounds = _partition(cost, points, tau, beta)
            if bounds.size - 1 <= max_segments:
                return _refine(cost, bounds), beta
            beta *= 2.0

    tau = _tau(x, dt)
    bounds, beta = solve(tau)
    # Level changes inflate the first estimate; what is correlated within the segments is the
    # residual less their means.
    tau2 = _tau(x - np.repeat(cost.means(bounds), np.diff(bounds)), dt)
    if tau2 < tau:
        tau = tau2
        bounds, beta = solve(tau)
    return bounds, tau, beta


def _events(x: np.ndarray, dt: float, max_segments: int) -> list[tuple[int, int]]:
    """Short events (pulses, bursts shorter than half `EVENT_WINDOW_S`): the segments of that length
    of x less its running median over the window (step 4 of the module's docstring). A median, not a
    mean: it follows a step without smearing it, so a step leaves no event at its edge."""
    w = int(round(EVENT_WINDOW_S / dt)) | 1
    if x.size < 2 * w:
        return []
    hx = x - scipy.ndimage.median_filter(x, size=w, mode="nearest")
    # Within half a window of the ends the median is taken over padding, and lags a slope: not searched
    # (zeros have no variance above the floor's, so they make no event).
    hx[: w // 2] = 0.0
    hx[-(w // 2):] = 0.0
    bounds, _, _ = _levels(hx, dt, max_segments, max_bandwidth=w // 2)
    return [(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:], strict=True) if b - a <= w // 2]


def segment(residual: np.ndarray, dt: float, floor: float | None = None,
            max_segments: int = MAX_SEGMENTS) -> Segmentation:
    """Segments of constant level and variance of one residual (see the module's docstring).

    floor: the noise floor (rms) bounding the segments' variances from below; default
    `signals.noise_floor(residual, dt)`."""
    r = np.asarray(residual, dtype=float)
    n = r.size
    if floor is None:
        floor = noise_floor(r, dt) if n else 0.0
    if n < 2 * MIN_BANDWIDTH + 1:
        return Segmentation(np.array([0, n]), 1.0, float(floor), 0.0)
    scale = floor if floor > 0 else (float(np.std(r)) or 1.0)
    x = r / scale
    bounds, tau, beta = _levels(x, dt, max_segments)
    level = set(bounds.tolist())
    extra = {p for ev in _events(x, dt, max_segments) for p in ev
             if 0 < p < n and min(abs(p - q) for q in level) > SAME_EDGE}
    bounds = np.array(sorted(level | extra), dtype=int)
    return Segmentation(bounds, float(tau), float(floor), float(beta))
