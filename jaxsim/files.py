"""Files written whole or not at all.

    atomic_write(path, lambda tmp: ds.to_netcdf(tmp))        # a writer that takes a path
    atomic_write_text(path, lambda f: f.write(text))         # a writer of a text file (UTF-8)
    write_json(path, data)                                   # numpy scalars and NaN made JSON

The content goes to a temporary name in the target's directory, is flushed to disk and renamed
onto the target (os.replace), so a reader sees the old file, the new one or none, after a crash
too; a failed write leaves nothing behind. This module imports nothing of jaxsim, so any module
can use it.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from pathlib import Path

import numpy as np


def _current_umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


# Read once, at import: the umask can only be read by setting it, which would race with other threads.
_UMASK = _current_umask()


def _fsync_dir(directory: Path) -> None:
    """Make the rename durable (where the platform lets a directory be opened)."""
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def atomic_write(path, write, mode: int | None = None) -> Path:
    """write(tmp_path) then fsync and os.replace onto `path`; nothing left behind on failure.

    The file gets `mode`, by default a new plain file's (0o666 less the umask): mkstemp's
    temporary files are 0600."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".part")
    os.close(fd)
    try:
        write(Path(tmp))
        os.chmod(tmp, 0o666 & ~_UMASK if mode is None else mode)
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        os.replace(tmp, path)
        _fsync_dir(path.parent)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def atomic_write_text(path, write, mode: int | None = None) -> Path:
    """atomic_write with write(f), f the temporary file open for text (UTF-8, newlines written as given)."""
    def to_path(tmp: Path) -> None:
        with open(tmp, "w", encoding="utf-8", newline="") as f:
            write(f)
    return atomic_write(path, to_path, mode)


def jsonable(x):
    """`x` with numpy scalars as Python ones, tuples as lists, keys as strings and non-finite floats as None."""
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, (np.bool_, bool)):
        return bool(x)
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(x) else None
    return x


def write_json(path, data, indent: int = 1) -> Path:
    """`data` (through jsonable: strict JSON, no NaN) as a JSON file ending in a newline, atomically."""
    text = json.dumps(jsonable(data), indent=indent, allow_nan=False) + "\n"
    return atomic_write(path, lambda tmp: tmp.write_text(text, encoding="utf-8"))
