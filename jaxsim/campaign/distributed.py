"""Scale-out: a campaign's chunks on a Dask distributed cluster.

    derot campaign --workers 2                 # a LocalCluster of 2 worker processes, here
    derot campaign --scheduler tcp://host:8786 # the workers of an existing cluster
    run_campaign(spec, out, Dask(workers=2))   # from Python (jaxsim.campaign.driver)

`Dask` is the campaign driver's executor for a cluster. Each chunk is one task,
`chunk_task(spec, index)`: it calls the pure `runner.run_chunk(spec, index)` in the worker
and returns the chunk's numpy arrays, which the executor yields as the tasks complete
(`distributed.as_completed`). The client (the `derot campaign` process, the driver) writes
every chunk file itself, atomically, then assembles results.nc and summary.json as for an
in-process run. So resume works the same (a chunk is on disk whole or not at all; `--resume`
computes only the missing ones, on the cluster or not), and the results are the same, bit
for bit: a scenario's block of `lanes` scenarios is the compiled unit, whatever process,
device or chunk it runs in (docs/campaigns.md, Determinism).

Workers:

- `--workers K`: `distributed.LocalCluster(n_workers=K, threads_per_worker=1,
  processes=True)`. Dask starts worker processes with the "spawn" method (a fresh
  interpreter: forking a process in which JAX runs deadlocks), and each imports JAX
  on its first task (plan and compilation are cached per process: one compilation per
  worker). Their environment: the client's, with XLA_FLAGS rewritten by
  `jaxsim.runtime.worker_xla_flags` (one host device each: the worker is the unit of parallelism;
  the client's code-generation flags kept, so the compiled program is the client's;
  XLA's CPU thread pools at one thread) and one BLAS/OpenMP thread.
- `--scheduler ADDRESS`: `distributed.Client(ADDRESS)`; the cluster's workers must run the
  same derot (and JAX, XLA_FLAGS) as the client for identical results, and see the
  configuration file if the campaign names one by path, and its effect files. The client
  compares the workers' derot and JAX versions with its own and says so when they differ.

A user's effects (`--effect-file`, the campaign's or the configuration's effect_files) are
registered in the client's process only: the spec carries the campaign's files (path, sha256)
and `chunk_task` loads them in the worker before it plans (`load_worker_effect_files`: the same
bytes, or the chunk fails naming the file); the configuration's load as the worker reads it.
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import math
import os
import time
import uuid

from ..runtime import worker_xla_flags
from .layout import auto_chunk_size, auto_lanes
from .results import version_info
from .runner import run_chunk
from .spec import CampaignError, CampaignSpec

TASK_PREFIX = "derot-chunk"
SCHEDULER_TIMEOUT = "20s"  # to connect to --scheduler
CHUNKS_PER_WORKER = 2  # automatic chunk size: at least this many chunks per worker, if n allows
# One worker = one single-threaded process. Flags that only limit threads; none changes the code.
WORKER_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def worker_environment(client_flags: str | None = None) -> dict[str, str]:
    env = dict(WORKER_ENV)
    env["XLA_FLAGS"] = worker_xla_flags(client_flags)
    return env


@contextlib.contextmanager
def _environment(updates: dict[str, str]):
    """os.environ with `updates` for the duration (spawned worker processes inherit it)."""
    saved = {k: os.environ.get(k) for k in updates}
    os.environ.update(updates)
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


@contextlib.contextmanager
def dask_client(workers: int | None = None, scheduler: str | None = None, log=None):
    """A distributed.Client: on a new LocalCluster of `workers` processes, or on `scheduler`."""
    log = log or (lambda msg: None)
    if (workers is None) == (scheduler is None):
        raise CampaignError("give either --workers K or --scheduler ADDRESS")
    try:
        import dask
        import distributed
    except ImportError as exc:  # pragma: no cover - dask[distributed] is a dependency
        raise CampaignError(f"--workers / --scheduler need dask[distributed]: {exc}") from None
    if scheduler is not None:
        try:
            client = distributed.Client(scheduler, timeout=SCHEDULER_TIMEOUT)
        except (OSError, TimeoutError) as exc:
            raise CampaignError(f"--scheduler {scheduler}: cannot connect: {exc}") from None
        with client:
            n = len(client.scheduler_info().get("workers", {}))
            log(f"dask: connected to {scheduler} ({n} worker(s))")
            yield client
        return
    if workers < 1:
        raise CampaignError(f"--workers must be >= 1, got {workers}")
    env = worker_environment()
    t0 = time.perf_counter()
    with dask.config.set({"distributed.worker.multiprocessing-method": "spawn"}), _environment(env):
        cluster = distributed.LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                           dashboard_address=None, env=env, silence_logs=logging.ERROR)
    try:
        with distributed.Client(cluster) as client:
            log(f"dask: LocalCluster of {workers} worker process(es), 1 thread each, started in "
                f"{time.perf_counter() - t0:.1f} s ({cluster.scheduler_address})")
            yield client
    finally:
        cluster.close()


def n_workers(client) -> int:
    return len(client.scheduler_info().get("workers", {}))


def resolve_layout(spec: CampaignSpec, workers: int) -> CampaignSpec:
    """Automatic lanes and chunk size for single-device workers (layout.auto_lanes over `workers`
    devices); chunks small enough that every worker gets CHUNKS_PER_WORKER of them if n allows
    (the results do not depend on the chunk size)."""
    if spec.lanes == 0:
        lanes = auto_lanes(spec.n, workers)
        spec = dataclasses.replace(spec, lanes=math.gcd(lanes, spec.chunk_size) if spec.chunk_size else lanes)
    if spec.chunk_size > 0:
        return spec
    size = auto_chunk_size(spec.lanes, spec.n, devices=1)
    blocks = -(-spec.n // spec.lanes)
    per_chunk = max(1, blocks // max(1, workers * CHUNKS_PER_WORKER))
    size = min(size, per_chunk * spec.lanes)
    return dataclasses.replace(spec, chunk_size=max(spec.lanes, size))


# ------------------------------------------------------------------------------------- the task

def chunk_task(spec: CampaignSpec, index: int) -> tuple[int, dict, float]:
    """What a worker runs: (index, run_chunk's arrays, wall seconds). Importable (not in __main__),
    so the worker imports it once and its plan and compilation stay cached in the process."""
    t0 = time.perf_counter()
    load_worker_effect_files(spec)
    arrays = run_chunk(spec, index)
    return index, arrays, time.perf_counter() - t0


def load_worker_effect_files(spec: CampaignSpec) -> None:
    """Register the campaign's user effects in this worker (a fresh process: its registry holds the
    shipped effects only): each of spec.effect_files, refused if it is missing here or differs from the
    client's (sha256). A no-op once loaded (and in the client's own process)."""
    from ..effects.parameters import EffectError
    from ..effects.user_files import file_sha256, load_effect_file

    for path, sha in spec.effect_files:
        where = f"campaign {spec.name}: effect file {path} on the Dask worker (pid {os.getpid()})"
        try:
            here = file_sha256(path)
        except OSError as exc:
            raise CampaignError(f"{where}: cannot be read: {exc.strerror or exc}; the workers must see the "
                                "campaign's effect files at the same path as the client") from None
        if here != sha:
            raise CampaignError(f"{where}: sha256 {here} differs from the client's {sha}; the workers must see the "
                                "same file")
        try:
            load_effect_file(path)
        except EffectError as exc:
            raise CampaignError(f"{where}: {exc}") from None


def worker_info() -> dict:
    """derot / JAX versions and XLA_FLAGS of a worker (client.run)."""
    import jax

    return {"derot": version_info(), "jax": jax.__version__, "xla_flags": os.environ.get("XLA_FLAGS", ""),
            "devices": [str(d) for d in jax.local_devices()]}


def check_workers(client, log) -> None:
    """Say when the workers run another derot or JAX than the client (their results may differ)."""
    mine = worker_info()
    try:
        infos = client.run(worker_info)
    except Exception as exc:  # noqa: BLE001 - the check is advisory
        log(f"dask: could not ask the workers for their versions ({exc})")
        return
    for address, info in infos.items():
        for key in ("derot", "jax"):
            if info.get(key) != mine[key]:
                log(f"dask: worker {address} runs {key} {info.get(key)}, this process {mine[key]}: results may "
                    "differ from an in-process run")


def run_chunks(client, spec: CampaignSpec, todo, log=None):
    """Submit chunks `todo` of `spec` (chunk_size resolved) and yield (index, arrays, wall_s) as they
    complete, in completion order. On an error or an interruption the outstanding tasks are cancelled
    (chunks already yielded stay written)."""
    import distributed

    log = log or (lambda msg: None)
    todo = list(todo)
    if not todo:
        return
    tag = uuid.uuid4().hex[:8]
    futures = [client.submit(chunk_task, spec, index, key=f"{TASK_PREFIX}-{spec.name}-{index:05d}-{tag}",
                             pure=False, retries=1)
               for index in todo]
    try:
        for future in distributed.as_completed(futures):
            index, arrays, wall_s = future.result()
            future.release()
            yield index, arrays, wall_s
    finally:
        pending = [f for f in futures if not f.done()]
        if pending:
            client.cancel(pending)


class Dask:
    """The campaign driver's executor on Dask: a new LocalCluster of `workers` processes for the
    run, or the workers of the cluster at `scheduler` (one of the two)."""

    def __init__(self, workers: int | None = None, scheduler: str | None = None):
        self.workers, self.scheduler = workers, scheduler
        self.client = None
        self.n_workers = 0

    @contextlib.contextmanager
    def session(self, log):
        with dask_client(self.workers, self.scheduler, log) as client:
            if self.scheduler is not None:
                check_workers(client, log)
            self.client, self.n_workers = client, n_workers(client) or 1
            try:
                yield self
            finally:
                self.client = None

    def resolve_layout(self, spec: CampaignSpec) -> CampaignSpec:
        return resolve_layout(spec, self.n_workers)

    def where(self) -> str:
        return f" on {self.n_workers} Dask worker(s)"

    def run(self, plan, todo, progress=None, status=None):
        """Yield (chunk index, arrays, wall seconds) in completion order; `progress` and `status` hear
        of a chunk when the caller asks for the next one, i.e. once it has written this one."""
        todo = list(todo)
        for finished, (index, arrays, wall_s) in enumerate(run_chunks(self.client, plan.spec, todo), 1):
            yield index, arrays, wall_s
            if status:
                status(f"{finished}/{len(todo)} chunks")
            if progress:
                progress(len(arrays["scenario"]))

    def summary_extra(self, summary: dict) -> dict:
        # scenario_steps_per_s sums the chunks' times over the workers (a rate per worker); this one is the
        # campaign's: its scenario-steps over its wall time, cluster start included.
        return {"dask": {"workers": self.n_workers, "scheduler": self.scheduler or "LocalCluster",
                         "scenario_steps_per_s_wall": summary["scenario_steps"] / summary["wall_s"]}}
