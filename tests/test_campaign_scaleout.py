"""Dask scale-out and pictures (issue 4, items 5 and 6) on one tiny campaign.

The campaign (16 scenarios x 0.5 s pre-roll + 1 s exposure on micado, 4 lanes, 4 chunks) runs
once in this process; then on a LocalCluster of 2 worker processes (`workers=2`), and through
`derot campaign --scheduler ADDRESS` on a LocalCluster started here: results.nc must be
identical, bit for bit. The workers share a JAX compilation cache (a temporary directory), so
the second cluster's worker loads what the first compiled."""

import dataclasses
import json
import shutil

import numpy as np
import pytest
import xarray as xr
from conftest import run_campaign_from_text

from jaxsim.campaign import load_spec, run_campaign
from jaxsim.campaign.distributed import resolve_layout
from jaxsim.campaign.layout import RESULTS, SUMMARY, chunk_path
from jaxsim.campaign.plots import BUDGET, CDF, HEATMAP, INDEX, TRACES, ZENITH, spec_of, worst_traces
from jaxsim.runtime import worker_xla_flags

TINY = """
name = "tiny"
config = "micado"
n = 16
seed = 3
exposure = 1.0
pre_roll = 0.5
lanes = 4
chunk_size = 4
[space]
dec = { min = -60.0, max = 0.0 }
ha = { min = -2.0, max = 2.0 }
coulomb_scale = { min = 0.8, max = 1.2 }
"""


def _open(directory):
    with xr.open_dataset(directory / RESULTS) as ds:
        return ds.load()


def _same(a, b) -> bool:
    """Identical, bit for bit, attributes included, but for the git revision (its "-dirty" flag follows
    edits elsewhere in the working tree while the tests run)."""
    a, b = a.copy(), b.copy()
    a.attrs.pop("git_revision", None)
    b.attrs.pop("git_revision", None)
    return a.identical(b)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    directory, path, spec, _ = run_campaign_from_text(tmp_path_factory, "scaleout", "tiny.toml", TINY)
    mp = pytest.MonkeyPatch()  # inherited by the spawned workers, not read by this process's JAX
    mp.setenv("JAX_COMPILATION_CACHE_DIR", str(directory / "jax-cache"))
    mp.setenv("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0")
    mp.setenv("JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES", "0")
    yield path, spec, directory
    mp.undo()


def test_local_cluster_of_two_workers_equals_in_process(tiny):
    path, spec, directory = tiny
    out = directory / "workers"
    result = run_campaign(spec, out, quiet=True, workers=2)
    assert result.computed_chunks == 4
    assert _same(_open(out), _open(directory / "base"))  # bit for bit
    summary = json.loads((out / SUMMARY).read_text(encoding="utf-8"))
    assert summary["dask"]["workers"] == 2 and summary["n_scenarios"] == 16


def test_existing_scheduler_through_the_cli_resume_and_pictures(tiny):
    """`derot campaign FILE --scheduler ADDRESS` on a cluster started here, then a deleted chunk
    resumed there; the results equal the in-process run's and the pictures are written."""
    import distributed

    from jaxsim.cli import main

    path, spec, directory = tiny
    out = directory / "scheduler"
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        address = cluster.scheduler_address
        assert main(["campaign", str(path), "--out", str(out), "--scheduler", address, "--quiet", "--traces", "3"]) == 0
        assert _same(_open(out), _open(directory / "base"))
        chunk_path(out, 2).unlink()
        (out / RESULTS).unlink()
        assert main(["campaign", "--resume", str(out), "--scheduler", address, "--quiet", "--no-pictures"]) == 0
    summary = json.loads((out / SUMMARY).read_text(encoding="utf-8"))
    assert summary["chunks"]["computed"] == 1 and summary["chunks"]["resumed"] == 3
    ds = _open(out)
    assert _same(ds, _open(directory / "base"))

    for name in (HEATMAP, CDF, ZENITH, BUDGET, TRACES):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
    index = (out / INDEX).read_text(encoding="utf-8")
    assert all(f'src="{name}"' in index for name in (HEATMAP, CDF, ZENITH, TRACES))
    assert "encoder rms [arcsec]" in index and "worst scenarios" in index
    # A finished campaign resumed: nothing computed, the pictures kept (not re-simulated) unless --redraw.
    stamp = (out / TRACES).stat().st_mtime_ns
    assert main(["campaign", "--resume", str(out), "--quiet"]) == 0
    assert (out / TRACES).stat().st_mtime_ns == stamp
    assert json.loads((out / SUMMARY).read_text(encoding="utf-8"))["chunks"]["computed"] == 0
    assert main(["campaign", "--resume", str(out), "--quiet", "--redraw", "--traces", "1"]) == 0
    assert (out / TRACES).stat().st_mtime_ns != stamp
    # The worst traces are the campaign's scenarios: same parameters, same noise, same rms.
    traces = worst_traces(ds, spec_of(ds), 3)
    worst = [w["scenario"] for w in summary["worst"][:3]]
    assert [tr["scenario"] for tr in traces] == worst
    for tr in traces:
        assert tr["rms"] == pytest.approx(tr["campaign_rms"], rel=1e-6)
        assert tr["ptv"] == pytest.approx(tr["campaign_ptv"], rel=1e-6)
        assert len(tr["t"]) == 1500 and tr["t"][500] == pytest.approx(0.0)


def test_worker_flags_and_chunk_size():
    flags = "--xla_force_host_platform_device_count=2 --xla_cpu_prefer_vector_width=512"
    assert worker_xla_flags(flags) == ("--xla_cpu_prefer_vector_width=512 --xla_cpu_multi_thread_eigen=false "
                                       "intra_op_parallelism_threads=1")
    spec = dataclasses.replace(load_spec(), n=10_000, chunk_size=0)
    sized = resolve_layout(spec, 4)
    assert sized.lanes == 256 and sized.chunk_size % sized.lanes == 0 and -(-spec.n // sized.chunk_size) >= 8
    assert resolve_layout(dataclasses.replace(spec, chunk_size=512), 4).chunk_size == 512


def test_pictures_of_a_campaign_that_varies_only_declination(tiny, tmp_path):
    """The heat map falls back to the worst rms along the one sky variable that varies."""
    from jaxsim.campaign.plots import write_pictures

    _, _, directory = tiny
    ds = _open(directory / "base")
    ds = ds.assign_coords(ha=("scenario", np.full(ds.sizes["scenario"], -1.0), ds["ha"].attrs))
    summary = json.loads((directory / "base" / SUMMARY).read_text(encoding="utf-8"))
    paths = write_pictures(ds, summary, tmp_path, traces=0)
    assert [p.name for p in paths] == [HEATMAP, CDF, ZENITH, BUDGET, INDEX]
    shutil.rmtree(tmp_path)
