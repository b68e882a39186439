"""Configurations: TOML data files with a value, a unit and a source for every number.

A configuration file looks like::

    name = "test_stand"
    axis = "rotary"                      # or "linear" (then kg, N, m instead of kg m^2, N m, rad)
    torque_signal = "sensed"             # what the runs' tau_motor is: "sensed" (the lagging motor torque
                                         # read at each tick's start, the default) or "instantaneous" (the
                                         # torque acting at the sample instants: IDIM's convention, EMPS)
    [load]
    inertia = { value = 325.0, unit = "kg m^2", source = "seed Table 24 (j_GC)" }

The schema below is the single list of what a configuration may hold. Every key has
its unit (rotary and linear), a physical constraint and a one-line meaning. Unknown
sections or keys, missing required keys, wrong units and non-physical values are
refused with a `ConfigError` that names the file and the key.

Optional sections change the *structure* of the model (its number of degrees of
freedom): without `transmission` the motor drives the load directly and rigidly;
without `support` the bearing outer ring is the ground; `cold_structure` adds the
MICADO cryostat cold structure on its own spring.

Physical effects (jaxsim.effects) may be part of a configuration, one table per
effect, each parameter with its unit (the effect's, `derot effects`; on a linear
axis rad reads m and N m reads N) and source; `make_model` compiles them in::

    [effects.friction_asymmetry]
    viscous = { value = -0.18, unit = "1", source = "derot fit on emps_estimation.csv" }
    [effects.position_friction]
    coulomb_cos = { value = [0.1, 0.0, 0.0, 0.05], unit = "1", source = "estimate" }

A configuration without an [effects] table is what it always was.

A configuration may start from another and list only what differs::

    base = "test_stand"                  # a shipped configuration, or a TOML path relative to this file
    name = "test_stand_calibrated"
    [controller]
    position_gain = { value = 15.0, unit = "1/s", source = "identified: ..." }

Each section's entries and each effect's parameters replace the base's key by key; the base's
name and description are not inherited. The merged configuration is checked as one file.

An effect of the user's own (a Python file, docs/extending.md) is named by its file, loaded before
the [effects.*] tables are read, and checked against the hash recorded (`derot fit --out` writes
it; without a sha256 the file is loaded unchecked); paths are relative to the configuration's
directory, or absolute; a base's files are loaded too::

    effect_files = [{ path = "cable_wrap.py", sha256 = "3b0c..." }]
    [effects.cable_wrap]
    stiffness = { value = 120.0, unit = "N m/rad", source = "derot fit on runs/*.csv" }
"""

from __future__ import annotations

import dataclasses
import math
import re
import tomllib
from importlib import resources
from pathlib import Path
from typing import Any

__all__ = [
    "ConfigError",
    "Config",
    "EffectEntry",
    "Key",
    "SCHEMA",
    "list_configs",
    "load_config",
]


class ConfigError(ValueError):
    """A configuration that cannot be used; the message names file and key."""


@dataclasses.dataclass(frozen=True)
class Key:
    rotary_unit: str
    linear_unit: str
    constraint: str  # positive | nonnegative | integer | fraction | any
    meaning: str
    required: bool = True


def _k(unit, lin, constraint, meaning, required=True):
    return Key(unit, lin, constraint, meaning, required)


# Section -> key -> Key. Units are what the file must state; values are SI inside.
SCHEMA: dict[str, dict[str, Key]] = {
    "motor": {
        "inertia": _k("kg m^2", "kg", "nonnegative", "rotor inertia J_M (physics.md §3)"),
        "damping": _k("N m s/rad", "N s/m", "nonnegative", "motor viscous damping d_M"),
        "torque_max": _k("N m", "N", "positive", "motor torque (force) saturation"),
        "torque_time_constant": _k("s", "s", "positive", "first-order lag of the current/torque loop"),
    },
    "transmission": {
        "hd_inertia": _k("kg m^2", "kg", "nonnegative", "Harmonic Drive inertia J_HD (motor side)"),
        "hd_ratio": _k("1", "1", "positive", "Harmonic Drive ratio N1 = Z_HD"),
        "stiffness": _k("N m/rad", "N/m", "positive", "HD + mesh stiffness k_HD at the HD output"),
        "pinion_inertia": _k("kg m^2", "kg", "nonnegative", "pinion inertia J_P"),
        "pinion_teeth": _k("1", "1", "integer", "pinion teeth Z_P"),
        "gear_teeth": _k("1", "1", "integer", "gear wheel teeth Z_G; N2 = Z_G/Z_P"),
    },
    "load": {
        "inertia": _k("kg m^2", "kg", "positive", "gear wheel + instrument (bearing inner ring) J_GC"),
    },
    "support": {
        "inertia": _k("kg m^2", "kg", "positive", "bearing outer ring + support structure J_BF"),
        "stiffness": _k("N m/rad", "N/m", "positive", "support stiffness to ground k_S"),
        "damping": _k("N m s/rad", "N s/m", "nonnegative", "support damping to ground d_S"),
    },
    "cold_structure": {
        "inertia": _k("kg m^2", "kg", "positive", "cryostat internal cold structure J_I"),
        "stiffness": _k("N m/rad", "N/m", "positive", "cold-structure stiffness to the cryostat k_I"),
        "damping": _k("N m s/rad", "N s/m", "nonnegative", "cold-structure damping d_I"),
    },
    "friction": {
        "coulomb": _k("N m", "N", "nonnegative", "LuGre Coulomb level Fc (at the bearing)"),
        "stiction": _k("N m", "N", "nonnegative", "LuGre static (breakaway) level Fs >= Fc"),
        "viscous": _k("N m s/rad", "N s/m", "nonnegative", "viscous coefficient Fv"),
        "stribeck_velocity": _k("rad/s", "m/s", "positive", "Stribeck velocity vs"),
        "stribeck_exponent": _k("1", "1", "positive", "Stribeck exponent delta_s"),
        "bristle_stiffness": _k("N m/rad", "N/m", "positive", "bristle stiffness sigma0"),
        "bristle_damping": _k("N m s/rad", "N s/m", "nonnegative", "micro-damping sigma1 at rest"),
        "microdamping_velocity": _k(
            "rad/s", "m/s", "positive",
            "velocity scale vd of sigma1(v) = sigma1 exp(-(v/vd)^2) (Canudas de Wit 1995)"),
    },
    "sensors": {
        "encoder_resolution": _k("rad", "m", "nonnegative", "band-encoder quantisation step (0: none)"),
        "encoder_noise": _k("rad", "m", "nonnegative", "band-encoder white noise, rms per sample"),
        "motor_encoder_counts": _k("1", "1", "nonnegative", "motor encoder counts per revolution (0: ideal)"),
        "torque_noise": _k("N m", "N", "nonnegative", "measured motor torque noise, rms per sample"),
    },
    "controller": {
        "rate": _k("Hz", "Hz", "positive", "sampling rate of the discrete cascade"),
        "substeps": _k("1", "1", "integer", "plant integration substeps per controller period"),
        "position_gain": _k("1/s", "1/s", "positive", "position loop P gain Kp (bearing encoder)"),
        "position_integral_gain": _k("1/s^2", "1/s^2", "nonnegative", "position loop I gain"),
        "velocity_gain": _k(
            "N m s/rad", "N s/m", "positive",
            "velocity loop P gain Kv, referred to the bearing (motor side: Kv/N^2)"),
        "velocity_integral_gain": _k(
            "N m/rad", "N/m", "nonnegative", "velocity loop I gain, referred to the bearing"),
        "velocity_feedforward": _k("1", "1", "fraction", "velocity feed-forward weight (0..1)"),
        "torque_feedforward": _k("1", "1", "fraction", "inertia torque feed-forward weight (0..1)"),
    },
}

OPTIONAL_SECTIONS = ("transmission", "support", "cold_structure")
TOP_LEVEL = {"name", "description", "axis", "torque_signal", "source", "base", "effect_files"}
TORQUE_SIGNALS = ("sensed", "instantaneous")
TOP_LEVEL_STRINGS = TOP_LEVEL - {"effect_files"}


@dataclasses.dataclass(frozen=True)
class Entry:
    value: float
    unit: str
    source: str


@dataclasses.dataclass(frozen=True)
class EffectEntry:
    value: float | tuple[float, ...]
    unit: str
    source: str


LINEAR_EFFECT_UNITS = {"rad": "m", "N m": "N"}


@dataclasses.dataclass(frozen=True)
class Config:
    """A validated configuration: sections of `Entry`, plus where it came from."""

    name: str
    description: str
    axis: str  # "rotary" | "linear"
    sections: dict[str, dict[str, Entry]]
    path: str
    effects: dict[str, dict[str, EffectEntry]] = dataclasses.field(default_factory=dict)
    # what the runs' tau_motor column is (TORQUE_SIGNALS; jaxsim.diagnosis.channels.torque_sample_lead)
    torque_signal: str = "sensed"
    # the user's effect files it loaded (its own and its bases'): (resolved path, sha256)
    effect_files: tuple[tuple[str, str], ...] = ()

    def effect_overrides(self) -> dict[str, dict]:
        """{effect: {parameter: value}} of the [effects.*] tables, for `make_model`."""
        return {name: {k: (list(e.value) if isinstance(e.value, tuple) else e.value) for k, e in entries.items()}
                for name, entries in self.effects.items()}

    def has(self, section: str) -> bool:
        return section in self.sections

    def value(self, section: str, key: str) -> float:
        return self.sections[section][key].value

    def rows(self):
        """(section, key, value, unit, source, meaning) for every parameter, for display."""
        for section, entries in self.sections.items():
            for key, entry in entries.items():
                yield section, key, entry.value, entry.unit, entry.source, SCHEMA[section][key].meaning

    def effect_rows(self):
        """('effects.NAME', key, value (a number or a tuple), unit, source, meaning) for every parameter of the
        [effects.*] tables, for display."""
        if not self.effects:
            return
        from .effects import REGISTRY

        for name, entries in self.effects.items():
            for key, entry in entries.items():
                yield f"effects.{name}", key, entry.value, entry.unit, entry.source, REGISTRY[name].parameters[key].meaning


def _configs_dir():
    return resources.files("jaxsim") / "configs"


def list_configs() -> list[str]:
    """Names of the configurations shipped with the package."""
    return sorted(p.name[: -len(".toml")] for p in _configs_dir().iterdir() if p.name.endswith(".toml"))


def load_config(name_or_path: str | Path) -> Config:
    """Load a shipped configuration by name, or a user's TOML file by path."""
    text_path = str(name_or_path)
    if text_path in list_configs():
        resource = _configs_dir() / f"{text_path}.toml"
        return parse_config(resource.read_text(encoding="utf-8"), f"{text_path} ({resource})")
    path = Path(text_path)
    if not path.is_file():
        what = "is a directory, not a configuration" if path.is_dir() else "no such configuration"
        raise ConfigError(
            f"{text_path}: {what}{_did_you_mean(text_path, list_configs())} (shipped: {', '.join(list_configs())}, "
            "see derot config list; or give the path of a TOML file)")
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{path}: not a UTF-8 text (TOML) file: {exc.reason} at byte {exc.start}") from None
    except OSError as exc:
        raise ConfigError(f"{path}: cannot be read: {exc.strerror or exc}") from None
    return parse_config(text, str(path), path.parent)


def _did_you_mean(word: str, known) -> str:
    """"; did you mean 'X'?" for the closest of `known` to a mistyped `word`, else ""."""
    import difflib

    close = difflib.get_close_matches(str(word), [str(k) for k in known], 1)
    return f"; did you mean '{close[0]}'?" if close else ""


def _is_number(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _check_value(where: str, key: Key, value: float) -> None:
    if not math.isfinite(value):
        raise ConfigError(f"{where}: value {value!r} is not finite")
    c = key.constraint
    if c == "positive" and not value > 0:
        raise ConfigError(f"{where}: must be > 0 ({key.meaning}), got {value!r}")
    if c == "nonnegative" and not value >= 0:
        raise ConfigError(f"{where}: must be >= 0 ({key.meaning}), got {value!r}")
    if c == "integer" and not (value >= 1 and float(value).is_integer()):
        raise ConfigError(f"{where}: must be a positive whole number ({key.meaning}), got {value!r}")
    if c == "fraction" and not 0 <= value <= 1:
        raise ConfigError(f"{where}: must lie in [0, 1] ({key.meaning}), got {value!r}")


def parse_config(text: str, origin: str, directory: Path | None = None) -> Config:
    """Parse and validate configuration TOML text; `origin` names it in errors, `directory` is where a
    `base` given as a relative path is looked for (default: the working directory)."""
    raw = _with_effect_files(dict(_toml(text, origin)), origin, directory)
    if "base" in raw:
        raw = _with_base(raw, origin, directory, (origin,))
    return _validated(raw, origin)


def _toml(text: str, origin: str) -> dict:
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        # Quote the offending line, so the message names the key being written there.
        where = re.search(r"at line (\d+)", str(exc))
        lines = text.splitlines()
        quoted = ""
        if where and 1 <= int(where.group(1)) <= len(lines):
            quoted = f"; line {where.group(1)}: {lines[int(where.group(1)) - 1].strip()[:120]}"
        raise ConfigError(f"{origin}: not valid TOML: {exc}{quoted}") from None


def _with_base(raw: dict, origin: str, directory: Path | None, chain: tuple[str, ...]) -> dict:
    """`raw` merged over its base's raw tables (recursively): sections and effects key by key."""
    base = raw.pop("base")
    if not isinstance(base, str) or not base.strip():
        raise ConfigError(f"{origin}: top-level 'base' must name a configuration, got {base!r}")
    if base in list_configs():
        path = _configs_dir() / f"{base}.toml"
        base_origin, base_dir = f"{base} ({path})", None
    else:
        path = Path(directory or ".") / base
        if not path.is_file():
            raise ConfigError(f"{origin}: base '{base}': no such configuration{_did_you_mean(base, list_configs())} "
                              f"(shipped: {', '.join(list_configs())}; or a TOML path relative to this file)")
        base_origin, base_dir = str(path), path.parent
    if base_origin in chain:
        raise ConfigError(f"{origin}: base '{base}' loops: {' -> '.join(chain + (base_origin,))}")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{origin}: base '{base}' cannot be read: {exc}") from None
    parent = _with_effect_files(dict(_toml(text, base_origin)), base_origin, base_dir)
    if "base" in parent:
        parent = _with_base(parent, base_origin, base_dir, chain + (base_origin,))
    for key in ("name", "description"):  # this file's own, or its default (the file name)
        parent.pop(key, None)
    # Sections are merged entry by entry, [effects.NAME] tables parameter by parameter; effect files add up.
    merged = {**parent, **{key: _merge(parent.get(key), value, 2 if key == "effects" else 1)
                           for key, value in raw.items() if key != "effect_files"}}
    files = {f.path: f for f in parent.get("effect_files", []) + raw.get("effect_files", [])}
    if files:
        merged["effect_files"] = list(files.values())
    return merged


@dataclasses.dataclass(frozen=True)
class _EffectFile:
    path: str  # absolute
    sha256: str | None  # recorded, or None: not checked
    where: str  # the file that names it, for messages


def _with_effect_files(raw: dict, origin: str, directory: Path | None) -> dict:
    """`raw` with its top-level effect_files read: [_EffectFile] with absolute paths (relative ones to
    `directory`, default the working directory); nothing is loaded yet."""
    if "effect_files" not in raw:
        return raw
    value = raw["effect_files"]
    form = 'effect_files = [{ path = "my_effect.py", sha256 = "..." }] (sha256 optional), or ["my_effect.py"]'
    if not isinstance(value, list):
        raise ConfigError(f"{origin}: effect_files must be a list: {form}")
    out = []
    for i, item in enumerate(value):
        where = f"{origin}: effect_files[{i}]"
        if isinstance(item, str):
            item = {"path": item}
        if not isinstance(item, dict) or "path" not in item or set(item) - {"path", "sha256"}:
            raise ConfigError(f"{where}: expected a path or {{ path = \"...\", sha256 = \"...\" }} ({form})")
        path, sha = item["path"], item.get("sha256")
        if not isinstance(path, str) or not path.strip():
            raise ConfigError(f"{where}: path must be a non-empty string, got {path!r}")
        if sha is not None and not (isinstance(sha, str) and re.fullmatch(r"[0-9a-f]{64}", sha)):
            raise ConfigError(f"{where}: sha256 must be 64 hexadecimal digits (lower case), got {sha!r}")
        full = Path(path).expanduser()
        if not full.is_absolute():
            full = Path(directory or ".") / full
        out.append(_EffectFile(str(full.resolve()), sha, origin))
    return {**raw, "effect_files": out}


def _load_effect_files(files: list[_EffectFile]) -> tuple[tuple[str, str], ...]:
    """Load the configuration's effect files, each checked against its recorded hash: (path, sha256)."""
    if not files:
        return ()
    from .effects.parameters import EffectError
    from .effects.user_files import file_sha256, load_effect_file

    loaded = []
    for f in files:
        where = f"{f.where}: effect_files: {f.path}"
        if not Path(f.path).is_file():
            raise ConfigError(f"{where}: no such file (effect_files paths are relative to the configuration's "
                              "directory, or absolute)")
        try:
            sha = file_sha256(f.path)
        except OSError as exc:
            raise ConfigError(f"{where}: cannot be read: {exc.strerror or exc}") from None
        if f.sha256 is not None and sha != f.sha256:
            raise ConfigError(f"{where}: the file changed since the configuration was written: its sha256 is {sha}, "
                              f"the configuration records {f.sha256} (restore the file; or fit again, or record the new "
                              "sha256, if the change is meant)")
        try:
            load_effect_file(f.path)
        except EffectError as exc:
            raise ConfigError(f"{f.where}: effect_files: {exc}") from None
        loaded.append((f.path, sha))
    return tuple(loaded)


def _merge(old, new, depth: int):
    """`new` over `old`, tables merged key by key down to `depth` levels (below: replaced whole)."""
    if depth == 0 or not (isinstance(old, dict) and isinstance(new, dict)):
        return new
    return {**old, **{k: _merge(old.get(k), v, depth - 1) for k, v in new.items()}}


def _validated(raw: dict, origin: str) -> Config:
    """The Config of parsed (and merged) TOML tables, every key checked."""
    raw_effects = raw.pop("effects", {})
    effect_files = raw.pop("effect_files", [])
    for key, value in raw.items():
        if key in SCHEMA and not isinstance(value, dict):
            raise ConfigError(f"{origin}: '{key}' must be a table [{key}] of {{ value, unit, source }} entries")
    unknown_top = [k for k, v in raw.items() if not isinstance(v, dict) and k not in TOP_LEVEL]
    if unknown_top:
        raise ConfigError(f"{origin}: unknown top-level key '{unknown_top[0]}'"
                          f"{_did_you_mean(unknown_top[0], TOP_LEVEL)} (allowed: {', '.join(sorted(TOP_LEVEL))})")
    for key in TOP_LEVEL_STRINGS:
        if key in raw and not isinstance(raw[key], str):
            raise ConfigError(f"{origin}: top-level '{key}' must be a string, got {raw[key]!r}")
    axis = raw.get("axis", "rotary")
    if axis not in ("rotary", "linear"):
        raise ConfigError(f"{origin}: axis must be 'rotary' or 'linear', got {axis!r}")
    torque_signal = raw.get("torque_signal", "sensed")
    if torque_signal not in TORQUE_SIGNALS:
        raise ConfigError(f"{origin}: torque_signal must be one of {', '.join(map(repr, TORQUE_SIGNALS))} (what the "
                          f"runs' tau_motor column is), got {torque_signal!r}")
    name = raw.get("name", Path(origin.split(" ")[0]).stem)
    sections: dict[str, dict[str, Entry]] = {}
    for section, table in raw.items():
        if not isinstance(table, dict):
            continue
        if section not in SCHEMA:
            raise ConfigError(f"{origin}: unknown section [{section}]{_did_you_mean(section, SCHEMA)} "
                              f"(known: {', '.join(SCHEMA)}; effects go in [effects.NAME])")
        entries = {}
        for key, item in table.items():
            where = f"{origin}: {section}.{key}"
            if key not in SCHEMA[section]:
                raise ConfigError(
                    f"{where}: unknown key{_did_you_mean(key, SCHEMA[section])} "
                    f"(known in [{section}]: {', '.join(SCHEMA[section])})")
            spec = SCHEMA[section][key]
            if not isinstance(item, dict) or set(item) - {"value", "unit", "source"}:
                raise ConfigError(f"{where}: expected {{ value = ..., unit = \"...\", source = \"...\" }}")
            for field in ("value", "unit", "source"):
                if field not in item:
                    raise ConfigError(f"{where}: missing '{field}'")
            if not _is_number(item["value"]):
                raise ConfigError(f"{where}: value must be a number, got {item['value']!r}")
            expected_unit = spec.rotary_unit if axis == "rotary" else spec.linear_unit
            if item["unit"] != expected_unit:
                raise ConfigError(
                    f"{where}: unit '{item['unit']}' but this {axis} key is in '{expected_unit}'")
            if not str(item["source"]).strip():
                raise ConfigError(f"{where}: empty source (give a seed section, a catalogue or 'estimate: why')")
            value = float(item["value"])
            _check_value(where, spec, value)
            entries[key] = Entry(value, item["unit"], str(item["source"]))
        for key, spec in SCHEMA[section].items():
            if spec.required and key not in entries:
                unit = spec.rotary_unit if axis == "rotary" else spec.linear_unit
                raise ConfigError(f"{origin}: {section}.{key}: missing ({spec.meaning}, in {unit})")
        sections[section] = entries
    for section in SCHEMA:
        if section not in OPTIONAL_SECTIONS and section not in sections:
            raise ConfigError(f"{origin}: missing section [{section}] (a configuration has "
                              f"[{'], ['.join(s for s in SCHEMA if s not in OPTIONAL_SECTIONS)}]; "
                              "see derot config show test_stand)")
    if "cold_structure" in sections and "support" not in sections:
        raise ConfigError(f"{origin}: [cold_structure] needs a [support] section")
    fr = sections["friction"]
    if fr["stiction"].value < fr["coulomb"].value:
        raise ConfigError(f"{origin}: friction.stiction: must be >= friction.coulomb (Fs >= Fc)")
    loaded = _load_effect_files(effect_files)  # before the [effects.*] tables, which may name them
    effects = _parse_effects(raw_effects, origin, axis, sections)
    return Config(name=name, description=raw.get("description", ""), axis=axis,
                  sections=sections, path=origin, effects=effects, effect_files=loaded, torque_signal=torque_signal)


def _parse_effects(raw_effects: Any, origin: str, axis: str, sections: dict) -> dict[str, dict[str, EffectEntry]]:
    """The [effects.NAME] tables: known effects and parameters, numbers (or lists) with unit and source."""
    if not isinstance(raw_effects, dict):
        raise ConfigError(f"{origin}: 'effects' must be tables [effects.NAME]")
    if not raw_effects:
        return {}  # no effects: the registry (whose modules import JAX) is not needed
    from .effects import REGISTRY

    out: dict[str, dict[str, EffectEntry]] = {}
    for name, table in raw_effects.items():
        if name not in REGISTRY:
            raise ConfigError(f"{origin}: [effects.{name}]: unknown effect{_did_you_mean(name, REGISTRY)} "
                              f"(registered: {', '.join(sorted(REGISTRY))})")
        if not isinstance(table, dict):
            raise ConfigError(f"{origin}: [effects.{name}] must be a table of {{ value, unit, source }} entries")
        effect = REGISTRY[name]
        entries = {}
        for key, item in table.items():
            where = f"{origin}: effects.{name}.{key}"
            if key not in effect.parameters:
                raise ConfigError(f"{where}: unknown parameter{_did_you_mean(key, effect.parameters)} "
                                  f"(known: {', '.join(effect.parameters)})")
            if not isinstance(item, dict) or set(item) != {"value", "unit", "source"}:
                raise ConfigError(f"{where}: expected {{ value = ..., unit = \"...\", source = \"...\" }}")
            value = item["value"]
            if isinstance(value, list):
                if not value or not all(_is_number(v) for v in value):
                    raise ConfigError(f"{where}: value must be a number or a non-empty list of numbers")
                if not all(math.isfinite(v) for v in value):
                    raise ConfigError(f"{where}: values must be finite")
                value = tuple(float(v) for v in value)
            elif _is_number(value):
                if not math.isfinite(value):
                    raise ConfigError(f"{where}: value {value!r} is not finite")
                value = float(value)
            else:
                raise ConfigError(f"{where}: value must be a number or a list of numbers, got {value!r}")
            unit = effect.parameters[key].unit
            expected = LINEAR_EFFECT_UNITS.get(unit, unit) if axis == "linear" else unit
            if item["unit"] != expected:
                raise ConfigError(f"{where}: unit '{item['unit']}' but this parameter is in '{expected}'")
            if not str(item["source"]).strip():
                raise ConfigError(f"{where}: empty source")
            entries[key] = EffectEntry(value, item["unit"], str(item["source"]))
        out[name] = entries
    if out:
        from .effects.parameters import EffectError, effect_params
        from .mechanics import Structure

        structure = Structure("transmission" in sections, "support" in sections, "cold_structure" in sections)
        for name, entries in out.items():
            overrides = {k: (list(e.value) if isinstance(e.value, tuple) else e.value) for k, e in entries.items()}
            try:
                effect_params(name, overrides, structure)
            except EffectError as exc:
                raise ConfigError(f"{origin}: [effects.{name}]: {exc}") from None
    return out
