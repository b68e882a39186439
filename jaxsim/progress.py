"""Progress bars for derot's long steps: tqdm on stderr, with an ETA that means something.

    with progress_bar(total=5000, desc="sky-sweep", unit="scen") as bar:
        bar.advance(79)              # clamped to the total: no overshoot warning, no negative ETA

A JAX job's first update comes after the compilation, which takes as long as many later
updates together; tqdm's rate since the start then promises an ETA several times too long
(19 min for a 6-minute campaign). So the rate here is measured from the first update on: the
ETA reads "?" (and the postfix says "compiling" until then) and is the remaining work at the
rate since that update afterwards. `stages(desc, total)` is a bar over named steps whose lengths
are unknown (a fit's stages), whose total may grow as they become known (a diagnosis learns its
selection rounds as it goes): `step(name)` completes the previous step and names this one in the
postfix, `step.expect(n)` announces n more, `step.note(detail)` says where the current one stands.
Library functions take `progress=NO_PROGRESS` (no bar).

Imports tqdm only (no JAX), so a command's parser can import this module.
"""

from __future__ import annotations

import contextlib
import time

from tqdm import tqdm


class ProgressBar(tqdm):
    """tqdm whose rate (hence ETA) counts from the first `advance` on; `advance` clamps to the total."""

    def __init__(self, *args, compiling: bool = False, **kwargs):
        self._first: tuple[float, float] | None = None  # (n, time) at the first advance
        self._compiling = compiling  # say "compiling" in the postfix until the first advance
        super().__init__(*args, **kwargs)

    def advance(self, k: float = 1) -> None:
        if self.total is not None:
            k = min(k, self.total - self.n)
        if k <= 0:
            return
        if self._first is None:
            self._first = (self.n + k, time.time())
            self.n += k  # no rate yet: the next update shows one
            self.refresh()
            return
        self.update(k)

    @property
    def format_dict(self):
        d = super().format_dict
        n, now = d["n"], time.time()
        if self._first is not None and now > self._first[1] and n > self._first[0]:
            d["rate"] = (n - self._first[0]) / (now - self._first[1])
        else:  # no measured rate yet: tqdm's fallback (n - initial) / elapsed then gives 0, shown as "?"
            d["rate"] = None
            d["initial"] = n
        if self._compiling and self._first is None:
            d["postfix"] = f"{d['postfix']}, compiling" if d.get("postfix") else "compiling"
        return d


@contextlib.contextmanager
def progress_bar(total: float | None, desc: str, unit: str, disable: bool = False, compiling: bool = True, **kwargs):
    """A ProgressBar on stderr (closed on exit); `compiling`: its postfix says so until the first advance."""
    bar = ProgressBar(total=total, desc=desc, unit=unit, disable=disable, dynamic_ncols=True, compiling=compiling,
                      **kwargs)
    try:
        yield bar
    finally:
        bar.close()


STEPS_FORMAT = "{l_bar}{bar}| {n:.0f}/{total:.0f} steps [{elapsed}]{postfix}"


class Steps:
    """Named steps on a bar (None: nothing shown)."""

    def __init__(self, bar=None):
        self.bar = bar
        self.started = False
        self.name = ""

    def expect(self, n: int) -> None:
        if self.bar is not None and n > 0:
            self.bar.total += n
            self.bar.refresh()

    def __call__(self, name: str) -> None:
        if self.bar is None:
            return
        if self.started:
            self._complete()
        self.started = True
        self.name = name
        self.bar.set_postfix_str(name)

    def note(self, detail: str) -> None:
        """Where the current step stands ('iteration 3'), beside its name (the step not completed)."""
        if self.bar is not None:
            self.bar.set_postfix_str(f"{self.name}, {detail}")

    def _complete(self) -> None:
        if self.bar.n + 1 > self.bar.total:  # a step not announced: the total follows
            self.bar.total = self.bar.n + 1
        self.bar.update(1)

    def finish(self) -> None:
        if self.bar is not None and self.started:
            self._complete()
            self.bar.total = self.bar.n  # steps announced but not needed (an early stop): the bar ends full
            self.bar.set_postfix_str("done")
            self.started = False


NO_PROGRESS = Steps(None)


@contextlib.contextmanager
def stages(desc: str, total: int = 0, quiet: bool = False):
    """A `Steps` on a progress bar (stderr; none when `quiet`), `total` steps announced."""
    if quiet:
        yield NO_PROGRESS
        return
    with progress_bar(total=max(total, 1), desc=desc, unit="step", compiling=False, bar_format=STEPS_FORMAT) as bar:
        steps = Steps(bar)
        yield steps
        steps.finish()
