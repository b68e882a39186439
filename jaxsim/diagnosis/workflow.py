"""The loop as library calls: compare, diagnose, fit.

    from jaxsim.diagnosis import Analysis
    a = Analysis(load_config("test_stand"), [read_run("run.csv")])
    a.compare()       # channels, views, worst segments
    a.diagnose()      # base refit, candidates scored, `missing`
    a.fit(["backlash"])  # base + effects fitted, the steps of the loop, a configuration to write

One `Analysis` compiles one model with every candidate effect in it (at values that
leave the plant unchanged), so every step of the loop reuses one compilation.

Every input the measurement format allows is taken: each channel is formed from the runs
whose columns allow it (`jaxsim.diagnosis.plan`), and the reports say in `skipped` which
channels were left out of which runs and why. The base refit (friction, inertia) needs the
torque channel and is skipped, with its reason, without one; candidates are then scored and
effects fitted on the tracking channel (closed-loop replays: minutes, not seconds). Runs that
allow no channel at all are refused by `diagnose` and `fit` (`ChannelError`).

The long methods take `progress` (`jaxsim.progress.Steps`) and name their steps on it.
"""

from __future__ import annotations

import concurrent.futures
import dataclasses
import os

import jax
import numpy as np

from jaxsim.config import LINEAR_EFFECT_UNITS, SCHEMA, Config
from jaxsim.effects import REGISTRY
from jaxsim.mechanics import Structure
from jaxsim.model import EffectError, make_model

from ..progress import NO_PROGRESS
from .channels import Replay, channel_stats, channel_unit
from .fitting import (
    MIN_EXCESS_EXPLAINED,
    SIGNIFICANCE,
    Entry,
    FitState,
    Fitter,
    base_layout,
    bic_score,
    candidate_effects,
    diagnosis_effects,
    effect_layout,
    parameter_report,
)
from .plan import ChannelError, plan_channels, prepared_columns
from .plausibility import assess, of_effect
from .signals import prepare
from .signature import RunResidual, best_generic, hint, signature
from .tracking import TrackingReplay
from .views import ChannelSamples, channel_views, worst_segments

MAX_MISSING = 4  # effects named at most (forward selection rounds)
# A candidate is named only when its score on its channel exceeds the best generic term's (jaxsim.diagnosis.signature)
# by this much, in BIC units (it must also be significant against the null, SIGNIFICANCE): a BIC difference above 6 is
# "strong" evidence for one model over the other on Kass and Raftery's scale (J. Am. Stat. Assoc. 90, 1995, 773-795:
# 2 ln B of 2-6 positive, 6-10 strong, above 10 very strong). At 10 the published direction-dependent friction of EMPS
# (9 above the generic |v| term it is equivalent to) would be refused.
GENERIC_MARGIN = 6.0
UNEXPLAINED_RATIO = 1.2  # rms / noise floor above which a channel's residual is reported unexplained
FIT_THREADS = min(2, os.cpu_count() or 1)  # candidates fitted at once (diagnose)
TOTAL_EXCESS_EXPLAINED = 0.1  # share of the excess over all channels (in units of each one's floor) a named effect takes
WORSENS_LIMIT = 0.1  # a candidate raising another channel's (rms / floor)^2 by more is not named (1.00x -> 1.05x)
INERTIA_TRACKING_BAND = 0.05  # the closed-loop inertia is taken within 5 % of the torque channel's (inertia_on_tracking)
SCREEN_EXCESS = 0.05  # share of the excess a candidate must take (or a positive score) to be refitted next round


@dataclasses.dataclass
class Step:
    """One step of the loop (nominal, refit, + effect ...): channel statistics and residual samples."""

    label: str
    params: dict
    stats: dict  # channel -> ChannelStats
    samples: dict  # channel -> [ChannelSamples]


def _to_numpy(tree):
    return jax.tree_util.tree_map(np.asarray, tree)


class Analysis:
    def __init__(self, config: Config, runs: list, names: list[str] | None = None, tracking: bool = True):
        self.config = config
        self.axis = config.axis
        self.names = names or [str(getattr(r, "path", f"run{i}")) for i, r in enumerate(runs)]
        structure = Structure(config.has("transmission"), config.has("support"), config.has("cold_structure"))
        self.present = list(config.effects)
        self.candidates = [n for n in candidate_effects(config, structure) if n not in self.present]
        self.preps = [prepare(r, n) for r, n in zip(runs, self.names, strict=True)]
        self.plan = plan_channels([prepared_columns(p) for p in self.preps], self.names, config.name,
                                  structure.has_transmission, tracking)
        t_max = max(float(p.t[-1] - p.t[0]) for p in self.preps)
        model, params = make_model(config, effects=diagnosis_effects(self.candidates, t_max), noise=False)
        self.model, self.nominal = model, _to_numpy(params)
        self.replay = Replay(model, self.preps, self.nominal, self.plan.runs, config.torque_signal)
        runs_tracking = self.plan.runs.get("tracking", [])
        self.tracking = TrackingReplay(model, self.preps, runs_tracking, self.replay.keep) if runs_tracking else None
        self.fitter = Fitter(self.replay, self.tracking)
        # The load inertia's closed-loop refinement (`inertia_on_tracking`): where the torque channel fits it.
        self.tracking_fitter = (Fitter(self.replay, self.tracking, tracking_only=True)
                                if self.tracking is not None and "torque" in self.fitter.channels else None)
        self.with_tracking = self.tracking is not None
        self.resampled = [p.name for p in self.preps if p.resampled]

    # -- channels ----------------------------------------------------------------------------
    def channels(self) -> list[str]:
        return self.replay.channels() + (["tracking"] if self.with_tracking else [])

    @property
    def skipped(self) -> dict[str, str]:
        """Channel -> why it is left out of some or all runs."""
        return dict(self.plan.skipped)

    def _run_indices(self, channel: str) -> list[int]:
        return self.tracking.indices if channel == "tracking" else self.replay.runs[channel]

    def _samples(self, channel, residuals) -> list[ChannelSamples]:
        ts = self.replay.decimated_time()
        th = self.replay.decimated("theta_f")
        vs = self.replay.decimated("v")
        acc = self.replay.decimated("a")
        return [ChannelSamples(self.preps[i].name, channel, ts[i], th[i], vs[i], r, self.preps[i].dt * self.preps[i].q,
                               a=acc[i])
                for i, r in zip(self._run_indices(channel), residuals, strict=True)]

    def tracking_residuals(self, params, each_run=None) -> tuple[list, list]:
        d = self.tracking.residuals(params, each_run)
        return d["residual"], d["measured"]

    def step(self, label: str, params, tracking: bool | None = None, progress=None) -> Step:
        progress = progress or NO_PROGRESS
        track = self.with_tracking if tracking is None else (tracking and self.with_tracking)
        progress.expect(bool(self.replay.channels()) + (len(self.tracking.preps) if track else 0))
        stats, samples = {}, {}
        if self.replay.channels():
            progress(f"{label}: replay ({', '.join(self.replay.channels())})")
            res = self.replay.residuals(params)
            for ch, d in res.items():
                dts = [p.dt * p.q for p in self.replay.preps_of(ch)]
                stats[ch] = channel_stats(ch, self.axis, d["residual"], d["measured"], dts)
                samples[ch] = self._samples(ch, d["residual"])
        if track:
            r, m = self.tracking_residuals(
                params, lambda i, n: progress(f"{label}: tracking replay (closed loop), run {i}/{n}"))
            dts = [p.dt * p.q for p in self.tracking.preps]
            stats["tracking"] = channel_stats("tracking", self.axis, r, m, dts)
            samples["tracking"] = self._samples("tracking", r)
        return Step(label, params, stats, samples)

    def require_fit_channels(self) -> None:
        """Raise ChannelError when the runs allow no channel to fit (diagnose, fit)."""
        if not self.fitter.channels:
            raise ChannelError(self.plan.missing())

    # -- compare -----------------------------------------------------------------------------
    def compare(self, progress=None) -> tuple[dict, Step]:
        st = self.step("nominal", self.nominal, progress=progress)
        return self.report(st), st

    def report(self, st: Step) -> dict:
        all_samples = [s for ch in st.samples for s in st.samples[ch]]
        return {"config": self.config.name, "runs": self.names,
                "channels": {ch: s.as_dict() for ch, s in st.stats.items()},
                "skipped": self.skipped,
                "worst_segments": worst_segments(all_samples)}

    def views(self, st: Step) -> dict:
        return {ch: channel_views(st.samples[ch], self.axis) for ch in st.samples}

    # -- fitting helpers -----------------------------------------------------------------------
    def base_skipped(self) -> str | None:
        """Why the base refit is skipped (None: it is not)."""
        if "torque" in self.fitter.channels:
            return None
        why = self.plan.skipped.get("torque", "no torque channel")
        return f"no torque channel ({why}): friction and load inertia are refitted on the torque channel only"

    def _base_fit(self, progress=NO_PROGRESS) -> tuple[FitState, FitState]:
        """(state at the nominal parameters, after the base refit); without a torque channel the
        base is not refitted (`base_skipped`) and both are the nominal state."""
        progress("base refit (friction, load inertia)" if self.base_skipped() is None else "nominal state")
        s0 = self.fitter.state(self.nominal)
        if self.base_skipped() is not None:
            sb = dataclasses.replace(s0, x=np.zeros(0), cov=np.zeros((0, 0)), layout=(), scales=np.zeros(0))
            return s0, sb
        layout = base_layout(self.model, self.nominal, self.fitter.channels)
        sb = self.fitter.fit(self.nominal, layout, reference=s0, channels=("torque",), progress=progress)
        sb.params = self._physical(sb.params)
        return s0, sb

    def _physical(self, params) -> dict:
        """Fitted values projected onto the configuration's constraints (Fs >= Fc, >= 0 where required) and
        the effects' parameter bounds (`Param.bounds`)."""
        params = jax.tree_util.tree_map(np.asarray, params)
        for section, keys in SCHEMA.items():
            if section not in params:
                continue
            for key, spec in keys.items():
                if key in params[section] and spec.constraint in ("positive", "nonnegative"):
                    floor = 0.0 if spec.constraint == "nonnegative" else 1e-12
                    params[section][key] = np.maximum(params[section][key], floor)
        fr = params["friction"]
        fr["stiction"] = np.maximum(fr["stiction"], fr["coulomb"])
        for name, p in params["effects"].items():  # every effect parameter into its physical bounds
            for key, spec in REGISTRY[name].parameters.items():
                lo, hi = spec.bounds
                if lo > -np.inf or hi < np.inf:
                    p[key] = np.clip(p[key], lo, hi)
        return params

    def _base_labels(self, layout) -> list[str]:
        return [e.label for e in layout if e.group == "base"]

    # -- diagnose ----------------------------------------------------------------------------
    def diagnose(self, progress=None) -> dict:
        progress = progress or NO_PROGRESS
        self.require_fit_channels()
        progress.expect(1)
        s0, sb = self._base_fit(progress)
        base_labels = self._base_labels(sb.layout)
        base_report = parameter_report(sb)
        current = self.fitter.state(sb.params) if sb.layout else s0  # n_eff of the refitted residual
        layout_base = sb.layout
        selected: list[str] = []
        scored: dict[str, dict] = {}
        remaining = list(self.candidates)
        scoring = self.fitter.channels
        generic_rounds = []
        for round_ in range(1, MAX_MISSING + 1):
            floors = self._floor_energy(current)
            # The generic terms' best description of the residual, per channel: a library effect must beat it.
            generic = {ch: self._signature(ch, current) for ch in scoring}
            generic_best = {ch: best_generic(sig) for ch, sig in generic.items()}
            generic_rounds.append({"round": round_,
                                   "terms": {ch: {"group": g, "score": sc} for ch, (g, sc) in generic_best.items()}})
            round_scores = {}
            layouts = {name: effect_layout(name, current.params) for name in remaining}
            progress.expect(sum(1 for lay in layouts.values() if lay))
            # An effect whose torque trades with the base's (one that changes the friction levels, or says
            # Effect.fit_with_base) is scored with the base refitted beside it, on every channel: the base
            # refit has already absorbed part of it, and against that distorted base a more flexible effect
            # would win by fitting the distortion. Its score counts the base's parameters too (a refit of the
            # base on the kinematic channel would otherwise be a free gain credited to the effect).
            todo = [(name, (layout_base + layouts[name]) if _with_base(name) else layouts[name])
                    for name in remaining if layouts[name]]
            for name, lay, st in self._fit_candidates(todo, current, round_, scoring, progress):
                k = int(st.x.size)
                score = bic_score(current, st, k)
                explained = {ch: 1.0 - st.rss[ch] / current.rss[ch] if current.rss[ch] > 0 else 0.0
                             for ch in current.rss}
                channel = max(explained, key=explained.get)
                excess = current.rss[channel] - floors[channel]
                of_excess = (current.rss[channel] - st.rss[channel]) / excess if excess > 0 else 0.0
                rep = parameter_report(st)
                plausible, why = assess(st, name)
                # Against the best generic term on the channel the candidate explains most, on that channel alone,
                # with the candidate's own parameters counted (the generic terms are fitted without the base: the
                # base-like ones are themselves what a base refit would move).
                on_channel = bic_score(_only(current, channel), _only(st, channel), _width(lay, name))
                over_generic = on_channel - max(generic_best[channel][1], 0.0)
                # Each channel's energy in units of its floor energy: (rms / floor)^2.
                before = {ch: current.rss[ch] / max(floors[ch], 1e-300) for ch in floors}
                after = {ch: st.rss[ch] / max(floors[ch], 1e-300) for ch in floors}
                # A true effect fitted with the base improves every channel; one that buys its channel by making
                # another worse (that channel's (rms / floor)^2 up by more than WORSENS_LIMIT) is describing a
                # distortion of the base, not the plant (the thermal drag: harmonic_drive_friction took the
                # kinematic channel to its floor and the torque channel from 2.84x to 3.10x).
                worsened = [ch for ch in floors if ch != channel and after[ch] - before[ch] > WORSENS_LIMIT]
                # The share of what is left over all channels, not only of its own channel: an unbalance torque left
                # the torque channel at 6x its floor, and random_friction was named for 70 % of the kinematic
                # channel's small excess (2 % of the whole).
                total_excess = sum(max(before[ch] - 1.0, 0.0) for ch in floors)
                of_total = (sum(max(before[ch] - after[ch], 0.0) for ch in floors) / total_excess
                            if total_excess > 0 else 0.0)
                worsens = {ch: {"rms_over_floor_before": float(np.sqrt(before[ch])),
                                "rms_over_floor_after": float(np.sqrt(after[ch]))} for ch in worsened}
                # Why it cannot be named, test by test (empty: it may be).
                refused = {}
                if not plausible:
                    refused["implausible"] = f"implausible: {why}"
                if worsens:
                    refused["worsens"] = "; ".join(
                        f"it makes the {ch} channel worse: {w['rms_over_floor_before']:.2f}x -> "
                        f"{w['rms_over_floor_after']:.2f}x its floor" for ch, w in worsens.items())
                if score <= SIGNIFICANCE:
                    refused["score"] = f"score {score:.1f} not above {SIGNIFICANCE:g}"
                if over_generic <= GENERIC_MARGIN:
                    refused["generic"] = f"{over_generic:.1f} above the best generic term, not above {GENERIC_MARGIN:g}"
                if of_excess < MIN_EXCESS_EXPLAINED:
                    refused["excess"] = (f"takes {100 * of_excess:.0f} % of its channel's excess, below "
                                         f"{100 * MIN_EXCESS_EXPLAINED:g} %")
                if of_total < TOTAL_EXCESS_EXPLAINED:
                    refused["total_excess"] = (f"takes {100 * of_total:.0f} % of the excess over all channels, below "
                                               f"{100 * TOTAL_EXCESS_EXPLAINED:g} %")
                round_scores[name] = {"effect": name, "round": round_, "channel": channel,
                                      "explained_fraction": explained[channel],
                                      "excess_explained": float(of_excess),
                                      "total_excess_explained": float(of_total),
                                      "score": score, "over_generic": over_generic,
                                      "significant": False, "plausible": plausible,
                                      **({"implausible": why} if why else {}),
                                      **({"worsens": worsens} if worsens else {}),
                                      "refused": refused,
                                      "params": of_effect(rep, name, "value"),
                                      "stderr": of_effect(rep, name, "std")}
            for name, entry in round_scores.items():
                if name not in scored or not scored[name]["significant"]:
                    scored[name] = entry
            # Named: the best-scoring candidate that no test refused.
            best = max((e for e in round_scores.values() if not e["refused"]), key=lambda e: e["score"], default=None)
            if best is None:
                break
            best["significant"] = True
            scored[best["effect"]] = best
            selected.append(best["effect"])
            # The next round refits the candidates this one found some evidence for: a positive score, or a share of
            # the excess (an effect under a larger one still takes its part of the residual); the others keep this
            # round's entry. On 50 minutes of 200 Hz data the second round took 40 s of 150.
            remaining = [n for n in remaining if n != best["effect"] and n in round_scores
                         and (round_scores[n]["score"] > 0 or round_scores[n]["excess_explained"] >= SCREEN_EXCESS)]
            # The named effects join the model; base and named effects refitted together.
            progress.expect(1)
            progress(f"refit with {', '.join(selected)}")
            layout = layout_base + sum((effect_layout(n, current.params) for n in selected), ())
            joint = self.fitter.fit(current.params, layout, reference=current, max_iter=10, progress=progress)
            current = self.fitter.state(self._physical(joint.params))
        candidates = sorted(scored.values(), key=lambda e: (not e["significant"],
                                                            selected.index(e["effect"]) if e["significant"] else 0,
                                                            -e["score"]))
        track = "tracking" in scoring
        st_base = self.step("refit" if sb.layout else "nominal", sb.params, tracking=track, progress=progress)
        st_named = self.step("+ " + ", ".join(selected), current.params, tracking=track, progress=progress) \
            if selected else st_base
        skipped = self.skipped
        if "tracking" in self.plan.runs and not track:
            skipped["tracking"] = ("not scored: candidates are scored on the " + " and ".join(scoring)
                                   + " channel" + ("s" if len(scoring) > 1 else "")
                                   + " (the tracking channel, a closed-loop replay per fit, is shown by compare and fit)")
        base_skip = self.base_skipped()
        return {
            "config": self.config.name,
            "runs": self.names,
            "base_fit": {"params": self._with_units({k: base_report[k] for k in base_report if k in base_labels}),
                         "before": {ch: self._rms_rel(s0, ch) for ch in s0.rss} if base_skip is None else {},
                         "after": {ch: st_base.stats[ch].as_dict() for ch in st_base.stats} if base_skip is None else {},
                         **({"skipped": base_skip} if base_skip else {})},
            "channels": {ch: s.as_dict() for ch, s in st_base.stats.items()},
            "skipped": skipped,
            "scored_on": list(scoring),
            "candidates": candidates,
            "missing": selected,
            # The channels once the named effects are fitted with the base (the last selection round).
            "fitted": {ch: s.as_dict() for ch, s in st_named.stats.items()},
            "generic_terms": generic_rounds,
            "unexplained": self._unexplained(current, scoring),
        }

    def _fit_candidates(self, todo, current: FitState, round_: int, scoring, progress):
        """(name, layout, fitted state) of each candidate, in the order they finish. The replay channels' fits
        run FIT_THREADS at a time (JAX and scipy's filters release the GIL: one fit's sequential replay keeps
        one core busy); the tracking channel's (a closed-loop batch whose difference steps are kept between
        fits) one at a time."""
        threads = FIT_THREADS if self.fitter.tracking is None else 1

        def fit(item):
            name, lay = item
            return name, lay, self.fitter.fit(current.params, lay, reference=current, max_iter=6,
                                              progress=progress if threads == 1 else None)

        if threads == 1:
            for item in todo:
                progress(f"round {round_}: {item[0]} ({', '.join(scoring)})")
                yield fit(item)
            return
        pool = concurrent.futures.ThreadPoolExecutor(threads)
        try:
            futures = [pool.submit(fit, item) for item in todo]
            for future in concurrent.futures.as_completed(futures):
                name, lay, st = future.result()
                progress(f"round {round_}: {name} ({', '.join(scoring)})")
                yield name, lay, st
        finally:  # an error or Ctrl-C: the fits not started are dropped, the running ones finish
            pool.shutdown(wait=True, cancel_futures=True)

    def _run_residuals(self, channel: str, residuals: list) -> list[RunResidual]:
        return [RunResidual(s.t, s.theta, s.v, s.a, np.asarray(s.residual), s.dt) for s in self._samples(channel, residuals)]

    def _signature(self, channel: str, st: FitState) -> dict:
        return signature(self._run_residuals(channel, st.residuals[channel]), self.axis, st.floor_energy[channel],
                         st.n_eff[channel])

    def _unexplained(self, st: FitState, channels) -> list[dict]:
        """The channels whose residual stays above UNEXPLAINED_RATIO x its floor: how much, and its signature."""
        out = []
        for ch in channels:
            ratio = float(np.sqrt(st.rss[ch] / max(st.floor_energy[ch], 1e-300)))
            if ratio <= UNEXPLAINED_RATIO:
                continue
            sig = self._signature(ch, st)
            out.append({"channel": ch, "excess_fraction": sig["excess_fraction"], "rms_over_floor": ratio,
                        "signature": {"shares": sig["shares"], "lines_hz": sig["lines_hz"]},
                        "hint": hint(ch, sig, self.axis)})
        return out

    def _floor_energy(self, st: FitState) -> dict[str, float]:
        """n floor^2 per channel: the residual energy a perfect model would leave."""
        return st.floor_energy

    def _rms_rel(self, st: FitState, ch: str) -> dict:
        meas = self.fitter.measured(ch, st.params)
        return {"rms": float(np.sqrt(st.rss[ch] / st.n[ch])), "relative_error": float(np.sqrt(st.rss[ch]) / np.linalg.norm(meas))}

    # -- fit ---------------------------------------------------------------------------------
    def check_fit(self, add: list[str], only: dict[str, tuple[str, ...]] | None = None) -> None:
        """Refuse what `fit(add, only)` cannot do (unknown effects or keys, no channel, nothing to fit)
        before any work is done."""
        only = only or {}
        for name in add:
            if name not in REGISTRY:
                raise EffectError(f"unknown effect '{name}' (registered: {', '.join(sorted(REGISTRY))})")
            if name in self.present:
                raise EffectError(f"effect '{name}' is already in the configuration {self.config.name}")
            if name not in self.candidates:
                raise EffectError(f"effect '{name}' does not apply to the configuration {self.config.name}")
            unknown = set(only.get(name, ())) - set(REGISTRY[name].parameters)
            if unknown:
                raise EffectError(f"effect '{name}' has no parameter '{sorted(unknown)[0]}'")
        self.require_fit_channels()
        if not add and self.base_skipped() is not None:
            raise ChannelError(f"nothing to fit: {self.base_skipped()}; give --add EFFECT to fit effects on the "
                               f"{' and '.join(self.fitter.channels)} channel, or runs with tau_motor")

    def fit(self, add: list[str], only: dict[str, tuple[str, ...]] | None = None,
            progress=None) -> tuple[dict, list[Step], FitState]:
        """Base refit, then each effect of `add` joins (`only[name]`: fit only those parameters)."""
        progress = progress or NO_PROGRESS
        only = only or {}
        self.check_fit(add, only)
        steps = [self.step("nominal", self.nominal, progress=progress)]
        progress.expect(1)
        s0, sb = self._base_fit(progress)
        base_skip = self.base_skipped()
        if base_skip is None:
            steps.append(self.step("refit", sb.params, progress=progress))
        current, layout = sb, sb.layout
        reference = self.fitter.state(sb.params) if sb.layout else s0
        for name in add:
            entries = effect_layout(name, current.params)
            if name in only:
                entries = tuple(e for e in entries if e.path[2] in only[name])
            layout = layout + entries
            progress.expect(1)
            progress(f"fit + {name} ({', '.join(self.fitter.channels)})")
            current = self.fitter.fit(current.params, layout, reference=reference, max_iter=20, progress=progress)
            current.params = self._physical(current.params)
            steps.append(self.step(f"+ {name}", current.params, progress=progress))
        inertia = None
        if base_skip is None and self.tracking_fitter is not None:
            progress.expect(1)
            inertia = self.inertia_on_tracking(current, progress)
            if inertia["accepted"]:
                current.params = inertia["state"].params
                steps.append(self.step("inertia on tracking", current.params, progress=progress))
        before, after = steps[0], steps[-1]
        params = self._with_units(parameter_report(current))
        if inertia is not None and inertia["accepted"]:
            params["load.inertia"] = {**params["load.inertia"], "value": inertia["value"], "std": inertia["std"],
                                      "fitted_on": "tracking"}
        result = {
            "config": self.config.name,
            "runs": self.names,
            "added": list(add),
            "before": {ch: {"rms": s.rms, "relative_error": s.relative_error} for ch, s in before.stats.items()},
            "after": {ch: {"rms": s.rms, "relative_error": s.relative_error} for ch, s in after.stats.items()},
            "noise_floor": {ch: s.noise_floor for ch, s in after.stats.items()},
            "units": {ch: channel_unit(ch, self.axis) for ch in after.stats},
            "params": params,
            "skipped": self.skipped,
            "fitted_on": list(self.fitter.channels),
            **({"inertia_on_tracking": {k: v for k, v in inertia.items() if k != "state"}} if inertia else {}),
            **({"base_fit_skipped": base_skip} if base_skip else {}),
            "steps": [{"label": s.label, "channels": {ch: st.as_dict() for ch, st in s.stats.items()}} for s in steps],
        }
        return result, steps, current

    def inertia_on_tracking(self, state: FitState, progress=NO_PROGRESS) -> dict | None:
        """The load inertia refitted on the tracking channel, the other parameters held (output error
        through the closed loop: Gautier's DIDIM). None where the runs have no torque or no tracking channel.

        Why: the torque channel differentiates the band encoder's angle twice, so its noise is in the
        regressor of J a, and least squares shrinks the inertia towards zero (errors in variables: 0.4 %
        low on the backlash demo's runs). The closed-loop replay
        has its noise in the output only, and the tracking error is very sensitive to the inertia (the
        feed-forward keeps the configuration's): 1 % of it left the tracking channel at 2.5x its floor on
        the backlash demo. Returns {value, std (with the other parameters held), before, before_std,
        accepted, refused (the reasons, empty where accepted), loss, tracking_rms_before,
        tracking_rms_after (rad; m on a linear axis), state}: accepted where
        the tracking channel's cost falls, the value stays within INERTIA_TRACKING_BAND of the torque
        channel's, and no replay channel loses more than SIGNIFICANCE in BIC units (`loss`, per channel);
        otherwise the closed loop does not reproduce the runs well enough to referee, and the torque
        channel's value stands."""
        if self.tracking_fitter is None:
            return None
        tf = self.tracking_fitter
        entry = Entry("value", ("load", "inertia"))
        progress("load inertia on the tracking channel (closed loop)")
        ref = tf.state(state.params)
        # One parameter, near-quadratic: Gauss-Newton lands within its error in two or three steps; a trial that
        # does not lower the cost means the minimum is reached within the replay's resolution.
        st = tf.fit(state.params, (entry,), reference=ref, max_iter=4, max_trials=2, progress=progress)
        before = float(state.params["load"]["inertia"])
        before_std = parameter_report(state).get("load.inertia", {}).get("std", float("nan"))
        value = float(st.params["load"]["inertia"])
        std = parameter_report(st)["load.inertia"]["std"]
        # What the torque channel loses with it, in BIC units (its effective samples): the errors-in-variables bias
        # of the demo's runs costs it 1-3 units; a closed-loop model that does not reproduce the runs costs it more
        # (EMPS: 95.1 -> 91.0 kg, the force error 3.0 -> 4.4 %, a loss of 40-60).
        after = self.fitter.state(st.params, state.n_eff)
        loss = {ch: float(state.n_eff[ch] * np.log(max(after.rss[ch], 1e-300) / max(state.rss[ch], 1e-300)))
                for ch in self.fitter.channels}
        refused = []  # the conditions it fails, each with its figures
        if not st.rss["tracking"] < ref.rss["tracking"]:
            refused.append("it does not lower the tracking channel's cost")
        if abs(value - before) > INERTIA_TRACKING_BAND * abs(before):
            refused.append(f"it lies {100 * abs(value / before - 1):.1f} % from the torque channel's, beyond "
                           f"{100 * INERTIA_TRACKING_BAND:g} %")
        refused += [f"it would cost the {ch} channel {v:.1f} in BIC units (more than {SIGNIFICANCE:g})"
                    for ch, v in loss.items() if v > SIGNIFICANCE]
        return {"value": value, "std": std, "before": before, "before_std": before_std, "accepted": not refused,
                "refused": refused, "loss": loss,
                "tracking_rms_before": float(np.sqrt(ref.rss["tracking"] / ref.n["tracking"])),
                "tracking_rms_after": float(np.sqrt(st.rss["tracking"] / st.n["tracking"])), "state": st}

    def _with_units(self, report: dict) -> dict:
        """parameter_report entries with their unit on this configuration's axis."""
        return {label: {**entry, "unit": parameter_unit(label, self.axis)} for label, entry in report.items()}


def _width(layout, name: str) -> int:
    """The fit coordinates of effect `name` in `layout` (one per scalar fitted)."""
    return sum(e.width for e in layout if e.group == name)


def _only(st: FitState, channel: str) -> FitState:
    """`st` reduced to one channel (for a score on that channel alone)."""
    return dataclasses.replace(st, rss={channel: st.rss[channel]}, n={channel: st.n[channel]},
                               n_eff={channel: st.n_eff[channel]})


def _with_base(name: str) -> bool:
    """Whether candidate `name` is fitted with the base beside it (see Analysis.diagnose)."""
    effect = REGISTRY[name]
    return effect.fit_with_base or "friction_levels" in effect.hooks()


def parameter_unit(label: str, axis: str) -> str:
    """Unit of 'section.key' (configuration) or 'effect.key' (registered effect) on a rotary or linear axis."""
    head, _, key = label.partition(".")
    if head in SCHEMA and key in SCHEMA[head]:
        spec = SCHEMA[head][key]
        return spec.linear_unit if axis == "linear" else spec.rotary_unit
    if head in REGISTRY and key in REGISTRY[head].parameters:
        unit = REGISTRY[head].parameters[key].unit
        return LINEAR_EFFECT_UNITS.get(unit, unit) if axis == "linear" else unit
    return ""
