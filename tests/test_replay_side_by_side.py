"""Runs are replayed side by side (padded to the longest, `channels.predict_channels`): each run's
predictions must be those of the run replayed alone, whatever the other runs' lengths."""

from pathlib import Path

import numpy as np
import pytest

from jaxsim import runtime
from jaxsim.config import load_config
from jaxsim.diagnosis import Analysis
from jaxsim.diagnosis.channels import Replay
from jaxsim.diagnosis.demo import HIDDEN, simulate_scenario
from jaxsim.measurement import Run

FRACTIONS = (0.3, 0.45, 0.2)  # of each demo run kept: three different lengths


@pytest.fixture(scope="module")
def analysis():
    runtime.apply(None)
    runs, _ = simulate_scenario({"backlash": HIDDEN["backlash"]}, seed=3)
    cut = []
    for (name, cols), f in zip(list(runs.items())[:3], FRACTIONS, strict=True):
        n = int(len(cols["t"]) * f)
        cut.append(Run(Path(f"{name}.csv"), {k: np.asarray(v)[:n] for k, v in cols.items()}, {"axis": "rotary"}, 1))
    return Analysis(load_config("test_stand"), cut, tracking=False)


def test_each_run_replays_as_if_alone(analysis):
    a = analysis
    together = a.replay.predict_full(a.nominal)
    assert len({p.n for p in a.preps}) == len(a.preps)  # the padding is exercised
    for i in (0, len(a.preps) - 1):  # the longest-but-one and the shortest: padded after their ends
        prep = a.preps[i]
        alone = Replay(a.model, [prep], a.nominal, {"torque": [0], "kinematic": [0]}, a.config.torque_signal)
        own = alone.predict_full(a.nominal)
        sl = slice(a.replay.bounds[i], a.replay.bounds[i + 1])
        for ch in ("torque", "kinematic"):
            scale = np.abs(own[ch]).max()
            assert scale > 0
            assert np.abs(together[ch][sl] - own[ch]).max() <= 1e-12 * scale, (prep.name, ch)

