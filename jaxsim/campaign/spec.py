"""Campaign files: a TOML description of a Monte-Carlo campaign, parsed and checked.

A campaign file (every key optional; an empty file is the default sky sweep)::

    name = "sky-sweep"
    config = "micado"            # shipped configuration name, or a TOML path (relative to this file)
    n = 5000                     # scenarios (sobol); grid: a multiple of the grid size
    seed = 0                     # Sobol scrambling and the sensor-noise keys
    sampling = "sobol"           # sobol | grid
    exposure = 120.0             # s, the evaluated window
    pre_roll = 10.0              # s tracked before the exposure (start transient, not evaluated)
    zenith_limit = 1.5           # deg; a track closer to the zenith is flagged
    on_zenith = "skip"           # skip: flag without simulating | simulate: simulate and flag
    max_zenith_distance = 70.0   # deg; a track lower in the sky is flagged and not simulated
    compensation = "none"        # none | lugre
    tick = "specialised"         # specialised: the parameters the scenarios share compiled in | general
    noise = true                 # sensor noise
    refraction = false           # the preset track follows the apparent (refracted) altitude
    lanes = 0                    # scenarios per compiled call (part of the results' bits); 0: from n and the devices
    chunk_size = 0               # scenarios per chunk file; 0: from n, the devices and the available memory

    [space]                      # absent: the default sky sweep; present: only these vary
    dec = { min = -80.0, max = 20.0 }       # sampled (sobol), or drawn per grid point (grid)
    ha = { min = -3.0, max = 3.0, points = 13 }   # grid axis: linspace (sampling = "grid" only)
    friction_factor = { values = [1, 2, 4] }      # grid axis, or a uniform pick (sobol)
    backlash_width = 10.0                   # fixed

The scenario variables (`VARIABLES`) have units of their own (deg, h, arcsec, s,
relative factors); docs/campaigns.md explains each one and how it enters the model.
Besides them, any parameter of a registered effect (jaxsim.effects, a user's included) is a
variable by its path, in the effect's own (SI) unit and bounds, neutral at its default::

    [space]
    "friction_asymmetry.coulomb" = { min = 0.0, max = 0.1 }
    "encoder_error.cos[1]" = 1e-6          # element 1 (k = 2) of an array parameter

    [space.mesh_ripple]                    # or as a table per effect
    "amplitude[0]" = { min = 0.0, max = 20.0 }

An effect of the user's own (a Python file, docs/extending.md) is loaded before [space] is read,
with `derot campaign --effect-file FILE.py` or in the file (paths relative to it; sha256 optional,
checked where given); campaign.json records the files and their hashes, and Dask workers load
them before their first chunk::

    effect_files = ["cable_wrap.py"]
    [space]
    "cable_wrap.stiffness" = { min = 0.0, max = 500.0 }

Every error names the file and the key (`space.dec.min`, `exposure`, ...).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import re
import tomllib
from pathlib import Path
from typing import Any


class CampaignError(ValueError):
    """A campaign file or option that cannot be used; the message names the key."""


@dataclasses.dataclass(frozen=True)
class Variable:
    unit: str  # the campaign file's unit
    nominal: float  # value when the variable is not in [space]
    lower: float  # allowed range, inclusive
    upper: float
    meaning: str
    sets: tuple[str, ...] = ()  # effect parameters it sets ("backlash.width"; a path variable on them conflicts)
    path: tuple[str, str, int | None] | None = None  # a path variable: (effect, parameter, element or None)


HARMONICS = (1, 2, 3, 4)  # position_friction carries harmonics k = 1..4 (jaxsim/effects/position_friction.py)

# The scenario space. Order matters only for the columns of the Sobol design (it is fixed here, so
# the design does not depend on the order of the keys in a file).
VARIABLES: dict[str, Variable] = {
    "dec": Variable("deg", -30.0, -90.0, 90.0, "target declination"),
    "ha": Variable("h", -1.0, -12.0, 12.0, "hour angle at the start of the exposure"),
    "coulomb_scale": Variable("1", 1.0, 0.0, 100.0, "factor on the Coulomb level Fc (the seed's +-20 %: 0.8..1.2)"),
    "stiction_scale": Variable("1", 1.0, 0.0, 100.0, "factor on the static (breakaway) level Fs"),
    "viscous_scale": Variable("1", 1.0, 0.0, 100.0, "factor on the viscous coefficient Fv"),
    "friction_factor": Variable("1", 1.0, 0.0, 100.0,
                                "friction-simulator factor on Fc, Fs and Fv together (effect friction_scale; "
                                "the seed's test stand went up to 4x)", ("friction_scale.factor",)),
    **{f"position_friction_amplitude_{k}": Variable(
        "1", 0.0, 0.0, 0.99, f"relative amplitude A_{k} of the k = {k} harmonic of Fc and Fs in bearing angle: "
                             f"levels x (1 + sum_k A_k cos(k theta - phi_k)) (effect position_friction)",
        tuple(f"position_friction.{p}" for p in ("coulomb_cos", "coulomb_sin", "stiction_cos", "stiction_sin")))
       for k in HARMONICS},
    **{f"position_friction_phase_{k}": Variable("deg", 0.0, -720.0, 720.0, f"phase phi_{k} of that harmonic",
                                                tuple(f"position_friction.{p}" for p in
                                                      ("coulomb_cos", "coulomb_sin", "stiction_cos", "stiction_sin")))
       for k in HARMONICS},
    "backlash_width": Variable("arcsec", 0.0, 0.0, 3600.0, "free play of the pinion/gear mesh at the bearing "
                                                           "(effect backlash)", ("backlash.width",)),
    "backlash_contact": Variable("1", 0.0, -1.0, 1.0, "where in the gap the run starts: -1 negative flank, "
                                                      "0 centred, +1 positive flank", ("backlash.initial_contact",)),
    "pointing_error": Variable("arcsec", 0.0, -3600.0, 3600.0, "declination error of the preset track "
                                                               "(seed eq. 22)"),
    "start_delay": Variable("s", 0.0, -600.0, 600.0, "time offset of the preset track (seed eq. 23, as "
                                                     "jaxsim.trajectory.commanded_minus_true_field)"),
    "friction_drift": Variable("1", 0.0, -0.9, 10.0,
                               "relative change of the friction levels Fc, Fs, Fv over the exposure, a linear "
                               "ramp from its start (effect friction_scale's time profile; seed 6.3.3.1: "
                               "friction changes with deformations of the platform)",
                               ("friction_scale.profile_time", "friction_scale.profile_factor")),
    "friction_step": Variable("1", 0.0, -0.9, 10.0,
                              "relative step of the friction levels in the middle of the exposure, within one "
                              "controller period (the friction simulator's steps, seed 6.3.3.1)",
                              ("friction_scale.profile_time", "friction_scale.profile_factor")),
    "slew_angle": Variable("deg", 0.0, -180.0, 180.0,
                           "the derotator starts this far from the preset track, at rest, and slews onto it "
                           "during the pre-roll (a minimum-jerk move; settle_time reports when it is on track)"),
    "slew_rate": Variable("deg/s", 3.0, 0.01, 10.0, "peak rate of that slew (the move lasts 1.875 |slew_angle| / "
                                                    "slew_rate; issue 13: up to 3 deg/s)"),
    "support_stiffness": Variable("N m/rad", 0.0, 0.0, 1.0e12,
                                  "torsional stiffness k_S of the bearing support (0: the configuration's; "
                                  "micado's 3e8 is an estimate from a modal analysis, seed 4.6); its damping "
                                  "follows at a constant damping ratio, d_S x sqrt(k_S / k_S,config)"),
    "anti_backlash": Variable("1", 0.0, 0.0, 1.0,
                              ">= 0.5: MICADO's anti-backlash arrangement (seed Table 14: four drive units, "
                              "preloaded against each other) holds the mesh in contact, no free play: "
                              "backlash_width is ignored; < 0.5: the free gap of backlash_width (the test "
                              "stand's)", ("backlash.width",)),
    "velocity_gain_scale": Variable("1", 1.0, 0.01, 100.0,
                                    "factor on the velocity loop's gains Kv and Ki together (its PI corner "
                                    "kept): below ~0.3 on micado Kv nears the steepest Stribeck slope "
                                    "(Fs - Fc) / vs and the loop may fall into a stick-slip limit cycle "
                                    "(configs/micado.toml: Kv = 3.3 x that slope)"),
    "encoder_graduation_error": Variable("arcsec", 0.0, 0.0, 60.0,
                                         "amplitude of the band encoder's graduation error at its base order "
                                         "(effect encoder_error: cos[0], at encoder_error.order; seed 5: "
                                         "arcsec-level per read head, ~0.3 arcsec with six heads)",
                                         ("encoder_error.cos",)),
}

# The default sky sweep's space, its *base distribution*: the observable sky around the zenith (ELT,
# latitude -24.6 deg) and what the derotator may meet there. Sources in campaigns/sky_sweep.toml, which
# holds the same; the assumptions without a source are marked there.
DEFAULT_SPACE: dict[str, Any] = {
    "dec": {"min": -80.0, "max": 20.0},
    "ha": {"min": -3.0, "max": 3.0},
    "coulomb_scale": {"min": 0.8, "max": 1.2},
    "stiction_scale": {"min": 0.8, "max": 1.2},
    "friction_factor": {"min": 1.0, "max": 4.0},
    "friction_drift": {"min": -0.1, "max": 0.1},
    "friction_step": {"values": [0.0] * 9 + [0.5]},
    "position_friction_amplitude_1": {"min": 0.0, "max": 0.1},
    "position_friction_phase_1": {"min": 0.0, "max": 360.0},
    "position_friction_amplitude_4": {"min": 0.0, "max": 0.1},
    "position_friction_phase_4": {"min": 0.0, "max": 360.0},
    "backlash_width": {"min": 0.0, "max": 20.0},
    "anti_backlash": {"values": [0.0, 1.0]},
    "pointing_error": {"min": -1.0, "max": 1.0},
    "start_delay": {"min": 0.0, "max": 1.0},
    "slew_angle": {"min": -10.0, "max": 10.0},
    "encoder_graduation_error": {"min": 0.0, "max": 0.3},
    "encoder_error.order": 500.0,
}
# Its strata, sampled densely where the derotator struggles (issue 13; the counts add up to n).
DEFAULT_STRATA: list[dict[str, Any]] = [
    {"name": "near_zenith", "n": 1000, "where": {"min_zenith_distance": {"min": 1.5, "max": 5.0}}},
    {"name": "rate_reversal", "n": 800, "where": {"min_abs_field_rate": {"max": 1e-5}}},
    {"name": "friction_step", "n": 800, "where": {"friction_change": {"min": 0.25}}},
    {"name": "high_friction", "n": 1000, "where": {"friction_factor": {"min": 2.5}}},
    {"name": "rest", "n": 1400},
]
DEFAULT_MARGINS = {"margin_worst": 3, "margin_regular": 24}

_PATH = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)\.([A-Za-z_][A-Za-z0-9_]*)(?:\[(\d+)\])?$")


def path_variable(name: str) -> Variable | str:
    """The Variable of an effect-parameter path ("EFFECT.PARAM" or "EFFECT.PARAM[i]"), or a message saying
    why `name` is not one."""
    from ..effects import REGISTRY

    m = _PATH.match(name)
    if not m:
        return "not a known variable nor an effect parameter path EFFECT.PARAM or EFFECT.PARAM[i]"
    effect, param, index = m.group(1), m.group(2), m.group(3)
    if effect not in REGISTRY:
        return (f"no effect '{effect}' (registered: {', '.join(sorted(REGISTRY))}; an effect of your own: "
                "derot campaign --effect-file FILE.py, or effect_files in the campaign file)")
    spec = REGISTRY[effect].parameters.get(param)
    if spec is None:
        return f"effect '{effect}' has no parameter '{param}' (it has: {', '.join(REGISTRY[effect].parameters)})"
    default = spec.default
    if isinstance(default, tuple):
        if index is None:
            return (f"{effect}.{param} is an array of {len(default)}: name one element, "
                    f"{effect}.{param}[0] .. [{len(default) - 1}]")
        # The configuration's array may be longer than the default (a fitted time profile): the index is
        # checked against it when the campaign is planned; past the default, the last element is the nominal.
        i = int(index)
        nominal = float(default[min(i, len(default) - 1)])
    else:
        if index is not None:
            return f"{effect}.{param} is a number, not an array"
        i = None
        nominal = float(default)
    lo, hi = spec.bounds
    return Variable(spec.unit, nominal, lo, hi, f"{spec.meaning} (effect {effect})", (f"{effect}.{param}",),
                    (effect, param, i))


def variable(name: str) -> Variable:
    """The Variable of a named scenario variable or of an effect-parameter path."""
    if name in VARIABLES:
        return VARIABLES[name]
    var = path_variable(name)
    if isinstance(var, str):
        raise KeyError(f"unknown scenario variable '{name}': {var}")
    return var


# Quantities of a scenario a stratum's condition may name, besides the design's variables: computed from
# the design alone, analytically (jaxsim.campaign.sampling.classify), before anything is simulated.
DERIVED = {
    "min_zenith_distance": ("deg", "smallest zenith distance of the preset track over the exposure"),
    "max_zenith_distance": ("deg", "largest zenith distance of the preset track over the exposure"),
    "min_abs_field_rate": ("rad/s", "smallest |field-rotation rate| over the exposure (0: the rate reverses)"),
    "friction_change": ("1", "max(|friction_drift|, |friction_step|)"),
}


@dataclasses.dataclass(frozen=True)
class Condition:
    """lower <= quantity < upper (a design variable or a DERIVED quantity, in its unit)."""

    quantity: str
    lower: float = -math.inf
    upper: float = math.inf

    def to_dict(self) -> dict:
        return {k: v for k, v in (("min", self.lower), ("max", self.upper)) if math.isfinite(v)}


@dataclasses.dataclass(frozen=True)
class Stratum:
    """A region of the scenario space sampled with its own count. A scenario belongs to the first stratum
    whose `where` holds (any of its alternatives, each all of its conditions); the last stratum has no
    `where` and takes the rest."""

    name: str
    n: int
    where: tuple[tuple[Condition, ...], ...] = ()  # alternatives (or) of conditions (and); (): the rest

    def to_dict(self) -> dict:
        d: dict[str, Any] = {"name": self.name, "n": self.n}
        if self.where:
            alts = [{c.quantity: c.to_dict() for c in alt} for alt in self.where]
            d["where"] = alts[0] if len(alts) == 1 else alts
        return d


DEFAULT_NAME = "sky-sweep"
DEFAULT_DESCRIPTION = ("the default sky sweep: the observable sky x friction (1-4x, drifts, steps) x slews x "
                       "backlash arrangement on the micado configuration, stratified towards the hard cases")

SAMPLINGS = ("sobol", "grid", "stratified")
ON_ZENITH = ("skip", "simulate")
# specialised: the parameters every scenario shares compiled into the tick as constants (jaxsim.specialise; the
# same results to rounding, a different program, so part of the results' bits); general: every parameter a
# run-time argument.
TICKS = ("specialised", "general")


@dataclasses.dataclass(frozen=True)
class Axis:
    """How one scenario variable varies: fixed, a range (sampled / drawn), a grid axis or a value list."""

    name: str
    value: float | None = None  # fixed
    min: float | None = None  # range
    max: float | None = None
    points: int | None = None  # range as a grid axis (linspace)
    values: tuple[float, ...] | None = None  # listed values

    @property
    def kind(self) -> str:
        if self.value is not None:
            return "fixed"
        if self.values is not None:
            return "values"
        return "grid" if self.points is not None else "range"

    def grid_values(self) -> tuple[float, ...]:
        if self.values is not None:
            return self.values
        return tuple(float(x) for x in _linspace(self.min, self.max, self.points))

    def extremes(self) -> tuple[float, float]:
        if self.kind == "fixed":
            return self.value, self.value
        if self.kind == "values":
            return min(self.values), max(self.values)
        return self.min, self.max

    def to_dict(self) -> Any:
        if self.kind == "fixed":
            return self.value
        if self.kind == "values":
            return {"values": list(self.values)}
        d = {"min": self.min, "max": self.max}
        if self.points is not None:
            d["points"] = self.points
        return d


def _linspace(a, b, n):
    return [a + (b - a) * i / (n - 1) for i in range(n)]


@dataclasses.dataclass(frozen=True)
class CampaignSpec:
    """A parsed campaign; the same spec (and configuration) gives the same results, bit for bit."""

    name: str = DEFAULT_NAME
    description: str = DEFAULT_DESCRIPTION
    config: str = "micado"
    n: int = 5000
    seed: int = 0
    sampling: str = "sobol"
    draws: int = 1  # grid: scenarios per grid point (n / grid size)
    exposure: float = 120.0  # s
    pre_roll: float = 10.0  # s
    zenith_limit: float = 1.5  # deg
    on_zenith: str = "skip"
    max_zenith_distance: float = 70.0  # deg
    compensation: str = "none"
    tick: str = "specialised"  # TICKS
    noise: bool = True
    refraction: bool = False
    lanes: int = 0  # 0: automatic (layout.auto_lanes: from n and the devices), resolved before the run and recorded
    chunk_size: int = 0  # 0: auto (not part of the results, nor of the hash)
    space: tuple[Axis, ...] = ()
    strata: tuple[Stratum, ...] = ()  # sampling = "stratified": the regions, each with its count
    pool: int = 262_144  # stratified: candidates drawn from the space to fill the strata and weigh them (2^18)
    margin_worst: int = 0  # per stratum (or of the campaign), the worst scenarios whose margins are searched
    margin_regular: int = 0  # ... and every (n / margin_regular)-th scenario besides
    margin_factor_max: float = 8.0  # the failing friction factor is searched up to this (above: inf)
    source: str = "default"  # where it came from (not part of the hash)
    # the user's effect files (resolved path, sha256) loaded before [space] is read (--effect-file, the file's
    # effect_files); a Dask worker loads them before its first chunk
    effect_files: tuple[tuple[str, str], ...] = ()

    def axis(self, name: str) -> Axis:
        for a in self.space:
            if a.name == name:
                return a
        return Axis(name, value=variable(name).nominal)

    def variables(self) -> list[str]:
        """The campaign's variables: every one of VARIABLES, in that order, then the effect-parameter paths
        of [space] in sorted order (appended: a design without them keeps its columns)."""
        return list(VARIABLES) + sorted(a.name for a in self.space if a.name not in VARIABLES)

    def axes(self) -> list[Axis]:
        """One axis per variable of `variables()`, in that order (the unlisted ones fixed at nominal)."""
        return [self.axis(name) for name in self.variables()]

    def grid_axes(self) -> list[Axis]:
        return [a for a in self.axes() if a.kind in ("grid", "values")] if self.sampling == "grid" else []

    def grid_size(self) -> int:
        return math.prod(len(a.grid_values()) for a in self.grid_axes())

    def to_dict(self) -> dict:
        """The spec as plain data (campaign.json, results attributes); `from_dict` reads it back."""
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name not in ("space", "strata")}
        d["space"] = {a.name: a.to_dict() for a in self.space}
        if self.strata:
            d["strata"] = [st.to_dict() for st in self.strata]
        d.pop("effect_files")
        if self.effect_files:  # (absent without: the hash of a campaign of the shipped effects is unchanged)
            d["effect_files"] = [{"path": path, "sha256": sha} for path, sha in self.effect_files]
        return d

    def hash_dict(self) -> dict:
        """What the results depend on: everything but chunk_size and source."""
        d = self.to_dict()
        d.pop("chunk_size")
        d.pop("source")
        if d["tick"] == "general":  # (absent: the hash of results written before the key existed is unchanged)
            d.pop("tick")
        return d


def spec_hash(spec: CampaignSpec, config_fingerprint: str) -> str:
    """sha256 over the spec (less chunk_size, source) and the configuration's content."""
    text = json.dumps({"spec": spec.hash_dict(), "config": config_fingerprint}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


# ------------------------------------------------------------------------------------------ parsing

_TOP = {f.name for f in dataclasses.fields(CampaignSpec)} - {"space", "source", "strata"} | {"space", "strata"}


def load_effect_files(entries: Any, origin: str, base_dir: Path | None = None) -> tuple[tuple[str, str], ...]:
    """Load a campaign's effect files (`effect_files = ["my_effect.py", { path = "...", sha256 = "..." }]`,
    paths relative to `base_dir`, default the working directory), each checked against its sha256 where
    given: ((resolved path, sha256), ...)."""
    from ..effects.parameters import EffectError
    from ..effects.user_files import file_sha256, load_effect_file

    if not isinstance(entries, (list, tuple)):
        raise CampaignError(f"{_where(origin, 'effect_files')} must be a list of effect files "
                            '(["my_effect.py"] or [{ path = "my_effect.py", sha256 = "..." }])')
    out: dict[str, str] = {}
    for i, item in enumerate(entries):
        key = f"effect_files[{i}]"
        if isinstance(item, str):
            item = {"path": item}
        if not isinstance(item, dict) or not isinstance(item.get("path"), str) or set(item) - {"path", "sha256"}:
            raise CampaignError(f"{_where(origin, key)} must be a path or {{ path = \"...\", sha256 = \"...\" }}, "
                                f"got {item!r}")
        path = Path(item["path"]).expanduser()
        if not path.is_absolute():
            path = Path(base_dir or ".") / path
        path = path.resolve()
        if not path.is_file():
            raise CampaignError(f"{_where(origin, key)}: {path}: no such effect file")
        sha = file_sha256(path)
        if item.get("sha256") not in (None, sha):
            raise CampaignError(f"{_where(origin, key)}: {path} changed since the campaign was written: its sha256 is "
                                f"{sha}, the campaign records {item['sha256']}")
        try:
            load_effect_file(path)
        except EffectError as exc:
            raise CampaignError(f"{_where(origin, key)}: {exc}") from None
        out[str(path)] = sha
    return tuple(out.items())


def _where(origin, key):
    return f"{origin}: {key}"


def _number(origin, key, value, integer=False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        kind = "a whole number" if integer else "a number"
        raise CampaignError(f"{_where(origin, key)} must be {kind}, got {value!r}")
    if not math.isfinite(value):
        raise CampaignError(f"{_where(origin, key)} must be finite, got {value!r}")
    if integer and value != int(value):
        raise CampaignError(f"{_where(origin, key)} must be a whole number, got {value!r}")
    return int(value) if integer else float(value)


def _choice(origin, key, value, allowed):
    if value not in allowed:
        raise CampaignError(f"{_where(origin, key)} must be one of {', '.join(allowed)}, got {value!r}")
    return value


def _axis(origin: str, name: str, raw: Any, sampling: str) -> Axis:
    key = f"space.{name}"
    var = variable(name)

    def bounded(k, x):
        if not var.lower <= x <= var.upper:
            raise CampaignError(f"{_where(origin, k)} = {x!r} {var.unit} is outside the allowed "
                                f"[{var.lower}, {var.upper}] {var.unit} ({var.meaning})")
        return x

    if not isinstance(raw, dict):
        return Axis(name, value=bounded(key, _number(origin, key, raw)))
    unknown = sorted(set(raw) - {"min", "max", "points", "values"})
    if unknown:
        raise CampaignError(f"{_where(origin, key)}: unknown key '{unknown[0]}' (a variable is a number, "
                            "{ min, max }, { min, max, points } or { values = [...] })")
    if "values" in raw:
        if set(raw) - {"values"}:
            raise CampaignError(f"{_where(origin, key)}: 'values' excludes min, max and points")
        vals = raw["values"]
        if not isinstance(vals, list) or not vals:
            raise CampaignError(f"{_where(origin, key + '.values')} must be a non-empty list of numbers")
        return Axis(name, values=tuple(bounded(f"{key}.values", _number(origin, f"{key}.values", v)) for v in vals))
    for k in ("min", "max"):
        if k not in raw:
            raise CampaignError(f"{_where(origin, key)}: '{k}' missing (a range needs min and max)")
    lo = bounded(f"{key}.min", _number(origin, f"{key}.min", raw["min"]))
    hi = bounded(f"{key}.max", _number(origin, f"{key}.max", raw["max"]))
    if not lo < hi:
        raise CampaignError(f"{_where(origin, key)}: min ({lo}) must be < max ({hi})")
    points = None
    if "points" in raw:
        if sampling != "grid":
            raise CampaignError(f"{_where(origin, key + '.points')}: points need sampling = \"grid\" "
                                f"(sampling is \"{sampling}\")")
        points = _number(origin, f"{key}.points", raw["points"], integer=True)
        if points < 2:
            raise CampaignError(f"{_where(origin, key + '.points')} must be >= 2, got {points}")
    return Axis(name, min=lo, max=hi, points=points)


_AXIS_KEYS = {"min", "max", "points", "values"}


def _flatten_space(space: dict, origin: str) -> dict:
    """[space.EFFECT] tables read as "EFFECT.PARAM" keys: a table named after a registered effect, or any
    table without axis keys, is a table of variables. The same variable given twice is refused."""
    from ..effects import REGISTRY

    out = {}
    for name, raw in space.items():
        table = isinstance(raw, dict) and name not in VARIABLES and raw and \
            (name in REGISTRY or not (set(raw) & _AXIS_KEYS))
        for key, value in ({f"{name}.{sub}": v for sub, v in raw.items()} if table else {name: raw}).items():
            if key in out:
                raise CampaignError(f"{_where(origin, 'space.' + key)} is given twice")
            out[key] = value
    return out


def _check_conflicts(origin: str, space: dict) -> None:
    """Two variables of [space] that set the same effect parameter element are refused."""
    claimed: dict[tuple, str] = {}
    for name in space:
        var = variable(name)
        if var.path is not None:
            effect, param, index = var.path
            targets = [(f"{effect}.{param}", index)]
        else:
            targets = [(t, None) for t in var.sets]
        for target, index in targets:
            for (other_target, other_index), other in claimed.items():
                if other_target == target and (index is None or other_index is None or index == other_index) \
                        and other != name and not (name in VARIABLES and other in VARIABLES):
                    raise CampaignError(f"{_where(origin, 'space.' + name)}: sets {target} as "
                                        f"space.{other} does; give one of them")
            claimed[(target, index)] = name


def parse_spec(data: dict, origin: str = "campaign", base_dir: Path | None = None) -> CampaignSpec:
    """A checked CampaignSpec from the TOML table `data` (CampaignError names the key)."""
    unknown = sorted(set(data) - _TOP)
    if unknown:
        raise CampaignError(f"{origin}: unknown key '{unknown[0]}' (allowed: {', '.join(sorted(_TOP))})")
    d = CampaignSpec()
    kw: dict[str, Any] = {"source": origin}
    if "effect_files" in data:  # first: [space] (and the configuration) may name their effects
        kw["effect_files"] = load_effect_files(data["effect_files"], origin, base_dir)
    if "space" in data:  # not the default sky sweep: named after the file unless it says otherwise
        kw["name"] = Path(origin).stem if origin.endswith(".toml") else "campaign"
        kw["description"] = ""
    for key in ("name", "description", "config"):
        if key in data:
            if not isinstance(data[key], str) or (key != "description" and not data[key].strip()):
                raise CampaignError(f"{_where(origin, key)} must be a non-empty string")
            kw[key] = data[key]
    if "config" in kw:
        kw["config"] = resolve_config(kw["config"], base_dir)
    for key in ("noise", "refraction"):
        if key in data:
            if not isinstance(data[key], bool):
                raise CampaignError(f"{_where(origin, key)} must be true or false, got {data[key]!r}")
            kw[key] = data[key]
    kw["sampling"] = _choice(origin, "sampling", data.get("sampling", d.sampling), SAMPLINGS)
    kw["on_zenith"] = _choice(origin, "on_zenith", data.get("on_zenith", d.on_zenith), ON_ZENITH)
    from ..model import COMPENSATIONS  # here: the module imports no JAX (a command's --help reads its defaults)

    kw["compensation"] = _choice(origin, "compensation", data.get("compensation", d.compensation), COMPENSATIONS)
    kw["tick"] = _choice(origin, "tick", data.get("tick", d.tick), TICKS)
    for key in ("n", "seed", "draws", "lanes", "chunk_size", "pool", "margin_worst", "margin_regular"):
        if key in data:
            kw[key] = _number(origin, key, data[key], integer=True)
    for key in ("exposure", "pre_roll", "zenith_limit", "max_zenith_distance", "margin_factor_max"):
        if key in data:
            kw[key] = _number(origin, key, data[key])
    if "space" in data:
        space = data["space"]
        if not isinstance(space, dict) or not space:
            raise CampaignError(f"{_where(origin, 'space')} must be a table of scenario variables")
    else:  # the default sky sweep: its space, strata and margins, unless the file says otherwise
        space = DEFAULT_SPACE
        if "sampling" not in data:
            kw["sampling"] = "stratified"
            data = {"strata": DEFAULT_STRATA, **data}
            for key, value in DEFAULT_MARGINS.items():
                kw.setdefault(key, value)
    space = _flatten_space(space, origin)
    for name in sorted(set(space) - set(VARIABLES)):
        var = path_variable(name)
        if isinstance(var, str):
            raise CampaignError(f"{_where(origin, 'space.' + name)}: unknown scenario variable: {var} "
                                f"(known: {', '.join(VARIABLES)})")
    _check_conflicts(origin, space)
    names = list(VARIABLES) + sorted(n for n in space if n not in VARIABLES)
    kw["space"] = tuple(_axis(origin, name, space[name], kw["sampling"]) for name in names if name in space)
    if "strata" in data:
        if kw["sampling"] != "stratified":
            raise CampaignError(f"{_where(origin, 'strata')}: strata need sampling = \"stratified\" "
                                f"(sampling is \"{kw['sampling']}\")")
        kw["strata"] = _strata(origin, data["strata"], names)
        if "n" not in data:
            kw["n"] = sum(st.n for st in kw["strata"])
    elif kw["sampling"] == "stratified":
        raise CampaignError(f"{_where(origin, 'sampling')}: \"stratified\" needs [[strata]] tables")
    return check_spec(dataclasses.replace(d, **kw), origin, n_given="n" in data, draws_given="draws" in data)


def _strata(origin: str, raw: Any, names: list[str]) -> tuple[Stratum, ...]:
    """[[strata]]: name, n, where = { QUANTITY = { min, max } ... } or a list of such tables (any of them)."""
    if not isinstance(raw, list) or not raw or not all(isinstance(t, dict) for t in raw):
        raise CampaignError(f"{_where(origin, 'strata')} must be an array of tables ([[strata]])")
    quantities = set(names) | set(DERIVED)
    out, seen = [], set()
    for i, table in enumerate(raw):
        key = f"strata[{i}]"
        unknown = sorted(set(table) - {"name", "n", "where"})
        if unknown:
            raise CampaignError(f"{_where(origin, key)}: unknown key '{unknown[0]}' (allowed: name, n, where)")
        name = table.get("name")
        if not isinstance(name, str) or not name.strip() or name in seen:
            raise CampaignError(f"{_where(origin, key + '.name')} must be a non-empty string, unique "
                                f"(got {name!r})")
        seen.add(name)
        if "n" not in table:
            raise CampaignError(f"{_where(origin, key)}: 'n' missing (scenarios of the stratum)")
        n = _number(origin, f"{key}.n", table["n"], integer=True)
        if n < 1:
            raise CampaignError(f"{_where(origin, key + '.n')} must be >= 1, got {n}")
        where = table.get("where")
        last = i == len(raw) - 1
        if last != (where is None):
            raise CampaignError(f"{_where(origin, key)}: " + ("the last stratum takes the rest: no 'where'" if last
                                else "'where' missing (only the last stratum, the rest, has none)"))
        alts = []
        for j, alt in enumerate([] if where is None else (where if isinstance(where, list) else [where])):
            k2 = f"{key}.where" + (f"[{j}]" if isinstance(where, list) else "")
            if not isinstance(alt, dict) or not alt:
                raise CampaignError(f"{_where(origin, k2)} must be a table QUANTITY = {{ min, max }}")
            conds = []
            for q, rng in alt.items():
                if q not in quantities:
                    raise CampaignError(f"{_where(origin, f'{k2}.{q}')}: unknown quantity (a variable of the "
                                        f"campaign or one of {', '.join(DERIVED)})")
                if not isinstance(rng, dict) or not rng or set(rng) - {"min", "max"}:
                    raise CampaignError(f"{_where(origin, f'{k2}.{q}')} must be {{ min = .., max = .. }} "
                                        "(either or both)")
                lo = _number(origin, f"{k2}.{q}.min", rng["min"]) if "min" in rng else -math.inf
                hi = _number(origin, f"{k2}.{q}.max", rng["max"]) if "max" in rng else math.inf
                if not lo < hi:
                    raise CampaignError(f"{_where(origin, f'{k2}.{q}')}: min ({lo}) must be < max ({hi})")
                conds.append(Condition(q, lo, hi))
            alts.append(tuple(conds))
        out.append(Stratum(name, n, tuple(alts)))
    return tuple(out)


def _scaled_strata(strata: tuple[Stratum, ...], n: int) -> tuple[Stratum, ...]:
    """The strata's counts scaled to n in all (largest remainders; each keeps >= 1)."""
    total = sum(st.n for st in strata)
    if n < len(strata):
        raise CampaignError(f"n = {n} is fewer than the {len(strata)} strata (each needs >= 1 scenario)")
    raw = [st.n * n / total for st in strata]
    counts = [max(1, math.floor(x)) for x in raw]
    order = sorted(range(len(strata)), key=lambda i: counts[i] - raw[i])
    i = 0
    while sum(counts) != n:
        j = order[i % len(order)]
        step = 1 if sum(counts) < n else -1
        if counts[j] + step >= 1:
            counts[j] += step
        i += 1
    return tuple(dataclasses.replace(st, n=c) for st, c in zip(strata, counts, strict=True))


def check_spec(spec: CampaignSpec, origin: str = "campaign", n_given: bool = True,
               draws_given: bool = True) -> CampaignSpec:
    """Value checks (also after command-line overrides); resolves n and draws for grids."""
    if spec.seed < 0:
        raise CampaignError(f"{_where(origin, 'seed')} must be >= 0, got {spec.seed}")
    if spec.lanes < 0:
        raise CampaignError(f"{_where(origin, 'lanes')} must be >= 1, or 0 (automatic), got {spec.lanes}")
    if spec.chunk_size < 0 or (spec.chunk_size and spec.lanes and spec.chunk_size % spec.lanes):
        raise CampaignError(f"{_where(origin, 'chunk_size')} must be 0 (auto) or a positive multiple of lanes "
                            f"({spec.lanes}), got {spec.chunk_size}")
    if not spec.exposure > 0:
        raise CampaignError(f"{_where(origin, 'exposure')} must be > 0 s, got {spec.exposure}")
    if spec.pre_roll < 0:
        raise CampaignError(f"{_where(origin, 'pre_roll')} must be >= 0 s, got {spec.pre_roll}")
    if spec.exposure + spec.pre_roll > 12 * 3600:
        raise CampaignError(f"{_where(origin, 'exposure')}: pre_roll + exposure must not exceed 12 h")
    if not 0 <= spec.zenith_limit < 90:
        raise CampaignError(f"{_where(origin, 'zenith_limit')} must lie in [0, 90) deg, got {spec.zenith_limit}")
    if not spec.zenith_limit < spec.max_zenith_distance <= 90:
        raise CampaignError(f"{_where(origin, 'max_zenith_distance')} must lie in (zenith_limit, 90] deg, "
                            f"got {spec.max_zenith_distance}")
    amplitude = sum(spec.axis(f"position_friction_amplitude_{k}").extremes()[1] for k in HARMONICS)
    if amplitude >= 1:
        raise CampaignError(f"{_where(origin, 'space.position_friction_amplitude_1')}: the amplitudes A_1..A_4 "
                            f"may reach {amplitude:g} together; their sum must stay < 1 (friction levels > 0)")
    for key in ("margin_worst", "margin_regular"):
        if getattr(spec, key) < 0:
            raise CampaignError(f"{_where(origin, key)} must be >= 0, got {getattr(spec, key)}")
    if not spec.margin_factor_max > 1:
        raise CampaignError(f"{_where(origin, 'margin_factor_max')} must be > 1, got {spec.margin_factor_max}")
    if spec.sampling == "grid":
        size = spec.grid_size()
        if not spec.grid_axes():
            raise CampaignError(f"{_where(origin, 'sampling')}: \"grid\" needs at least one grid axis in [space] "
                                "({ min, max, points } or { values = [...] })")
        if spec.draws < 1:
            raise CampaignError(f"{_where(origin, 'draws')} must be >= 1, got {spec.draws}")
        if n_given:
            if spec.n % size:
                raise CampaignError(f"{_where(origin, 'n')} = {spec.n} is not a multiple of the grid size {size}")
            draws = spec.n // size
            if draws_given and draws != spec.draws:
                raise CampaignError(f"{_where(origin, 'n')} = {spec.n} disagrees with draws = {spec.draws} "
                                    f"x grid size {size}")
            spec = dataclasses.replace(spec, draws=draws)
        return dataclasses.replace(spec, n=size * spec.draws)
    if draws_given and spec.draws != 1:
        raise CampaignError(f"{_where(origin, 'draws')} applies to sampling = \"grid\" only")
    if spec.sampling == "stratified":
        if spec.n < 1:
            raise CampaignError(f"{_where(origin, 'n')} must be >= 1, got {spec.n}")
        if spec.n != sum(st.n for st in spec.strata):
            try:
                spec = dataclasses.replace(spec, strata=_scaled_strata(spec.strata, spec.n))
            except CampaignError as exc:
                raise CampaignError(f"{_where(origin, 'n')}: {exc}") from None
        if spec.pool < spec.n:
            raise CampaignError(f"{_where(origin, 'pool')} must be >= n ({spec.n}), got {spec.pool}")
    if spec.n < 1:
        raise CampaignError(f"{_where(origin, 'n')} must be >= 1, got {spec.n}")
    return spec


def resolve_config(config: str, base_dir: Path | None) -> str:
    """A shipped name stays a name; a file path becomes absolute (relative to the campaign file)."""
    from ..config import list_configs

    if config in list_configs():
        return config
    path = Path(config)
    if not path.is_absolute() and base_dir is not None:
        path = base_dir / path
    return str(path.resolve())


def load_spec(path: str | Path | None = None) -> CampaignSpec:
    """The campaign in TOML file `path`; None: the default sky sweep."""
    if path is None:
        return dataclasses.replace(parse_spec({}), source="default")
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise CampaignError(f"{path}: cannot be read: {getattr(exc, 'strerror', None) or exc}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise CampaignError(f"{path}: not valid TOML: {exc}") from None
    return parse_spec(data, str(path), path.parent)


def from_dict(d: dict, origin: str = "campaign.json") -> CampaignSpec:
    """The spec written by `CampaignSpec.to_dict` (a results directory's campaign.json)."""
    data = {k: v for k, v in d.items() if k != "source"}
    data.setdefault("tick", "general")  # written before the key existed: those results ran the general tick
    spec = parse_spec(data, origin)
    return dataclasses.replace(spec, source=d.get("source", origin))


def with_overrides(spec: CampaignSpec, config: str | None = None, n: int | None = None, seed: int | None = None,
                   chunk_size: int | None = None, effect_files=()) -> CampaignSpec:
    """Command-line overrides, checked like the file's values. A new `n` scales the margin search with it:
    margin_regular in proportion, margin_worst (per stratum) down in proportion, at least 1 of each that
    the file asks for. `effect_files` ((path, sha256) of files loaded already, --effect-file) join the
    spec's."""
    kw: dict[str, Any] = {}
    if effect_files:
        kw["effect_files"] = tuple({**dict(spec.effect_files), **dict(effect_files)}.items())
    if config is not None:
        kw["config"] = resolve_config(config, Path.cwd())
    if seed is not None:
        kw["seed"] = seed
    if chunk_size is not None:
        kw["chunk_size"] = chunk_size
    if n is not None:
        kw["n"] = n
        if n != spec.n and spec.n > 0:  # the margin search in proportion (a quick look stays quick)
            f = n / spec.n
            if spec.margin_regular:
                kw["margin_regular"] = max(1, round(spec.margin_regular * f))
            if spec.margin_worst and f < 1:
                kw["margin_worst"] = max(1, round(spec.margin_worst * f))
    spec = dataclasses.replace(spec, **kw)
    return check_spec(spec, "command line", n_given=n is not None, draws_given=False)
