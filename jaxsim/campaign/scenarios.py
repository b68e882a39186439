"""From a campaign spec to the model, the design and the batched inputs of each scenario.

`make_plan(spec)` loads the configuration, decides which effects are compiled in (an
effect whose variables stay at their neutral value in the whole space is left out),
samples the design and checks every track analytically against the zenith and
altitude limits. `scenario_inputs(plan, ids)` turns design rows into the per-lane
leaves that vary (friction levels, effect parameters, field-profile parameters) and
one PRNG key per scenario; everything else stays unbatched, shared by all lanes.

How the variables enter (SI inside, docs/campaigns.md):

    friction.coulomb  = Fc * coulomb_scale       friction.stiction = Fs * stiction_scale
    friction.viscous  = Fv * viscous_scale       friction_scale.factor = friction_factor
    position_friction: coulomb_cos[k-1] = stiction_cos[k-1] = A_k cos(phi_k), *_sin[k-1] = A_k sin(phi_k)
    backlash.width    = backlash_width (arcsec -> rad), backlash.initial_contact = backlash_contact
    EFFECT.PARAM[i]   = the path variable of that name (the effect's SI unit), over the named ones
    field profile:    dec = dec + pointing_error, ha = ha + OMEGA_EARTH (start_delay - pre_roll)
    friction_scale.profile: knots at the exposure's start, middle (twice, 1 ms apart) and end with factors
                      1, 1 + drift/2, 1 + drift/2 + step, 1 + drift + step (friction_drift, friction_step)
    field profile:    slew_angle (deg -> rad) over slew_duration = 1.875 |slew_angle| / slew_rate
    support.stiffness = support_stiffness (0: the configuration's), support.damping x sqrt(k_S / k_S,config)
    backlash.width    = 0 where anti_backlash >= 0.5
    encoder_error.cos[0] = encoder_graduation_error (arcsec -> rad)
    controller.velocity_gain, .velocity_integral_gain x velocity_gain_scale (the PI corner kept)

The simulated (preset) track is the commanded one: computed for the mis-pointed
declination and the delayed hour angle, and started `pre_roll` before the exposure,
so that the exposure starts at the preset track's hour angle ha + OMEGA_EARTH start_delay.
The sensor-noise key of scenario s is fold_in(PRNGKey(seed), s).
"""

from __future__ import annotations

import dataclasses
import json
from typing import Any

import numpy as np

from .. import ARCSEC
from .sampling import sample_design
from .spec import HARMONICS, VARIABLES, CampaignError, CampaignSpec, spec_hash, variable
from .tracks import commanded_track, slew_durations, track_zenith_distances

FLAG_BITS = {"zenith_limit": 1, "altitude_limit": 2, "motor_saturated": 4, "non_finite": 8}
PROFILE = "field"
BENIGN = {"dec": -60.0, "ha": -1.0}  # the stand-in row of padding and unsimulated lanes (results dropped)


@dataclasses.dataclass(frozen=True)
class Plan:
    """Everything a chunk needs, derived deterministically from the spec."""

    spec: CampaignSpec
    hash: str
    config: Any  # jaxsim.config.Config
    model: Any  # jaxsim.model.Model (static)
    params: dict  # unbatched parameter tree
    design: dict[str, np.ndarray]  # variable -> (n,), file units
    n_pre: int  # ticks of pre-roll
    n_exp: int  # ticks of exposure
    min_zenith_distance: np.ndarray  # (n,) deg over the simulated track (pre-roll + exposure)
    max_zenith_distance: np.ndarray  # (n,) deg
    flags: np.ndarray  # (n,) int32, the analytic flags (zenith_limit, altitude_limit)
    simulate: np.ndarray  # (n,) bool, scenarios that are simulated
    stratum: np.ndarray  # (n,) int32, the stratum of each scenario (0 without strata)
    weight: np.ndarray  # (n,) sampling weight: its stratum's share of the base distribution / its count
    strata: Any  # sampling.Stratified, or None

    @property
    def n(self) -> int:
        return self.spec.n


def with_spec(plan: Plan, spec: CampaignSpec) -> Plan:
    """`plan` for `spec`, which differs from plan.spec only in what the design does not depend on (the
    resolved lanes and chunk size): the same design, the hash of `spec`."""
    return dataclasses.replace(plan, spec=spec, hash=spec_hash(spec, config_fingerprint(plan.config)))


def config_fingerprint(config) -> str:
    d = {"name": config.name, "axis": config.axis,
         "sections": {s: {k: e.value for k, e in entries.items()} for s, entries in config.sections.items()}}
    if config.effect_files:  # the user's effect code it loads (absent without: existing hashes unchanged)
        d["effect_files"] = [sha for _, sha in config.effect_files]
    return json.dumps(d, sort_keys=True)


def _active(spec: CampaignSpec, names, neutral: float) -> bool:
    return any(spec.axis(n).kind != "fixed" or spec.axis(n).value != neutral for n in names)


# The named variables that switch an effect on, away from their neutral value (VARIABLES' nominal).
_SWITCHES = {
    "position_friction": [f"position_friction_amplitude_{k}" for k in HARMONICS],
    "backlash": ["backlash_width"],
    "friction_scale": ["friction_factor", "friction_drift", "friction_step"],
    "encoder_error": ["encoder_graduation_error"],
}
STEP_WIDTH = 1e-3  # s, the friction step's ramp (one controller period at 1 kHz)
# Named variables that set one leaf of an effect switched on otherwise (by a path variable or the
# configuration's own [effects.*] table): applied when listed in [space].
_DEPENDENT = {"backlash_contact": ("backlash", "initial_contact")}


def _named_active(spec: CampaignSpec, effect: str) -> bool:
    return any(_active(spec, [name], VARIABLES[name].nominal) for name in _SWITCHES[effect])


def path_variables(spec: CampaignSpec) -> list[str]:
    """The effect-parameter path variables of the campaign's [space] ("EFFECT.PARAM[i]")."""
    return [name for name in spec.variables() if name not in VARIABLES]


def compiled_effects(spec: CampaignSpec) -> dict[str, dict]:
    """The effects the campaign needs (each at its defaults; the varying leaves come per lane): those a named
    variable switches on, in the order of _SWITCHES, then those a path variable moves off its neutral value."""
    effects = {name: {} for name in _SWITCHES if _named_active(spec, name)}
    for name in path_variables(spec):
        effect = variable(name).path[0]
        if effect not in effects and _active(spec, [name], variable(name).nominal):
            effects[effect] = {}
    return effects


def _check_path_scenarios(spec: CampaignSpec, params, effects, design: dict, origin: str) -> None:
    """Each scenario's parameters of an effect moved by path variables through the effect's own check
    (`Effect.check`: the rules across parameters, e.g. an increasing time profile), as make_model checks
    a configuration's; the bounds were checked when the file was read."""
    from ..effects import REGISTRY

    moved: dict[str, list[str]] = {}
    for name in path_variables(spec):
        effect = variable(name).path[0]
        if effect in effects and _active(spec, [name], variable(name).nominal):
            moved.setdefault(effect, []).append(name)
    for effect, names in moved.items():
        base = {k: np.asarray(v, np.float64) for k, v in params["effects"][effect].items()}
        rows = np.unique(np.stack([design[n] for n in names], axis=-1), axis=0, return_index=True)[1]
        for s in sorted(rows):
            p = {k: v.copy() for k, v in base.items()}
            for n in names:
                _, param, index = variable(n).path
                if index is None:
                    p[param] = np.asarray(design[n][s])
                else:
                    p[param][index] = design[n][s]
            message = REGISTRY[effect].check(p)
            if message:
                raise CampaignError(f"{origin}: space.{', space.'.join(names)}: scenario {s}: effect '{effect}': "
                                    f"{message}")


def ticks(seconds: float, dt: float, key: str, origin: str) -> int:
    n = round(seconds / dt)
    if abs(n * dt - seconds) > 1e-9 * max(1.0, seconds):
        raise CampaignError(f"{origin}: {key} = {seconds} s is not a whole number of controller periods ({dt} s)")
    return int(n)


_PLANS: dict[str, Plan] = {}


def make_plan(spec: CampaignSpec) -> Plan:
    """The plan of `spec` (cached per process: Dask workers build it once)."""
    from ..config import ConfigError, load_config
    from ..model import EffectError, make_model

    origin = spec.source
    try:
        config = load_config(spec.config)
    except ConfigError as exc:
        raise CampaignError(f"{origin}: config: {exc}") from None
    digest = spec_hash(spec, config_fingerprint(config))
    if digest in _PLANS:
        return dataclasses.replace(_PLANS[digest], spec=spec)
    if config.axis != "rotary":
        raise CampaignError(f"{origin}: config: {config.name} is a {config.axis} axis; campaigns track the field "
                            "rotation (rotary configurations)")
    try:
        model, params = make_model(config, effects=compiled_effects(spec), compensation=spec.compensation,
                                   noise=spec.noise)
    except EffectError as exc:
        raise CampaignError(f"{origin}: space: {exc}") from None
    for name in path_variables(spec):  # element indices against the configured lengths (a fitted table may differ)
        effect, param, index = variable(name).path
        if effect in model.effects and index is not None:
            length = np.shape(params["effects"][effect][param])[-1]
            if index >= length:
                raise CampaignError(f"{origin}: space.{name}: {config.name}'s {effect}.{param} has {length} "
                                    f"elements (index 0 .. {length - 1})")
    if "support" not in params:
        if _active(spec, ["support_stiffness"], 0.0):
            raise CampaignError(f"{origin}: space.support_stiffness: {config.name} has no [support] to stiffen")
        if spec.margin_worst or spec.margin_regular:
            raise CampaignError(f"{origin}: margin_worst / margin_regular: the margins search the support stiffness, "
                                f"and {config.name} has no [support]; set both to 0")
    n_pre = ticks(spec.pre_roll, model.dt, "pre_roll", origin)
    n_exp = ticks(spec.exposure, model.dt, "exposure", origin)
    strata = None
    if spec.sampling == "stratified":
        from .sampling import stratified_design

        strata = stratified_design(spec)
        design = strata.design
        stratum, weight = strata.stratum, strata.scenario_weight()
    else:
        design = sample_design(spec)
        stratum, weight = np.zeros(spec.n, np.int32), np.full(spec.n, 1.0 / spec.n)
    if "friction_scale" in model.effects and _active(spec, ["friction_drift", "friction_step"], 0.0):
        d, st = design["friction_drift"], design["friction_step"]
        low = np.minimum(1 + d / 2 + st, 1 + d + st)
        if (low <= 0).any():
            i = int(np.argmin(low))
            raise CampaignError(f"{origin}: space.friction_drift / space.friction_step: scenario {i} drives the "
                                f"friction level to {low[i]:.3g} x (drift {d[i]:g}, step {st[i]:g}); narrow them")
        if spec.exposure <= 2 * STEP_WIDTH:
            raise CampaignError(f"{origin}: exposure: a friction drift or step needs an exposure > {2 * STEP_WIDTH} s")
    if _active(spec, ["anti_backlash"], 0.0) and not _named_active(spec, "backlash"):
        raise CampaignError(f"{origin}: space.anti_backlash: it replaces the free gap of backlash_width, which "
                            "[space] leaves at 0; give backlash_width a range or value too")
    slew = slew_durations(design)
    if slew.max() > spec.pre_roll:
        i = int(np.argmax(slew))
        raise CampaignError(f"{origin}: space.slew_angle: scenario {i} slews {design['slew_angle'][i]:g} deg at "
                            f"{design['slew_rate'][i]:g} deg/s, {slew[i]:.3g} s, longer than the pre_roll "
                            f"{spec.pre_roll:g} s; lengthen pre_roll or narrow the slew")
    _check_path_scenarios(spec, params, model.effects, design, origin)
    fc = params["friction"]["coulomb"] * design["coulomb_scale"]
    fs = params["friction"]["stiction"] * design["stiction_scale"]
    bad = np.nonzero(fc > fs)[0]
    if bad.size:
        i = int(bad[0])
        raise CampaignError(f"{origin}: space.coulomb_scale / space.stiction_scale: scenario {i} has Fc = {fc[i]:.4g} "
                            f"> Fs = {fs[i]:.4g} N m ({config.name}: Fc {float(params['friction']['coulomb']):g}, "
                            f"Fs {float(params['friction']['stiction']):g}); narrow the scale ranges")
    zmin, zmax = track_zenith_distances(spec, design, (n_pre + n_exp) * model.dt)
    flags = np.zeros(spec.n, np.int32)
    flags[zmin < spec.zenith_limit] |= FLAG_BITS["zenith_limit"]
    flags[zmax > spec.max_zenith_distance] |= FLAG_BITS["altitude_limit"]
    simulate = (flags & FLAG_BITS["altitude_limit"]) == 0
    if spec.on_zenith == "skip":
        simulate &= (flags & FLAG_BITS["zenith_limit"]) == 0
    plan = Plan(spec, digest, config, model, params, design, n_pre, n_exp, zmin, zmax, flags, simulate, stratum, weight,
                strata)
    _PLANS[digest] = plan
    return plan


def scenario_inputs(plan: Plan, ids: np.ndarray, substitute: np.ndarray | None = None):
    """Per-lane inputs of scenarios `ids`: (varying params, varying profile params, keys), numpy.

    Lanes where `substitute` is True get the BENIGN stand-in instead (padding, unsimulated
    scenarios); their results are dropped by the caller."""
    import jax

    spec = plan.spec
    ids = np.asarray(ids, np.int64)
    rows = {name: values[np.clip(ids, 0, plan.n - 1)].copy() for name, values in plan.design.items()}
    if substitute is not None and substitute.any():
        for name in rows:
            rows[name][substitute] = BENIGN.get(name, _neutral(name, plan))
    base = plan.params
    friction = {"coulomb": float(base["friction"]["coulomb"]) * rows["coulomb_scale"],
                "stiction": float(base["friction"]["stiction"]) * rows["stiction_scale"],
                "viscous": float(base["friction"]["viscous"]) * rows["viscous_scale"]}
    varying: dict[str, Any] = {"friction": friction, "effects": {}}
    effects = plan.model.effects
    named = {name for name in _SWITCHES if name in effects and _named_active(spec, name)}
    if "position_friction" in named:
        amp = np.stack([rows[f"position_friction_amplitude_{k}"] for k in HARMONICS], axis=-1)
        phase = np.deg2rad(np.stack([rows[f"position_friction_phase_{k}"] for k in HARMONICS], axis=-1))
        cos, sin = amp * np.cos(phase), amp * np.sin(phase)
        varying["effects"]["position_friction"] = {"coulomb_cos": cos, "coulomb_sin": sin,
                                                   "stiction_cos": cos.copy(), "stiction_sin": sin.copy()}
    if "backlash" in named:
        varying["effects"]["backlash"] = {"width": np.where(rows["anti_backlash"] >= 0.5, 0.0,
                                                            rows["backlash_width"] * ARCSEC),
                                          "initial_contact": rows["backlash_contact"]}
    if "friction_scale" in named:
        varying["effects"]["friction_scale"] = {"factor": rows["friction_factor"]}
        if _active(spec, ["friction_drift", "friction_step"], 0.0):
            t0, mid, t1 = spec.pre_roll, spec.pre_roll + 0.5 * spec.exposure, spec.pre_roll + spec.exposure
            d, st = rows["friction_drift"], rows["friction_step"]
            lanes = len(ids)
            varying["effects"]["friction_scale"].update({
                "profile_time": np.tile([t0, mid, mid + STEP_WIDTH, t1], (lanes, 1)),
                "profile_factor": np.stack([np.ones(lanes), 1 + d / 2, 1 + d / 2 + st, 1 + d + st], axis=-1)})
    if "encoder_error" in named:
        cos = np.tile(np.asarray(base["effects"]["encoder_error"]["cos"], np.float64), (len(ids), 1))
        cos[:, 0] = rows["encoder_graduation_error"] * ARCSEC
        varying["effects"]["encoder_error"] = {"cos": cos}
    listed = {a.name for a in spec.space}
    for name, (effect, leaf) in _DEPENDENT.items():
        if name in listed and effect in effects and effect not in named:
            varying["effects"].setdefault(effect, {})[leaf] = rows[name]
    # Path variables: the parameter (or one element of it) per lane, in the effect's own unit.
    lanes = len(ids)
    for name in path_variables(spec):
        effect, param, index = variable(name).path
        if effect not in effects:
            continue  # held at its neutral value in the whole space: the effect is not compiled in
        leaves = varying["effects"].setdefault(effect, {})
        if index is None:
            leaves[param] = rows[name]
        else:
            if param not in leaves:
                leaves[param] = np.tile(np.asarray(base["effects"][effect][param], np.float64), (lanes, 1))
            leaves[param][:, index] = rows[name]
    if _active(spec, ["velocity_gain_scale"], 1.0):
        c = base["controller"]
        varying["controller"] = {k: float(c[k]) * rows["velocity_gain_scale"]
                                 for k in ("velocity_gain", "velocity_integral_gain")}
    if _active(spec, ["support_stiffness"], 0.0):
        varying["support"] = support_leaves(base, support_stiffness(base, rows["support_stiffness"]))
    dec, ha = commanded_track(spec, rows)
    profile = {"dec": dec, "ha": ha}
    if _active(spec, ["slew_angle"], 0.0):
        profile["slew_angle"] = np.deg2rad(rows["slew_angle"])
        profile["slew_duration"] = slew_durations(rows)
    base_key = jax.random.PRNGKey(spec.seed)
    keys = np.asarray(jax.vmap(lambda i: jax.random.fold_in(base_key, i))(np.asarray(np.maximum(ids, 0), np.uint32)))
    return varying, profile, keys


def support_stiffness(params, variable: np.ndarray) -> np.ndarray:
    """k_S per lane, N m/rad: the support_stiffness variable, 0 meaning the configuration's."""
    return np.where(variable > 0, variable, float(params["support"]["stiffness"]))


def support_leaves(params, k: np.ndarray) -> dict:
    """The [support] leaves for stiffness k (N m/rad): its damping at the configuration's damping ratio,
    d_S sqrt(k / k_S) (seed eq. 38: d = 2 D sqrt(J k))."""
    k0, d0 = float(params["support"]["stiffness"]), float(params["support"]["damping"])
    return {"stiffness": k, "damping": d0 * np.sqrt(k / k0)}


def _neutral(name: str, plan: Plan) -> float:
    """A harmless value of a varying variable for stand-in lanes: the middle of its range."""
    lo, hi = plan.spec.axis(name).extremes()
    return 0.5 * (lo + hi)


def profile_constants(spec: CampaignSpec) -> dict:
    """The field-profile parameters shared by all lanes."""
    from ..profiles import profile_params

    p = profile_params(PROFILE, refraction=1.0 if spec.refraction else 0.0)
    return {k: v for k, v in p.items() if k not in ("dec", "ha")}
