"""The default sky sweep: `derot campaign campaigns/sky_sweep.toml` (the same as `derot campaign`).

    python -m campaigns.sky_sweep [--n N] [--seed S] [--out DIR] [--resume [DIR]] ...

The options are `derot campaign`'s and only override the frozen campaign file beside this
script. Prints the summary and the cryostat rms by declination, hour angle, friction factor and
smallest zenith distance (pass fractions weighted back to the sky).
"""

from __future__ import annotations

import sys
from pathlib import Path

CAMPAIGN = Path(__file__).with_name("sky_sweep.toml")
TABLES = (  # (variable, bin edges, unit)
    ("dec", [-80, -60, -40, -30, -20, -10, 0, 10, 20.001], "deg"),
    ("ha", [-3, -2, -1, -0.5, 0, 0.5, 1, 2, 3.001], "h"),
    ("friction_factor", [1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.001], "1"),
    ("min_zenith_distance", [1.5, 2.0, 3.0, 5.0, 10.0, 20.0, 40.0, 70.001], "deg"),
)


def main(argv=None) -> int:
    from jaxsim.commands.campaign import script_main

    return script_main(CAMPAIGN, argv, TABLES, prog="campaigns.sky_sweep", description=__doc__)


if __name__ == "__main__":
    sys.exit(main())
