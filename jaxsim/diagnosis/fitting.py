"""Least-squares fitting through the JAX replay: base refit, effect candidates, `derot fit`.

The parameters being fitted are a *layout*: entries that each set one leaf (or one
element of an array leaf) of the parameter tree, `value` entries (leaf = x * scale)
and `polar` entries (amplitude/phase from u, w: see `candidates`). The residual is
the measured minus predicted channel (decimated, `Replay.reduce`), each channel
weighted by sqrt(n_eff / (n floor^2)) (its noise floor in the reference state) so
that the objective is the Gaussian likelihood with the noise variance per channel
and correlated samples counted as independent ones (`signals.effective_samples`).
(Weights from the reference residual itself would let a channel far above its floor
count for little against one near it: a joint fit would trade the first's fit for
the second's noise.) Levenberg-Marquardt with Marquardt's diagonal
scaling; the Jacobian by forward-mode autodiff (`jax.jacfwd`) through the bristle
replay and the effects' hooks, so an effect that is linear in its parameters
(most are, given the motion) converges in one step: the linear least-squares fast
path is the first Gauss-Newton step. Runs without a torque channel are fitted on the tracking
channel (`Fitter`'s fallback): its Jacobian is by forward differences through batched
closed-loop replays (`tracking.TrackingReplay`), computed with a trial step while the batch has
room for it.

Model selection: BIC with the effective sample counts,
    score = -(sum_c n_eff,c ln(RSS1_c / RSS0_c) + k ln(sum_c n_eff,c)),
positive = the effect is worth its k parameters; significant above `SIGNIFICANCE`
(10: "very strong" evidence on Kass and Raftery's scale) *and* explaining at least
`MIN_EXCESS_EXPLAINED` of the residual above the noise floor in its channel,
    (RSS0 - RSS1) / (RSS0 - n floor^2) >= 0.3,
so that a residual at the noise floor names nothing, and the leftovers of an
imperfect model (a transient the replay does not capture) are not fitted by an
unrelated effect that happens to take a tenth of them.
"""

from __future__ import annotations

import dataclasses
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from jaxsim.effects import REGISTRY
from jaxsim.model import EffectError, effect_params

from .candidates import overrides as template_overrides
from .candidates import template
from .channels import Replay, predict_channels
from .signals import effective_samples, noise_floor
from .tracking import BATCH_WIDTHS

SIGNIFICANCE = 10.0
MIN_EXCESS_EXPLAINED = 0.3
TRACKING_BATCH = BATCH_WIDTHS[0]  # closed-loop replays that cost about one
PREDICTION_INDEX = {"torque": 0, "kinematic": 1}  # in predict_channels' outputs
POLAR_START = 1e-9  # u = w at the start of a polar pair (A ~ 1.4e-9: inactive, gradient well defined)


@dataclasses.dataclass(frozen=True)
class Entry:
    kind: str  # value | polar
    path: tuple  # leaf path in the parameter tree
    index: int | None = None  # element of an array leaf
    phase_path: tuple | None = None  # polar: the phase leaf

    @property
    def width(self) -> int:
        return 2 if self.kind == "polar" else 1

    @property
    def label(self) -> str:
        name = self.path[1] + "." + self.path[2] if self.path[0] == "effects" else ".".join(self.path)
        return name if self.index is None else f"{name}[{self.index}]"

    @property
    def group(self) -> str:
        """The effect (or 'base') the entry belongs to."""
        return self.path[1] if self.path[0] == "effects" else "base"


def _get(tree, path):
    for k in path:
        tree = tree[k]
    return tree


def _set(tree, path, value):
    if not path:
        return value
    new = dict(tree)
    new[path[0]] = _set(tree[path[0]], path[1:], value)
    return new


def _element(x, index):
    """Element `index` of an array leaf, or the scalar leaf itself (index None)."""
    return x if index is None else x[index]


def _with(leaf, index, value, xp=jnp):
    """The leaf with element `index` set to value (index None: a scalar leaf replaced)."""
    if index is None:
        return value
    if xp is np:
        out = np.array(leaf, dtype=float)
        out[index] = value
        return out
    return jnp.asarray(leaf).at[index].set(value)


def apply_layout(layout: tuple[Entry, ...], x, scales, params, xp=jnp):
    """The parameter tree with the layout's leaves set from x; `xp` np: in numpy, for concrete values outside
    a trace (eagerly in JAX, its indexing and scatters compiled a small program each; docs/diagnosis.md,
    "Speed")."""
    i = 0
    for e in layout:
        if e.kind == "value":
            params = _set(params, e.path, _with(_get(params, e.path), e.index, x[i] * scales[i], xp))
        else:
            u, w = x[i] * scales[i], x[i + 1] * scales[i + 1]
            amp, ph = xp.sqrt(u * u + w * w), xp.arctan2(w, u)
            params = _set(params, e.path, _with(_get(params, e.path), e.index, amp, xp))
            params = _set(params, e.phase_path, _with(_get(params, e.phase_path), e.index, ph, xp))
        i += e.width
    return params


def leaves_and_jacobian(layout: tuple[Entry, ...], x, scales) -> tuple[np.ndarray, np.ndarray]:
    """The leaves the layout sets (amplitude then phase for a polar entry) and their Jacobian in x (the
    covariance's transformation, `parameter_report`): a value entry is x scale; a polar one
    A = |(u, w)|, phase = atan2(w, u), with (u, w) = (x_i s_i, x_i+1 s_i+1)."""
    x, scales = np.asarray(x, dtype=float), np.asarray(scales, dtype=float)
    values, T = np.zeros(x.size), np.zeros((x.size, x.size))
    i = 0
    for e in layout:
        if e.kind == "value":
            values[i], T[i, i] = x[i] * scales[i], scales[i]
        else:
            u, w = x[i] * scales[i], x[i + 1] * scales[i + 1]
            a2 = u * u + w * w
            amp = np.sqrt(a2)
            values[i], values[i + 1] = amp, np.arctan2(w, u)
            T[i, i], T[i, i + 1] = scales[i] * u / amp, scales[i + 1] * w / amp
            T[i + 1, i], T[i + 1, i + 1] = -scales[i] * w / a2, scales[i + 1] * u / a2
        i += e.width
    return values, T


def read_layout(layout, params) -> tuple[np.ndarray, np.ndarray]:
    """(x, scales) reproducing the current leaves of `params`."""
    xs, scales = [], []
    for e in layout:
        leaf = np.asarray(_get(params, e.path), dtype=float)
        value = float(leaf if e.index is None else leaf[e.index])
        if e.kind == "value":
            scale = abs(value) if e.group == "base" and value != 0 else 1.0
            xs.append(value / scale)
            scales.append(scale)
        else:
            phase = float(_element(np.asarray(_get(params, e.phase_path)), e.index))
            if value == 0:
                xs += [POLAR_START, POLAR_START]
            else:
                xs += [value * np.cos(phase), value * np.sin(phase)]
            scales += [1.0, 1.0]
    return np.array(xs, dtype=float), np.array(scales, dtype=float)


def effect_layout(name: str, params) -> tuple[Entry, ...]:
    tpl = template(name)
    out = []
    p = params["effects"][name]
    for key in tpl.get("free", ()):
        leaf = np.asarray(p[key])
        if leaf.ndim == 0:
            out.append(Entry("value", ("effects", name, key)))
        else:
            out += [Entry("value", ("effects", name, key), i) for i in range(leaf.shape[0])]
    for amp, ph in tpl.get("polar", ()):
        leaf = np.asarray(p[amp])
        indices = [None] if leaf.ndim == 0 else range(leaf.shape[0])  # a scalar pair, or element by element
        out += [Entry("polar", ("effects", name, amp), i, ("effects", name, ph)) for i in indices]
    return tuple(out)


def base_layout(model, params, channels) -> tuple[Entry, ...]:
    """Nominal parameters refitted before any effect is blamed: the friction curve (Fc, Fv; Fs and vs
    where the configuration has a Stribeck dip) and the load inertia, in the torque channel only (the
    kinematic channel would let the inertia absorb what a dead zone does)."""
    out = []
    fr = params["friction"]
    if "torque" in channels:
        keys = ["coulomb", "viscous"]
        if float(fr["stiction"]) > float(fr["coulomb"]):
            keys += ["stiction", "stribeck_velocity"]
        out += [Entry("value", ("friction", k)) for k in keys if float(fr[k]) > 0]
        out.append(Entry("value", ("load", "inertia")))
    return tuple(out)


@partial(jax.jit, static_argnames=("model", "layout", "has_motor", "lengths"))
def _pred_and_jac(model, layout, has_motor, lengths, x, scales, params, data):
    """Predictions and their Jacobian in x, transposed: (parameters, samples) per channel, the layout its
    decimation filters fastest in (forward mode; the primal computed once, as jacfwd's aux)."""
    def f(x):
        out = predict_channels(model, apply_layout(layout, x, scales, params), data, has_motor, lengths)
        return out, out

    jac, pred = jax.jacfwd(f, has_aux=True)(x)
    return pred, tuple(j.T for j in jac)


@dataclasses.dataclass
class FitState:
    """Where a fit stands: the parameter tree, per-channel RSS and sample counts."""

    params: dict
    rss: dict[str, float]
    n: dict[str, int]
    n_eff: dict[str, float]
    residuals: dict[str, list]
    floor_energy: dict[str, float] = dataclasses.field(default_factory=dict)  # n floor^2: what noise leaves
    x: np.ndarray | None = None
    cov: np.ndarray | None = None
    layout: tuple = ()
    scales: np.ndarray | None = None


class Fitter:
    """Replay + layout machinery for one set of runs and one model with every candidate effect compiled in.

    The channels fitted are the replay's (torque, kinematic); where the runs allow neither, the tracking
    channel (`tracking`: a `TrackingReplay`), whose Jacobian is by forward differences through the
    closed loop."""

    def __init__(self, replay: Replay, tracking=None, tracking_only: bool = False):
        """`tracking_only`: fit on the tracking channel even where the runs allow the replay's channels
        (`Analysis`'s closed-loop inertia refinement)."""
        self.replay = replay
        use_tracking = tracking is not None and (tracking_only or not replay.channels())
        self.tracking = tracking if use_tracking else None
        self.channels = ["tracking"] if use_tracking else ([] if tracking_only else replay.channels())

    def _runs(self, channel: str) -> list:
        return self.tracking.preps if channel == "tracking" else self.replay.preps_of(channel)

    def state(self, params, n_eff: dict | None = None) -> FitState:
        res = self.tracking.residuals(params) if self.tracking is not None else None
        res = {"tracking": res} if res is not None else self.replay.residuals(params)
        rss, n, ne, resid, fe = {}, {}, {}, {}, {}
        for ch in self.channels:
            runs = res[ch]["residual"]
            fe[ch] = float(sum(ri.size * noise_floor(ri, p.dt * p.q) ** 2 for ri, p in zip(runs, self._runs(ch), strict=True)))
            r = np.concatenate(runs)
            rss[ch] = float(np.sum(r**2))
            n[ch] = int(r.size)
            ne[ch] = (n_eff or {}).get(ch) or float(sum(effective_samples(ri) for ri in res[ch]["residual"]))
            resid[ch] = res[ch]["residual"]
        return FitState(params, rss, n, ne, resid, fe)

    def measured(self, channel: str, params) -> np.ndarray:
        """The channel's measured samples (decimated, trimmed, its runs concatenated)."""
        if channel == "tracking":
            return np.concatenate(self.tracking.reduce(self.tracking.measured()))
        return np.concatenate(self.replay.reduce(np.concatenate(self.replay.measured_full(channel, params)), channel))

    def _weighted(self, pred, jac, measured, weights, channels):
        """The weighted, decimated residuals (and Jacobian rows) of `channels`; `measured`: channel -> the
        full-rate measured samples (`measured_full`, concatenated: the same for every step of a fit)."""
        rows, jrows = [], []
        for ch in self.replay.channels():
            if ch not in channels:
                continue
            k = PREDICTION_INDEX[ch]
            rows.append(np.concatenate(self.replay.reduce(measured[ch] - np.asarray(pred[k]), ch)) * weights[ch])
            if jac is not None:  # (parameters, samples): decimated along the samples, the rows contiguous
                jrows.append(-np.concatenate(self.replay.reduce(np.asarray(jac[k]), ch, axis=-1), axis=-1).T
                             * weights[ch])
        return np.concatenate(rows), (None if jac is None else np.concatenate(jrows))

    def _tracking_evaluator(self, layout, scales, params, weight):
        """evaluate(x, jac) of the tracking channel, weighted: the prediction and, in the same batch of
        closed-loop replays, its Jacobian (`TrackingReplay.evaluate`)."""
        tr = self.tracking
        keys = [(e.label, c) for e in layout for c in range(e.width)]
        meas = tr.measured()

        def apply(x):
            return jax.tree_util.tree_map(np.asarray, apply_layout(layout, x, scales, params, np))

        def evaluate(x, jac=True):
            pred, J = tr.evaluate(apply, x, keys, jacobian=jac)
            r = np.concatenate(tr.reduce([m - q for m, q in zip(meas, pred, strict=True)])) * weight
            return r, (None if J is None else -np.concatenate(tr.reduce(J)) * weight)

        return evaluate

    def fit(self, params, layout: tuple[Entry, ...], reference: FitState, max_iter: int = 12,
            active: np.ndarray | None = None, channels: tuple[str, ...] | None = None, progress=None,
            max_trials: int = 8) -> FitState:
        """Levenberg-Marquardt on the layout's entries, channel weights from `reference`
        (on `channels` only, default all); `progress` (`steps.Steps`) notes the iterations; `max_trials`:
        damped steps tried per iteration before the fit stops."""
        channels = tuple(self.channels) if channels is None else channels
        if not set(channels) & set(self.channels):
            raise ValueError(f"no channel to fit among {channels} (the runs allow {self.channels or 'none'})")
        weights = {ch: np.sqrt(reference.n_eff[ch] / max(reference.floor_energy[ch], 1e-300)) for ch in self.channels}
        x, scales = read_layout(layout, params)
        act = np.ones(x.size, bool) if active is None else active
        data = self.replay.data

        if self.tracking is not None:
            evaluate = self._tracking_evaluator(layout, scales, params, weights["tracking"])
            # A trial's Jacobian comes in the same batch of replays while the batch has room (x.size + 2 sets).
            with_trial = x.size + 2 <= TRACKING_BATCH
        else:
            # A trial step is evaluated without its Jacobian (the replay alone costs a fraction of the forward-mode
            # pass with one tangent per parameter): the Jacobian is computed where a step is accepted and the fit
            # goes on, not at a converged or the last step (the covariance then takes the previous step's Jacobian).
            with_trial = False
            measured = {ch: np.concatenate(self.replay.measured_full(ch, params)) for ch in self.replay.channels()}

            def evaluate(x, jac=True):  # the Jacobian comes with the predictions (one pass, primal shared)
                if not jac:
                    pred = predict_channels(self.replay.model, apply_layout(layout, x, scales, params, np), data,
                                            self.replay.has_motor, self.replay.lengths)
                    return self._weighted(pred, None, measured, weights, channels)
                args = (self.replay.model, layout, self.replay.has_motor, self.replay.lengths, jnp.asarray(x),
                        jnp.asarray(scales), params, data)
                return self._weighted(*_pred_and_jac(*args), measured, weights, channels)

        r, J = evaluate(x)
        cost = float(r @ r)
        lam = 1e-3
        for it in range(max_iter):
            if progress is not None:
                progress.note(f"iteration {it + 1}, cost {cost:.4g}")
            Ja = J[:, act]
            g = Ja.T @ r
            H = Ja.T @ Ja
            d = np.sqrt(np.maximum(np.diag(H), 1e-300))
            # Steps only along the directions the data determine: an eigen-direction of the scaled normal matrix
            # below STEP_CONDITION x the largest (parameters that trade, e.g. Stribeck harmonics seen over a short
            # arc) is left where it starts, at the neutral value, instead of wandering to values the data cannot
            # tell from others (truncated Gauss-Newton: the minimum-norm step).
            if not np.all(np.isfinite(H)):
                break
            w, V = np.linalg.eigh(H / np.outer(d, d))
            kept = w > STEP_CONDITION * max(float(w.max()), 1e-300)

            gv = V.T @ (g / d)
            improved = False
            for _ in range(max_trials):
                step = -(V[:, kept] @ (gv[kept] / (w[kept] + lam))) / d
                x_new = x.copy()
                x_new[act] += step
                # The tracking replay's Jacobian comes with the trial while its batch has room (with_trial).
                r_new, J_new = evaluate(x_new, jac=with_trial)
                cost_new = float(r_new @ r_new)
                if np.isfinite(cost_new) and cost_new < cost:
                    rel = (cost - cost_new) / max(cost, 1e-300)
                    if J_new is None and rel >= 1e-5 and it + 1 < max_iter:
                        # Where the model was linear over the step (the cost fell as the Gauss-Newton model said),
                        # the next step's gain, from the Jacobian at hand, tells whether the fit is done: an effect
                        # linear in its parameters then stops without a second Jacobian (most of a fit's time).
                        predicted = float(-(g @ step) - 0.5 * step @ (H @ step))  # Gauss-Newton model's fall / 2
                        linear = abs((cost - cost_new) - 2 * predicted) <= 1e-3 * abs(2 * predicted)
                        g_new = Ja.T @ r_new
                        gain = float(g_new @ (V[:, kept] @ ((V[:, kept].T @ (g_new / d)) / w[kept]) / d))
                        if linear and gain < 1e-5 * cost_new:
                            x, r, cost = x_new, r_new, cost_new
                            improved, rel = True, 0.0
                            break
                        J_new = evaluate(x_new)[1]  # the fit goes on from here
                    x, r, J, cost = x_new, r_new, (J_new if J_new is not None else J), cost_new
                    lam = max(lam / 10, 1e-9)
                    improved = True
                    break
                lam *= 10
            if not improved or rel < 1e-5:
                break
        fitted = jax.tree_util.tree_map(np.asarray, apply_layout(layout, x, scales, params, np))
        st = self.state(fitted, reference.n_eff)
        Ja = J[:, act]
        dof = max(r.size - int(act.sum()), 1)
        cov_a = covariance(Ja) * float(r @ r) / dof
        cov = np.zeros((x.size, x.size))
        cov[np.ix_(act, act)] = cov_a
        st.x, st.cov, st.layout, st.scales = x, cov, layout, scales
        return st


IDENTIFIABLE_CONDITION = 1e-12  # eigenvalues of the scaled normal matrix below this x its largest: not identified
# Directions of the scaled normal matrix below this x its largest are not stepped along. Measured on Stribeck harmonics
# seen over 0.06 rad arcs (position_friction on the demo runs): the directions at 1.8e-5 and 9.2e-7 moved a harmonic
# from 0.1 to -0.75 for 0.1 % of the torque residual's energy (4.5 chi-square units over 3 directions); at 1e-4 they
# stay at 0.03 and the channel at its floor.
STEP_CONDITION = 1e-4


def covariance(J: np.ndarray) -> np.ndarray:
    """(J'J)^-1 (unit residual variance) with Marquardt's diagonal scaling; a direction the data do not
    determine (a scaled eigenvalue below IDENTIFIABLE_CONDITION x the largest, e.g. parameters that
    trade exactly) keeps a variance of 1 / (IDENTIFIABLE_CONDITION x the largest) in it, so its standard
    errors say so (a pseudo-inverse would report such a direction as known exactly)."""
    k = J.shape[1]
    if k == 0:
        return np.zeros((0, 0))
    H = J.T @ J
    if not np.all(np.isfinite(H)):
        return np.full((k, k), np.nan)
    d = np.sqrt(np.diag(H))
    d = np.maximum(d, max(1e-12 * float(d.max()), 1e-100))  # a parameter the residual does not see: finite, huge
    w, V = np.linalg.eigh(H / np.outer(d, d))
    if not w.max() > 0:
        return np.diag(1.0 / d**2)
    w = np.maximum(w, IDENTIFIABLE_CONDITION * max(float(w.max()), 1e-300))
    return (V / w) @ V.T / np.outer(d, d)


def bic_score(before: FitState, after: FitState, k: int) -> float:
    """-(delta BIC): positive when the extra k parameters are worth it."""
    total = 0.0
    for ch in before.rss:
        ratio = max(after.rss[ch], 1e-300) / max(before.rss[ch], 1e-300)
        total += before.n_eff[ch] * np.log(ratio)
    return float(-(total + k * np.log(sum(before.n_eff.values()))))


def candidate_effects(config, structure) -> list[str]:
    """Registered effects that apply to this configuration (those needing a missing part are not candidates)."""
    out = []
    for name in sorted(REGISTRY):
        try:
            effect_params(name, None, structure)
        except EffectError:
            continue
        out.append(name)
    return out


def diagnosis_effects(names, t_max) -> dict:
    return {name: template_overrides(name, t_max) for name in names}


def parameter_report(state: FitState) -> dict:
    """{'friction.coulomb': {'value', 'std'}, 'mesh_ripple.amplitude': {'value': [...], 'std': [...]}, ...}."""
    layout, x, scales, cov = state.layout, state.x, state.scales, state.cov
    if not layout:
        return {}

    values, T = leaves_and_jacobian(layout, x, scales)
    std = np.sqrt(np.clip(np.diag(T @ cov @ T.T), 0, None))
    report: dict = {}
    i = 0
    for e in layout:
        keys = [(e.path, values[i], std[i])]
        if e.kind == "polar":
            keys.append((e.phase_path, values[i + 1], std[i + 1]))
        i += len(keys)
        for path, v, s in keys:
            name = (path[1] + "." + path[2]) if path[0] == "effects" else ".".join(path)
            if e.index is None:
                report[name] = {"value": float(v), "std": float(s)}
            else:
                slot = report.setdefault(name, {"value": [], "std": []})
                slot["value"].append(float(v))
                slot["std"].append(float(s))
    return report
