"""Checks that need a fresh interpreter (this one has JAX started, torch imported by other tests).

    state = fresh_python(code)         # `code` prints one JSON line last; its value comes back
    WALK_MODULES                        # code: import every module of jaxsim, envs and campaigns (names in `names`)
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def fresh_python(code: str, timeout: float = 300) -> dict:
    """Run `code` in a fresh interpreter (the checkout first on sys.path, XLA_FLAGS unset); its last line as JSON."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    env.pop("XLA_FLAGS", None)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=timeout, env=env,
                          cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])


# `stop()`: a condition checked after each import (define it before this code; False: walk them all)
WALK_MODULES = """
import importlib, pkgutil
import campaigns, envs, jaxsim
names = []
for package in (jaxsim, envs, campaigns):
    for m in pkgutil.walk_packages(package.__path__, package.__name__ + "."):
        importlib.import_module(m.name)
        names.append(m.name)
        if stop():
            break
"""
