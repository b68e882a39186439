"""Friction-perturbation study: the cryostat rms against the friction factor, the position-dependent friction
amplitude and the backlash width (campaigns/friction_study.toml).

    python -m campaigns.friction_study [--n N] [--seed S] [--out DIR] [--resume [DIR]] ...

The options are `derot campaign`'s and only override the frozen campaign file beside this
script. Prints the summary, then per bin of each studied variable the median, 90th
percentile and max of the cryostat rms (about the exposure mean, the judged error) and the pass
fraction.
"""

from __future__ import annotations

import sys
from pathlib import Path

CAMPAIGN = Path(__file__).with_name("friction_study.toml")
TABLES = (  # (variable, bin edges, unit)
    ("friction_factor", [1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.001], "1"),
    ("position_friction_amplitude_1", [0.0, 0.05, 0.1, 0.15, 0.2, 0.25, 0.3001], "1"),
    ("position_friction_amplitude_4", [0.0, 0.05, 0.1, 0.15, 0.2, 0.25, 0.3001], "1"),
    ("backlash_width", [0.0, 5.0, 10.0, 20.0, 30.0, 40.001], "arcsec"),
)


def main(argv=None) -> int:
    from jaxsim.commands.campaign import script_main

    return script_main(CAMPAIGN, argv, TABLES, prog="campaigns.friction_study", description=__doc__)


if __name__ == "__main__":
    sys.exit(main())
