"""A Dask cluster's workers pinned as a sweep's pool workers are (``sim.sweeps.dask_workers``): each on cores of its own."""

from __future__ import annotations

import os

import pytest

from sim.sweeps.dask_workers import host_slots


def test_each_worker_gets_its_index_among_the_workers_on_its_host() -> None:
    slots = host_slots(["tcp://10.0.0.2:4001", "tcp://10.0.0.1:4100", "tcp://10.0.0.1:4005", "tcp://10.0.0.2:3999", "tcp://10.0.0.3:1"])
    assert slots == {"tcp://10.0.0.1:4005": 0, "tcp://10.0.0.1:4100": 1, "tcp://10.0.0.2:3999": 0, "tcp://10.0.0.2:4001": 1, "tcp://10.0.0.3:1": 0}


def _affinities() -> list[tuple[int, ...]]:
    """Every thread's cores in this (worker) process."""
    return [tuple(sorted(os.sched_getaffinity(int(tid)))) for tid in os.listdir("/proc/self/task")]


@pytest.mark.skipif(not hasattr(os, "sched_getaffinity") or len(os.sched_getaffinity(0)) < 2, reason="needs two cores to pin two workers apart")
def test_two_local_workers_are_pinned_to_a_core_each_with_every_thread() -> None:
    from dask.distributed import Client, LocalCluster

    from sim.sweeps.dask_workers import pin_cluster_workers

    cores = sorted(os.sched_getaffinity(0))
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster, Client(cluster) as client:
        before = client.run(_affinities)
        assert all(set(a) == {tuple(cores)} for a in before.values()), before  # unpinned: every core
        slots = pin_cluster_workers(client)
        after = client.run(_affinities)
        threads = client.run(lambda: os.environ.get("OMP_NUM_THREADS"))
    assert sorted(slots.values()) == [0, 1]
    for address, affinity in after.items():
        assert set(affinity) == {(cores[slots[address]],)}, (address, affinity)
    assert set(threads.values()) == {"1"}


def _faults_of_repeated_arrays() -> tuple[int, str | None]:
    """Minor page faults of 20 arrays of 8 MB, each written and freed in turn, in this (worker) process; and the
    process's ``MALLOC_TRIM_THRESHOLD_``."""
    import resource

    import numpy as np

    np.ones(1_000_000).sum()  # the first array's pages, once
    before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    for _ in range(20):
        a = np.ones(1_000_000)
        del a
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before, os.environ.get("MALLOC_TRIM_THRESHOLD_")


@pytest.mark.skipif(not os.path.exists("/proc/self/task") or os.uname().sysname != "Linux", reason="glibc's allocator (Linux)")
def test_a_dask_worker_reuses_large_freed_blocks_as_a_pool_worker_does() -> None:
    """Dask's nanny sets MALLOC_TRIM_THRESHOLD_, which turns off glibc's dynamic mmap threshold: each freed 8 MB array is
    unmapped and the next one faults its pages in again (how many faults a page costs depends on the kernel's fault-around
    and huge pages: 8420 for the 20 arrays here). After the plugin's setup the blocks are reused."""
    from dask.distributed import Client, LocalCluster

    from sim.sweeps.dask_workers import pin_cluster_workers

    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as cluster, Client(cluster) as client:
        (before, trim), = client.run(_faults_of_repeated_arrays).values()
        pin_cluster_workers(client)
        (after, _), = client.run(_faults_of_repeated_arrays).values()
        print(f"faults of 20 arrays of 8 MB in a Dask worker: {before} before the plugin, {after} after")
    assert trim is not None, "the nanny no longer sets MALLOC_TRIM_THRESHOLD_: this test no longer shows what it is for"
    assert before >= 20 * 100, before  # every array faulted in again: hundreds of faults each
    assert after * 20 < before, (after, before)  # reused: a stray few
