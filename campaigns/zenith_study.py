"""Zenith-limit study: the cryostat rms against the smallest zenith distance of exposures centred on the
meridian transit (campaigns/zenith_study.toml).

    python -m campaigns.zenith_study [--seed S] [--out DIR] [--resume [DIR]] ...

The options are `derot campaign`'s and only override the frozen campaign file beside this
script. Prints the summary, then per bin of the smallest zenith distance the median, 90th
percentile and max of the cryostat rms (about the exposure mean, the judged error) and the
pass fraction: the smallest zenith distance at which the derotator still meets the requirement.
"""

from __future__ import annotations

import sys
from pathlib import Path

CAMPAIGN = Path(__file__).with_name("zenith_study.toml")
TABLES = (  # (variable or metric, bin edges, unit)
    ("min_zenith_distance", [0.0, 0.2, 0.3, 0.6, 0.9, 1.2, 1.6, 2.1, 3.1, 4.1, 6.1], "deg"),
)


def main(argv=None) -> int:
    from jaxsim.commands.campaign import script_main

    return script_main(CAMPAIGN, argv, TABLES, prog="campaigns.zenith_study", description=__doc__)


if __name__ == "__main__":
    sys.exit(main())
