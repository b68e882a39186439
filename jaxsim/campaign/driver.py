"""The campaign driver: plan, output directory, progress bar, chunks, results.nc, summary.json.

    from jaxsim.campaign import Dask, load_spec, run_campaign
    result = run_campaign(load_spec("campaigns/sky_sweep.toml"), "out/sky-sweep")   # in this process
    result = run_campaign(spec, "out/dask", Dask(workers=2))                         # on a LocalCluster

`run_campaign` does the same whatever runs the chunks; the executor only runs them. An
executor has

- `session(log)`: a context manager around the run (a Dask cluster's start and stop);
- `resolve_layout(spec)`: the spec with its automatic lanes and chunk size made concrete (they
  depend on what runs the chunks: devices here, workers there; the lanes are part of the
  results' bits and recorded in campaign.json, the chunk size is not);
- `where()`: how it runs them, for the log line (" on 2 Dask worker(s)");
- `run(plan, todo, progress, status)`: yields (chunk index, arrays of runner.run_chunk, wall
  seconds) for the chunks of `todo`, as they finish, in any order; `progress(k)` advances the
  bar by k scenarios, `status(text)` sets its postfix;
- `summary_extra(summary)`: keys it adds to summary.json.

`runner.InProcess` (default) runs the chunks one after another on this process's devices;
`distributed.Dask` on the workers of a Dask cluster. The driver writes every chunk file as it
is yielded, so an interruption keeps the finished chunks and `resume=True` computes the rest.
"""

from __future__ import annotations

import contextlib
import dataclasses
import time

from ..progress import progress_bar
from . import margins, results
from .distributed import Dask
from .layout import chunk_ids, n_chunks
from .runner import InProcess
from .scenarios import make_plan, with_spec
from .spec import CampaignSpec

BAR_FORMAT = "{l_bar}{bar}| {n:.0f}/{total} scenarios [{elapsed}<{remaining}, {rate_fmt}]{postfix}"


@dataclasses.dataclass
class CampaignResult:
    out: str  # directory
    dataset: object  # xarray.Dataset (results.nc)
    summary: dict  # summary.json
    computed_chunks: int
    resumed_chunks: int


def run_campaign(spec: CampaignSpec, out, executor=None, resume: bool = False, quiet: bool = False, log=None,
                 workers: int | None = None, scheduler: str | None = None) -> CampaignResult:
    """Run (or resume) `spec` into directory `out`: chunk files, then results.nc and summary.json.

    `executor` runs the chunks (default InProcess()); `workers=K` or `scheduler=ADDRESS` is short
    for `executor=Dask(workers=K)` / `Dask(scheduler=ADDRESS)`."""
    if workers is not None or scheduler is not None:
        if executor is not None:
            raise ValueError("give an executor or workers / scheduler, not both")
        executor = Dask(workers=workers, scheduler=scheduler)
    executor = executor or InProcess()
    log = log or (lambda msg: None)
    t0 = time.perf_counter()
    if resume:
        results.check_resumable(out, spec)  # a wrong directory is refused before the plan's seconds of work
    plan = make_plan(spec)  # every check of the spec and its configuration, before a cluster starts
    with executor.session(log):
        if resume and spec.lanes == 0:  # automatic lanes: the ones the campaign ran with (its results' bits)
            spec = dataclasses.replace(spec, lanes=results.recorded_lanes(out))
        spec = executor.resolve_layout(spec)
        plan = with_spec(plan, spec)
        spec, done = results.prepare_output(out, plan, spec, resume, log)
        plan = dataclasses.replace(plan, spec=spec)
        todo = [i for i in range(n_chunks(spec)) if i not in done]
        remaining = int(sum(len(chunk_ids(spec, i)) for i in todo))
        log(f"campaign {spec.name}: {spec.n} scenarios on {plan.config.name}, {n_chunks(spec)} chunks of "
            f"{spec.chunk_size} ({spec.lanes} lanes per compiled call){executor.where()}; "
            f"{len(done)} chunk(s) already done")
        with progress_bar(remaining, spec.name, "scen", disable=quiet or not remaining,
                          bar_format=BAR_FORMAT) as bar:
            # closing: an executor's clean-up (cancelling outstanding tasks) runs before its session ends
            with contextlib.closing(executor.run(plan, todo, progress=bar.advance,
                                                 status=bar.set_postfix_str)) as chunks:
                for index, arrays, wall_s in chunks:
                    results.write_chunk(out, plan, index, arrays, wall_s=wall_s)
    extra = None
    if spec.margin_worst or spec.margin_regular:
        def extra(ds):
            return margins.load_or_search(out, plan, ds, log, quiet)
    dataset = results.assemble(out, plan, extra)
    summary = results.summarise(plan, dataset, wall_s=time.perf_counter() - t0, computed=len(todo),
                                resumed=len(done))
    summary.update(executor.summary_extra(summary))
    results.write_summary(out, summary)
    return CampaignResult(str(out), dataset, summary, len(todo), len(done))
