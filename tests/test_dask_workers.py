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
