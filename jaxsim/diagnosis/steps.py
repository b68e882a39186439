"""Progress of compare, diagnose and fit: their named steps on one bar on stderr.

    with step_bar("diagnose", total=2, quiet=args.quiet) as progress:
        progress("prepare")             # completes the previous step, names this one
        analysis.diagnose(progress=progress)   # progress.expect(n): n more steps, as they become known

`jaxsim.progress.stages` with a total that grows: a diagnosis knows its selection rounds only as
it goes. The library's methods take `progress=None` (no bar).
"""

from __future__ import annotations

import contextlib

from jaxsim.progress import progress_bar

BAR_FORMAT = "{l_bar}{bar}| {n:.0f}/{total:.0f} steps [{elapsed}]{postfix}"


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
            self.bar.set_postfix_str("done")
            self.started = False


NO_PROGRESS = Steps(None)


@contextlib.contextmanager
def step_bar(desc: str, total: int = 0, quiet: bool = False):
    """A `Steps` on a progress bar (stderr; none when `quiet`), `total` steps announced."""
    if quiet:
        yield NO_PROGRESS
        return
    with progress_bar(total=max(total, 1), desc=desc, unit="step", compiling=False, bar_format=BAR_FORMAT) as bar:
        steps = Steps(bar)
        yield steps
        steps.finish()
