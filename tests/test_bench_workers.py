"""derot bench's worker processes (jaxsim.bench_workers): pinned, and the same scenarios as one process.

Oracle: the in-process JaxRunner on the whole batch (the workers each run a slice of it with the
profiles and PRNG keys those scenarios have in the whole batch)."""

import os

import numpy as np
import pytest

from jaxsim.bench_jax import JaxRunner, bench_model
from jaxsim.bench_workers import WorkerPool, available_cores


def test_available_cores_is_the_affinity_mask():
    cores = available_cores()
    assert cores == sorted(cores) and len(cores) >= 1
    if hasattr(os, "sched_getaffinity"):
        assert set(cores) == os.sched_getaffinity(0)


def test_workers_run_the_batch_as_one_process_would():
    cores = available_cores()[:2]
    if len(cores) < 2:
        cores = cores * 2  # one core: two workers on it still check the split of the batch
    batch, ticks = 64, 48
    model, params = bench_model()
    whole = JaxRunner(model, params, batch, ticks, "float64")()
    mask_before = os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else None
    with WorkerPool(batch, ticks, "float64", cores) as pool:
        assert pool.compile_s > 0
        assert pool.worker_devices == [1, 1]  # one host device each, whatever this process has
        if mask_before is not None:
            assert pool.worker_cores == [[c] for c in cores]  # each pinned to its own core
        assert pool.run()
        first = pool.sum_error2.copy()
        assert pool.run()
        np.testing.assert_array_equal(pool.sum_error2, first)  # every run from rest: the same numbers
    if mask_before is not None:
        assert os.sched_getaffinity(0) == mask_before  # the parent's own affinity is restored
    assert first.shape == (batch,)
    np.testing.assert_allclose(first, np.asarray(whole.sum_error2), rtol=1e-12, atol=0.0)


def test_uneven_shares_cover_the_batch():
    # 9 scenarios over 2 workers: shares of 4 and 5, in batch order, as one process computes them.
    cores = (available_cores() * 2)[:2]
    model, params = bench_model()
    whole = JaxRunner(model, params, 9, 16, "float64")()
    with WorkerPool(9, 16, "float64", cores) as pool:
        assert pool.run()
        np.testing.assert_allclose(pool.sum_error2, np.asarray(whole.sum_error2), rtol=1e-12, atol=0.0)


def test_worker_flags_drop_the_device_count_and_keep_the_users(monkeypatch):
    from jaxsim.bench_workers import worker_flags

    monkeypatch.setenv("XLA_FLAGS", "--xla_force_host_platform_device_count=2 --xla_cpu_prefer_vector_width=256")
    flags = worker_flags().split()
    assert not any(f.startswith("--xla_force_host_platform_device_count") for f in flags)
    assert "--xla_cpu_prefer_vector_width=256" in flags  # the user's setting wins
    assert "--xla_cpu_experimental_ynn_fusion_type=" in flags  # the bench's default added


def test_more_workers_than_scenarios_is_refused():
    with pytest.raises(ValueError, match="workers"):
        WorkerPool(1, 10, "float64", [0, 0])
