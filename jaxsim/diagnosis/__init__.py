"""Model against measurement: see where the model fails, find the missing effect, fit it.

- `signals`: the IDIM-LS preparation (zero-phase Butterworth, central differences,
  parallel decimation), noise floors and effective sample counts;
- `channels`: the torque and kinematic replays through the JAX model;
- `tracking`: the closed-loop replay of a run's reference (batched; the fitted channel where
  the runs have no torque);
- `views`: residual against time, angle, velocity, direction, reversals; spectra; worst segments
  (`segments`: change points of a residual's level and variance);
- `candidates`, `fitting`: effects as fit candidates, Levenberg-Marquardt through the replay, BIC;
- `plausibility`: whether a candidate's fit is physical and identified (only such fits are named);
- `signature`: generic terms a residual may follow: the bar a library effect must clear, and the
  description of what stays unexplained;
- `plan`: which channels a set of runs' columns allows, and why the others are skipped;
- `workflow`: `Analysis` (compare, diagnose, fit); `configio`: the fitted configuration;
- `steps`: the commands' progress (named steps on one bar, stderr);
- `demo`: test-stand runs with hidden effects (`derot demo-data`; `demo_outside`: effects the library
  does not define, for rehearsing an unexplained residual); `plots`: the figures.

Tutorial: docs/diagnosis.md.
"""

from .workflow import Analysis

__all__ = ["Analysis"]
