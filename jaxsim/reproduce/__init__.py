"""Reproductions of the seed's results, one module each, registered by name.

Each module has `NAME`, `TITLE`, `SEED` (where in the seed) and
`run(out_dir: Path, quick: bool) -> Result`. A `Result` holds rows of our number
beside the seed's (with the tolerance the comparison uses) and the figures
written. `derot reproduce NAME|all` runs them; `docs/reproductions.md` collects them.
"""

from __future__ import annotations

import dataclasses
import importlib
from pathlib import Path

NAMES = ["field-rotation", "stribeck", "frequency-response", "positioning", "friction-x4", "drive-sizing"]


@dataclasses.dataclass
class Row:
    quantity: str
    ours: float | str
    seed: float | str  # the seed's value, or "–" where the seed has none
    unit: str
    tolerance: str  # how the two are compared ("within 2 %", "<= 2 arcsec", "–" for information)
    passed: bool | None  # None: no pass/fail (information only)


@dataclasses.dataclass
class Result:
    name: str
    title: str
    seed_reference: str
    rows: list[Row]
    figures: list[Path]
    notes: str = ""
    summary: dict = dataclasses.field(default_factory=dict)  # a reproduction's own figures, merged into its --json
    markdown: list[str] = dataclasses.field(default_factory=list)  # more of the page, after the table (lines)

    def table(self) -> str:
        head = f"{'quantity':<46} {'ours':>14} {'seed':>14} {'unit':<10} {'comparison':<22} result"
        lines = [f"{self.title} ({self.seed_reference})", head, "-" * len(head)]
        for r in self.rows:
            verdict = "-" if r.passed is None else ("pass" if r.passed else "FAIL")
            lines.append(f"{r.quantity:<46} {_fmt(r.ours):>14} {_fmt(r.seed):>14} {r.unit:<10} {r.tolerance:<22} {verdict}")
        return "\n".join(lines)


def _fmt(x) -> str:
    if isinstance(x, str):
        return x
    return f"{x:.4g}"


def module(name: str):
    if name not in NAMES:
        raise KeyError(name)
    return importlib.import_module(f"jaxsim.reproduce.{name.replace('-', '_')}")
