"""The loop of issue 5 as library calls: compare, diagnose, fit.

    from jaxsim.diagnosis import Analysis
    a = Analysis(load_config("test_stand"), [read_run("run.csv")])
    a.compare()       # channels, views, worst segments
    a.diagnose()      # base refit, candidates scored, `missing`
    a.fit(["backlash"])  # base + effects fitted, the steps of the loop, a configuration to write

One `Analysis` compiles one model with every candidate effect in it (at values that
leave the plant unchanged), so every step of the loop reuses one compilation.
"""

from __future__ import annotations

import dataclasses

import jax
import numpy as np

from jaxsim.config import SCHEMA, Config
from jaxsim.effects import REGISTRY
from jaxsim.mechanics import Structure
from jaxsim.model import EffectError, make_model

from .channels import Replay, channel_stats, channel_unit
from .fitting import (
    MIN_EXCESS_EXPLAINED,
    SIGNIFICANCE,
    FitState,
    Fitter,
    base_layout,
    bic_score,
    candidate_effects,
    diagnosis_effects,
    effect_layout,
    parameter_report,
)
from .signals import decimate, prepare
from .tracking import replay_tracking
from .views import ChannelSamples, channel_views, worst_segments

MAX_MISSING = 4  # effects named at most (forward selection rounds)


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
        t_max = max(float(p.t[-1] - p.t[0]) for p in self.preps)
        model, params = make_model(config, effects=diagnosis_effects(self.candidates, t_max), noise=False)
        self.model, self.nominal = model, _to_numpy(params)
        self.replay = Replay(model, self.preps, self.nominal)
        self.fitter = Fitter(self.replay)
        self.with_tracking = tracking and self.replay.has_tracking
        self.resampled = [p.name for p in self.preps if p.resampled]

    # -- channels ----------------------------------------------------------------------------
    def channels(self) -> list[str]:
        return self.replay.channels() + (["tracking"] if self.with_tracking else [])

    def _samples(self, channel, residuals) -> list[ChannelSamples]:
        ts = self.replay.decimated_time()
        th = self.replay.decimated("theta_f")
        vs = self.replay.decimated("v")
        return [ChannelSamples(p.name, channel, ts[i], th[i], vs[i], residuals[i], p.dt * p.q)
                for i, p in enumerate(self.preps)]

    def tracking_residuals(self, params) -> tuple[list, list]:
        res, meas = [], []
        for i, p in enumerate(self.preps):
            pred = replay_tracking(self.model, params, p.t, p.theta_ref)
            measured = p.theta_ref - p.theta
            keep = self.replay.keep[i]
            res.append(decimate(measured - pred, p.q)[keep])
            meas.append(decimate(measured, p.q)[keep])
        return res, meas

    def step(self, label: str, params, tracking: bool | None = None) -> Step:
        res = self.replay.residuals(params)
        stats, samples = {}, {}
        dts = [p.dt * p.q for p in self.preps]
        for ch, d in res.items():
            stats[ch] = channel_stats(ch, self.axis, d["residual"], d["measured"], dts)
            samples[ch] = self._samples(ch, d["residual"])
        if self.with_tracking if tracking is None else (tracking and self.with_tracking):
            r, m = self.tracking_residuals(params)
            stats["tracking"] = channel_stats("tracking", self.axis, r, m, dts)
            samples["tracking"] = self._samples("tracking", r)
        return Step(label, params, stats, samples)

    # -- compare -----------------------------------------------------------------------------
    def compare(self) -> tuple[dict, Step]:
        st = self.step("nominal", self.nominal)
        return self.report(st), st

    def report(self, st: Step) -> dict:
        all_samples = [s for ch in st.samples for s in st.samples[ch]]
        return {"config": self.config.name, "runs": self.names,
                "channels": {ch: s.as_dict() for ch, s in st.stats.items()},
                "worst_segments": worst_segments(all_samples)}

    def views(self, st: Step) -> dict:
        return {ch: channel_views(st.samples[ch], self.axis) for ch in st.samples}

    # -- fitting helpers -----------------------------------------------------------------------
    def _base_fit(self) -> tuple[FitState, FitState]:
        s0 = self.fitter.state(self.nominal)
        layout = base_layout(self.model, self.nominal, self.fitter.channels)
        sb = self.fitter.fit(self.nominal, layout, reference=s0, channels=("torque",))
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
    def diagnose(self) -> dict:
        s0, sb = self._base_fit()
        base_labels = self._base_labels(sb.layout)
        base_report = parameter_report(sb)
        current = self.fitter.state(sb.params)  # n_eff of the refitted residual
        layout_base = sb.layout
        selected: list[str] = []
        scored: dict[str, dict] = {}
        remaining = list(self.candidates)
        for _ in range(MAX_MISSING):
            floors = self._floor_energy(current)
            round_scores = {}
            for name in remaining:
                lay = effect_layout(name, current.params)
                if not lay:
                    continue
                st = self.fitter.fit(current.params, lay, reference=current, max_iter=6)
                k = int(st.x.size)
                score = bic_score(current, st, k)
                explained = {ch: 1.0 - st.rss[ch] / current.rss[ch] if current.rss[ch] > 0 else 0.0
                             for ch in current.rss}
                channel = max(explained, key=explained.get)
                excess = current.rss[channel] - floors[channel]
                of_excess = (current.rss[channel] - st.rss[channel]) / excess if excess > 0 else 0.0
                rep = parameter_report(st)
                round_scores[name] = {"effect": name, "channel": channel, "explained_fraction": explained[channel],
                                      "excess_explained": float(of_excess),
                                      "score": score, "significant": False,
                                      "params": {k2.split(".", 1)[1]: v["value"] for k2, v in rep.items()}}
            for name, entry in round_scores.items():
                if name not in scored or not scored[name]["significant"]:
                    scored[name] = entry
            eligible = [e for e in round_scores.values() if e["excess_explained"] >= MIN_EXCESS_EXPLAINED]
            best = max(eligible, key=lambda e: e["score"], default=None)
            if best is None or best["score"] <= SIGNIFICANCE:
                break
            best["significant"] = True
            scored[best["effect"]] = best
            selected.append(best["effect"])
            remaining.remove(best["effect"])
            # The named effects join the model; base and named effects refitted together.
            layout = layout_base + sum((effect_layout(n, current.params) for n in selected), ())
            joint = self.fitter.fit(current.params, layout, reference=current, max_iter=10)
            current = self.fitter.state(self._physical(joint.params))
        candidates = sorted(scored.values(), key=lambda e: (not e["significant"],
                                                            selected.index(e["effect"]) if e["significant"] else 0,
                                                            -e["score"]))
        st_base = self.step("refit", sb.params, tracking=False)
        st_named = self.step("+ " + ", ".join(selected), current.params, tracking=False) if selected else st_base
        return {
            "config": self.config.name,
            "runs": self.names,
            "base_fit": {"params": {k: base_report[k] for k in base_report if k in base_labels},
                         "before": {ch: self._rms_rel(s0, ch) for ch in s0.rss},
                         "after": {ch: st_base.stats[ch].as_dict() for ch in st_base.stats}},
            "channels": {ch: s.as_dict() for ch, s in st_base.stats.items()},
            "candidates": candidates,
            "missing": selected,
            # The channels once the named effects are fitted with the base (the last selection round).
            "fitted": {ch: s.as_dict() for ch, s in st_named.stats.items()},
        }

    def _floor_energy(self, st: FitState) -> dict[str, float]:
        """n floor^2 per channel: the residual energy a perfect model would leave."""
        return st.floor_energy

    def _rms_rel(self, st: FitState, ch: str) -> dict:
        meas = np.concatenate(self.replay.reduce(np.concatenate(self.replay.measured_full(ch, st.params)), ch))
        return {"rms": float(np.sqrt(st.rss[ch] / st.n[ch])), "relative_error": float(np.sqrt(st.rss[ch]) / np.linalg.norm(meas))}

    # -- fit ---------------------------------------------------------------------------------
    def fit(self, add: list[str], only: dict[str, tuple[str, ...]] | None = None) -> tuple[dict, list[Step], FitState]:
        """Base refit, then each effect of `add` joins (`only[name]`: fit only those parameters)."""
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
        steps = [self.step("nominal", self.nominal)]
        s0, sb = self._base_fit()
        steps.append(self.step("refit", sb.params))
        current, layout = sb, sb.layout
        reference = self.fitter.state(sb.params)
        for name in add:
            entries = effect_layout(name, current.params)
            if name in only:
                entries = tuple(e for e in entries if e.path[2] in only[name])
            layout = layout + entries
            current = self.fitter.fit(current.params, layout, reference=reference, max_iter=20)
            current.params = self._physical(current.params)
            steps.append(self.step(f"+ {name}", current.params))
        before, after = steps[0], steps[-1]
        result = {
            "config": self.config.name,
            "runs": self.names,
            "added": list(add),
            "before": {ch: {"rms": s.rms, "relative_error": s.relative_error} for ch, s in before.stats.items()},
            "after": {ch: {"rms": s.rms, "relative_error": s.relative_error} for ch, s in after.stats.items()},
            "noise_floor": {ch: s.noise_floor for ch, s in after.stats.items()},
            "units": {ch: channel_unit(ch, self.axis) for ch in after.stats},
            "params": parameter_report(current),
            "steps": [{"label": s.label, "channels": {ch: st.as_dict() for ch, st in s.stats.items()}} for s in steps],
        }
        return result, steps, current
