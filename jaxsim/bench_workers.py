"""`derot bench`'s JAX runs on several CPU cores: one worker process per core, pinned to it.

Why processes and not the host devices of one process (XLA_FLAGS
--xla_force_host_platform_device_count): XLA's CPU runtime runs each device's kernels on a
thread pool shared by the devices, sized to the cores, and spreads a kernel's work over it,
so two devices' loops hop between the cores and wait on each other. A process pinned to one
core runs derot bench's tick faster than the same process unpinned (its work spread over the
cores) or than a host device of a two-device process, and pinned processes side by side each
keep that speed, so one pinned process per core gives the most scenario-steps/s together
(figures: docs/model.md, "Two cores").

Each worker is started with `spawn` (JAX in a forked child can deadlock) while the starting
thread's CPU affinity is set to the worker's core, so the worker and every thread it ever
creates stay on that core, and XLA, seeing one core, makes its pool one thread. The worker
builds a `jaxsim.bench_jax.JaxRunner` for its slice of the batch (the same scenarios and keys as
one process running the whole batch), compiles, runs once, then runs on command. The parent
times a run from its command to the last worker's reply.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import time
import traceback


def available_cores() -> list[int]:
    """The CPU cores this process may run on (its affinity mask), in order."""
    try:
        return sorted(os.sched_getaffinity(0))
    except AttributeError:  # not Linux: no affinity control, count the CPUs
        return list(range(os.cpu_count() or 1))


def default_workers() -> int:
    """One worker per usable core where workers can be pinned (Linux), else 1 (unpinned workers would
    each size XLA's thread pool to all cores and oversubscribe them)."""
    return len(available_cores()) if hasattr(os, "sched_setaffinity") else 1


def worker_flags() -> str:
    """A worker's XLA_FLAGS: this process's, without a host device count (one device per worker),
    with derot's CPU code generation flags added where not set (flags already set win; jaxsim.runtime)."""
    from .runtime import without_device_count, xla_flags

    return xla_flags(1, without_device_count(os.environ.get("XLA_FLAGS", "")))


def _worker(conn, spec: dict) -> None:
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle; it stops us
    try:
        import jax
        import numpy as np

        from .bench_jax import JaxRunner, bench_model
        from .runtime import enable_x64

        enable_x64()  # float64 available, as in the parent (derot's policy, jaxsim.runtime)
        model, params = bench_model(noise=spec["noise"])
        runner = JaxRunner(model, params, spec["batch"], spec["ticks"], spec["dtype"], part=spec["part"],
                           specialised=spec["specialised"])
        t0 = time.perf_counter()
        runner()  # warm-up: the first execution allocates
        cores = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None
        conn.send(("ready", runner.compile_s, time.perf_counter() - t0, cores, len(jax.devices())))
        while conn.recv() == "run":
            out = runner()
            conn.send(("done", bool(out.finite.all()), np.asarray(out.sum_error2)))
    except Exception:  # noqa: BLE001 -- reported to the parent, which raises it
        conn.send(("error", traceback.format_exc()))
    finally:
        conn.close()


class WorkerPool:
    """`len(cores)` pinned worker processes running one (batch, ticks, dtype) point together.

    Use as a context manager (the workers are stopped on exit); `run()` advances all scenarios by
    `ticks` periods from rest and returns whether all stayed finite."""

    def __init__(self, batch: int, ticks: int, dtype: str, cores: list[int], noise: bool = True,
                 specialised: bool = False):
        n = len(cores)
        if not 1 <= n <= batch:
            raise ValueError(f"{n} workers for a batch of {batch}: need 1 <= workers <= batch")
        bounds = [i * batch // n for i in range(n + 1)]  # shares differ by at most one scenario
        ctx = mp.get_context("spawn")
        self._conns, self._procs = [], []
        pin = hasattr(os, "sched_setaffinity")  # Linux; elsewhere the workers run unpinned
        saved_flags, saved_mask = os.environ.get("XLA_FLAGS"), os.sched_getaffinity(0) if pin else None
        os.environ["XLA_FLAGS"] = worker_flags()
        try:
            for i, core in enumerate(cores):
                spec = {"batch": batch, "ticks": ticks, "dtype": dtype, "noise": noise, "specialised": specialised,
                        "part": (bounds[i], bounds[i + 1])}
                parent, child = ctx.Pipe()
                if pin:
                    os.sched_setaffinity(0, {core})  # inherited by the worker and all its threads
                proc = ctx.Process(target=_worker, args=(child, spec), daemon=True)
                proc.start()
                child.close()
                self._conns.append(parent)
                self._procs.append(proc)
        except BaseException:
            self.close()
            raise
        finally:
            if pin:
                os.sched_setaffinity(0, saved_mask)
            if saved_flags is None:
                os.environ.pop("XLA_FLAGS", None)
            else:
                os.environ["XLA_FLAGS"] = saved_flags
        replies = self._collect("ready")
        self.compile_s = max(r[1] for r in replies)  # in parallel: the slowest worker's
        self.first_call_s = max(r[2] for r in replies)
        self.worker_cores = [r[3] for r in replies]  # each worker's affinity (None: not Linux)
        self.worker_devices = [r[4] for r in replies]

    def _collect(self, kind: str) -> list[tuple]:
        # Blocks until every worker replies (no time limit: a run lasts as long as --ticks asks).
        replies = []
        for conn in self._conns:
            try:
                msg = conn.recv()
            except EOFError:
                self.close()
                raise RuntimeError("a derot bench worker process died (out of memory?)") from None
            if msg[0] == "error":
                self.close()
                raise RuntimeError(f"a derot bench worker failed:\n{msg[1]}")
            assert msg[0] == kind, msg
            replies.append(msg)
        return replies

    def run(self) -> bool:
        """One run of every worker; whether all scenarios stayed finite. `sum_error2` then holds the
        run's summed squared encoder error per scenario (rad^2), in batch order."""
        import numpy as np

        for conn in self._conns:
            conn.send("run")
        replies = self._collect("done")
        self.sum_error2 = np.concatenate([r[2] for r in replies])
        return all(r[1] for r in replies)

    def close(self) -> None:
        """Stop the workers (asked first, then terminated if still running after 30 s in all)."""
        for conn in self._conns:
            try:
                conn.send("stop")
                conn.close()
            except OSError:
                pass
        deadline = time.monotonic() + 30.0
        for proc in self._procs:
            proc.join(timeout=max(0.0, deadline - time.monotonic()))
            if proc.is_alive():
                proc.terminate()
                proc.join()
        self._conns, self._procs = [], []

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
