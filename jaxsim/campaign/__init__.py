"""Monte-Carlo campaigns over the sky and the friction.

    from jaxsim.campaign import load_spec, run_campaign
    result = run_campaign(load_spec(), "out/sky-sweep")      # the default sky sweep
    result.summary["pass_fraction"], result.dataset["rms"]

- `spec`: campaign files (TOML), checked, every error naming its key;
- `sampling`: the design (grid, scrambled Sobol) from the seed;
- `scenarios`: design rows -> model, batched parameters, analytic zenith/altitude checks;
- `layout`: the directory's file names, the metrics, the chunk layout (imports nothing of the package);
- `runner`: `run_chunk(spec, chunk_index)` (pure, importable by workers) and the `InProcess` executor;
- `distributed`: the `Dask` executor (a LocalCluster or an existing scheduler);
- `results`: chunk files, resume, results.nc and summary.json;
- `driver`: `run_campaign(spec, out, executor)`, the one chain from the spec to the files;
- `plots`: the pictures and index.html.

docs/campaigns.md describes the file, the physics choices and the outputs.
"""

from .distributed import Dask
from .driver import CampaignResult, run_campaign
from .runner import InProcess, resolve_chunk_size, run_chunk
from .spec import VARIABLES, CampaignError, CampaignSpec, load_spec, with_overrides

__all__ = ["VARIABLES", "CampaignError", "CampaignResult", "CampaignSpec", "Dask", "InProcess", "load_spec",
           "resolve_chunk_size", "run_campaign", "run_chunk", "with_overrides"]
