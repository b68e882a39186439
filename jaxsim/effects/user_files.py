"""Effects users write, one Python file each: loaded by path (`derot ... --effect-file FILE.py`, a
configuration's `effect_files`, a campaign's), so that the `register(...)` calls in the file run.

    names = load_effect_file("cable_wrap.py")     # ["cable_wrap"]: the effects it registered
    effect_source("cable_wrap")                   # (resolved path, sha256 of the file), None for a built-in

Each file is imported once per process under a module name of its own (from its resolved path);
loading it again with the same content is a no-op returning the same names. A file that cannot be
used (missing, not .py, a syntax error, an exception while importing, no effect registered, a name
already taken, an effect failing the basic checks) raises `EffectError` with the file (and its line)
in one line, and leaves nothing of it registered.
"""

from __future__ import annotations

import hashlib
import importlib.util
import math
import re
import sys
import traceback
from pathlib import Path

from .base import Effect, Param
from .parameters import EffectError, effect_params
from .registry import REGISTRY, unregister

__all__ = ["effect_source", "file_sha256", "files_of", "load_effect_file", "load_effect_files", "loaded_files",
           "unload_effect_file"]

# resolved path -> (sha256, names registered); effect name -> (resolved path, sha256)
_FILES: dict[str, tuple[str, tuple[str, ...]]] = {}
_SOURCES: dict[str, tuple[str, str]] = {}
_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")  # a campaign's "NAME.PARAM" path and --effect NAME:... need it


def file_sha256(path: str | Path) -> str:
    """The sha256 (hex) of the file's bytes."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def effect_source(name: str) -> tuple[str, str] | None:
    """(resolved path, sha256) of the file that registered effect `name`; None for a built-in (or an effect
    registered in-process by `register`)."""
    return _SOURCES.get(name) if name in REGISTRY else None


def files_of(effects, files=()) -> list[tuple[str, str]]:
    """(path, sha256) of `files` (e.g. a configuration's effect_files), then of the files that registered
    `effects` (the built-ins have none), each once."""
    out = dict(files)
    for name in effects:
        source = effect_source(name)
        if source is not None:
            out.setdefault(*source)
    return list(out.items())


def loaded_files() -> dict[str, tuple[str, tuple[str, ...]]]:
    """{resolved path: (sha256, effect names)} of the files loaded in this process."""
    return dict(_FILES)


def load_effect_files(paths) -> list[str]:
    """`load_effect_file` of each path in turn; the names they registered, in order."""
    names: list[str] = []
    for path in paths or ():
        names += [n for n in load_effect_file(path) if n not in names]
    return names


def load_effect_file(path: str | Path) -> list[str]:
    """Import the effect file `path` (its `register(...)` calls run); returns the names it registered."""
    shown = str(path)
    p = Path(path)
    if not p.exists():
        raise EffectError(f"{shown}: no such effect file")
    if p.is_dir():
        raise EffectError(f"{shown}: is a directory; give an effect file (a .py file that registers effects)")
    if p.suffix != ".py":
        raise EffectError(f"{shown}: not a Python file; an effect file is a .py file that registers effects "
                          "(docs/extending.md)")
    resolved = p.resolve()
    try:
        data = resolved.read_bytes()
    except OSError as exc:
        raise EffectError(f"{shown}: cannot be read: {exc.strerror or exc}") from None
    sha = hashlib.sha256(data).hexdigest()
    key = str(resolved)
    if key in _FILES and not all(REGISTRY.get(n) is not None for n in _FILES[key][1]):
        unload_effect_file(key)  # its effects were unregistered meanwhile: imported afresh
    if key in _FILES:
        old_sha, names = _FILES[key]
        if old_sha == sha:
            return list(names)
        raise EffectError(f"{shown}: changed since this process loaded it (sha256 {old_sha} then, {sha} now); "
                          "an effect file is loaded once per process: start again")
    module_name = _module_name(key)
    spec = importlib.util.spec_from_file_location(module_name, key)
    if spec is None or spec.loader is None:  # pragma: no cover - a .py path always has a loader
        raise EffectError(f"{shown}: cannot be imported")
    module = importlib.util.module_from_spec(spec)
    before = set(REGISTRY)
    sys.modules[module_name] = module
    try:
        try:
            spec.loader.exec_module(module)
        except SyntaxError as exc:
            if exc.filename is not None and Path(exc.filename).resolve() != resolved:
                raise EffectError(_import_message(shown, key, exc)) from None
            raise EffectError(f"{shown}: line {exc.lineno}, column {exc.offset}: syntax error: {exc.msg}") from None
        except (Exception, SystemExit) as exc:  # noqa: BLE001 - the user's code may raise anything
            raise EffectError(_import_message(shown, key, exc)) from None
        new = [name for name in REGISTRY if name not in before]
        if not new:
            raise EffectError(f"{shown}: registers no effect (call jaxsim.effects.register(MyEffect()) at the "
                              "module's top level; docs/extending.md)")
        for name in new:
            message = _check(name, REGISTRY[name])
            if message:
                raise EffectError(f"{shown}: {message}")
    except BaseException:
        for name in set(REGISTRY) - before:  # nothing of a failed file stays registered
            unregister(name)
        sys.modules.pop(module_name, None)
        raise
    _FILES[key] = (sha, tuple(new))
    for name in new:
        _SOURCES[name] = (key, sha)
    return new


def unload_effect_file(path: str | Path) -> list[str]:
    """Unregister the effects file `path` registered and forget it (a test's, or a notebook's, clean-up; the
    next load imports it afresh); the names unregistered ([] if it was not loaded)."""
    key = str(Path(path).resolve())
    if key not in _FILES:
        return []
    _, names = _FILES.pop(key)
    for name in names:
        if _SOURCES.get(name, (None,))[0] == key:
            del _SOURCES[name]
        if name in REGISTRY:
            unregister(name)
    sys.modules.pop(_module_name(key), None)
    return list(names)


def _module_name(key: str) -> str:
    return "derot_user_effect_" + hashlib.sha256(key.encode()).hexdigest()[:16]


def _import_message(shown: str, key: str, exc: BaseException) -> str:
    """One line for an exception raised while importing the file: the line in the file it came from."""
    frames = traceback.extract_tb(exc.__traceback__)
    mine = [f for f in frames if _same_file(f.filename, key)]
    where = f"line {mine[-1].lineno}: " if mine else ""
    innermost = frames[-1] if frames else None
    in_register = innermost is not None and innermost.name == "register" and \
        Path(innermost.filename).name == "registry.py"
    if in_register and isinstance(exc, ValueError):
        name = re.search(r"effect '([^']*)'", str(exc))
        name = name.group(1) if name else "?"
        source = effect_source(name)
        owner = f"by {source[0]}" if source else "as a built-in effect (derot effects lists them)"
        return f"{shown}: {where}effect '{name}' is already registered {owner}; give yours another name"
    if in_register and isinstance(exc, AttributeError):
        return (f"{shown}: {where}register() needs an effect with a name (a class attribute: "
                f"name = \"my_effect\"): {exc}")
    text = " ".join(str(exc).split()) or "(no message)"
    return f"{shown}: {where}{type(exc).__name__} while importing the effect file: {text}"


def _same_file(a: str, b: str) -> bool:
    try:
        return a == b or Path(a).resolve() == Path(b)
    except (OSError, ValueError):
        return False


def _check(name: str, effect) -> str | None:
    """A message if the registered `effect` fails the basic checks, else None."""
    if isinstance(effect, type):
        return f"registers the class {effect.__name__}, not an instance: register({effect.__name__}())"
    if not isinstance(effect, Effect):
        return f"effect '{name}' is a {type(effect).__name__}, not a jaxsim.effects.Effect"
    cls = type(effect).__name__
    if not isinstance(name, str) or not _NAME.match(name):
        return f"{cls}: name {name!r} must be an identifier (letters, digits, _), e.g. name = \"cable_wrap\""
    if not isinstance(getattr(effect, "summary", None), str):
        return f"{cls} ('{name}'): no summary (a class attribute: summary = \"one line, what it models\")"
    parameters = getattr(effect, "parameters", None)
    if not isinstance(parameters, dict):
        return f"{cls} ('{name}'): parameters must be a dict {{name: Param(default, unit, meaning, bounds)}}"
    for key, spec in parameters.items():
        if not isinstance(key, str) or not _NAME.match(key):
            return f"{cls} ('{name}'): parameter name {key!r} must be an identifier"
        if not isinstance(spec, Param):
            return f"{cls} ('{name}'): parameter '{key}' is a {type(spec).__name__}, not a Param(default, unit, meaning)"
        values = spec.default if isinstance(spec.default, tuple) else (spec.default,)
        if not values or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                                 for v in values):
            return f"{cls} ('{name}'): parameter '{key}': default {spec.default!r} must be a finite number or a tuple of them"
        if not isinstance(spec.unit, str):
            return f"{cls} ('{name}'): parameter '{key}': unit must be a string, got {spec.unit!r}"
        if spec.outside(spec.default):
            return f"{cls} ('{name}'): parameter '{key}': default {spec.default!r} lies outside its bounds {spec.bounds}"
    try:
        effect_params(name)
    except EffectError as exc:
        return f"at its defaults: {exc}"
    except Exception as exc:  # noqa: BLE001 - the user's check() may raise anything
        return f"effect '{name}' at its defaults: {type(exc).__name__}: {exc}"
    return None
