"""Where the project's shared data (../shared: spec, seed, EMPS measurements) is, for tests.

The shared tree sits beside the checkout (/work/shared next to /work/main and CI's clone);
`DEROT_SHARED` names it explicitly, and a `shared/` inside the checkout is used too. Tests
that need it fail with this message when it is missing: they never skip."""

from __future__ import annotations

import os
from pathlib import Path

_REPO = Path(__file__).resolve().parents[1]


def shared_dir() -> Path:
    candidates = [Path(os.environ["DEROT_SHARED"])] if os.environ.get("DEROT_SHARED") else []
    candidates += [_REPO / "shared", _REPO.parent / "shared"]
    for c in candidates:
        if (c / "data" / "emps" / "emps_estimation.csv").exists():
            return c
    raise FileNotFoundError("the shared data tree (data/emps/emps_estimation.csv) was not found in "
                            + ", ".join(map(str, candidates)) + "; set DEROT_SHARED to its path")


def emps_csv() -> Path:
    return shared_dir() / "data" / "emps" / "emps_estimation.csv"
