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

import importlib

# Attribute -> submodule, imported on first use (PEP 562): importing jaxsim.campaign, or one of its light
# submodules (spec, layout) for a command's --help, starts no JAX.
_WHERE = {"Dask": "distributed", "CampaignResult": "driver", "run_campaign": "driver", "InProcess": "runner",
          "resolve_layout": "runner", "run_chunk": "runner", "VARIABLES": "spec", "CampaignError": "spec",
          "CampaignSpec": "spec", "load_spec": "spec", "with_overrides": "spec"}

__all__ = sorted(_WHERE)


def __getattr__(name: str):
    if name in _WHERE:
        return getattr(importlib.import_module(f".{_WHERE[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_WHERE))
