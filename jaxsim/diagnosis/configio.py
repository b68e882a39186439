"""Writing a fitted configuration: the same TOML a user writes, usable wherever a configuration is."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np

from jaxsim.config import LINEAR_EFFECT_UNITS, Config, parse_config
from jaxsim.effects import REGISTRY
from jaxsim.effects.user_files import files_of
from jaxsim.files import atomic_write_text


def _number(x: float) -> str:
    x = float(x)
    if not math.isfinite(x):
        raise ValueError(f"non-finite fitted value {x!r}")
    return repr(x)


def _value(v) -> str:
    arr = np.asarray(v, dtype=float)
    if arr.ndim == 0:
        return _number(arr)
    return "[" + ", ".join(_number(x) for x in arr) + "]"


def _relative(path: str, directory: Path | None) -> str:
    """`path` relative to `directory` where both lie in the working directory (a project moved whole keeps
    its configurations usable), else absolute."""
    if directory is None:
        return path
    cwd, directory = Path.cwd().resolve(), Path(directory).resolve()
    if not (Path(path).is_relative_to(cwd) and directory.is_relative_to(cwd)):
        return path
    return os.path.relpath(path, directory)


def fitted_config_text(config: Config, params: dict, fitted: dict[str, str], effects: list[str], name: str,
                       description: str, directory: str | Path | None = None) -> str:
    """TOML of `config` with the leaves of `params` named in `fitted` ('section.key' -> source text)
    and the effects `effects` (their parameters from params['effects']) as [effects.NAME] tables; the
    user's effect files they need as `effect_files` (path and sha256; the path relative to `directory`,
    where the text is written, when both lie in the working directory)."""
    lines = [f"# {description}", f"name = {json.dumps(name)}", f"description = {json.dumps(description)}",
             f"axis = {json.dumps(config.axis)}", f"torque_signal = {json.dumps(config.torque_signal)}"]
    files = files_of(effects, config.effect_files)
    if files:
        lines.append("effect_files = [")
        lines += [f"    {{ path = {json.dumps(_relative(path, directory))}, sha256 = {json.dumps(sha)} }},"
                  for path, sha in files]
        lines.append("]")
    lines.append("")
    for section, entries in config.sections.items():
        lines.append(f"[{section}]")
        for key, entry in entries.items():
            label = f"{section}.{key}"
            value = float(np.asarray(params[section][key]))
            source = fitted.get(label)
            if source is None:
                source = entry.source if value == entry.value else \
                    f"derot fit: moved from {entry.value!r} to keep the constraints (Fs >= Fc); was: {entry.source}"
            lines.append(f"{key} = {{ value = {_number(value)}, unit = {json.dumps(entry.unit)}, "
                         f"source = {json.dumps(source)} }}")
        lines.append("")
    for eff in effects:
        lines.append(f"[effects.{eff}]")
        for key, spec in REGISTRY[eff].parameters.items():
            unit = LINEAR_EFFECT_UNITS.get(spec.unit, spec.unit) if config.axis == "linear" else spec.unit
            source = fitted.get(f"{eff}.{key}")
            if source is None:
                old = config.effects.get(eff, {}).get(key)
                source = old.source if old is not None else "default of the effect (not fitted)"
            lines.append(f"{key} = {{ value = {_value(params['effects'][eff][key])}, unit = {json.dumps(unit)}, "
                         f"source = {json.dumps(source)} }}")
        lines.append("")
    return "\n".join(lines)


def write_fitted_config(path: str | Path, text: str) -> Path:
    """Validate the text as a configuration, then write it atomically."""
    path = Path(path)
    parse_config(text, str(path), path.parent)  # refuses to write what could not be read back
    path.parent.mkdir(parents=True, exist_ok=True)
    return atomic_write_text(path, lambda f: f.write(text))
