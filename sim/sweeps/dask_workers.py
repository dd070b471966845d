"""A Dask cluster's workers set up as a sweep's pool workers are (``sim.sweeps.trial.init_worker``): each worker pinned to
cores of its own on its host, as many as its threads, with its native thread pools capped to them.

Unpinned, a worker's libraries may size their thread pools by the cores the machine has (Dask's nanny caps only BLAS
and OpenMP, ``distributed.nanny.pre-spawn-environ``). ``cubecal bench``'s ``sweep_trials_per_min_dask_2w`` printed a
trial of 4.383 s in a Dask worker against 2.574 s in a pinned pool worker before this, and 3.805 against 2.382 s with it:
the rest of the gap is not this. Imported only when a sweep runs on Dask (``distributed`` is a twin dependency).
"""

from __future__ import annotations

import os
from urllib.parse import urlparse

from distributed.diagnostics.plugin import WorkerPlugin

from .trial import limit_threads

__all__ = ["PinnedWorkers", "host_slots", "pin_cluster_workers"]


def host_slots(addresses) -> dict[str, int]:
    """Each worker address's index among the workers on its host (addresses sorted within a host): its cores' slot."""
    by_host: dict[str, list[str]] = {}
    for address in addresses:
        by_host.setdefault(urlparse(address).hostname or address, []).append(address)
    return {a: i for group in by_host.values() for i, a in enumerate(sorted(group))}


def _pin_every_thread(cores: set[int]) -> None:
    """Every thread of this process on ``cores`` (``os.sched_setaffinity`` sets one thread's; threads started later inherit)."""
    for tid in os.listdir("/proc/self/task"):
        try:
            os.sched_setaffinity(int(tid), cores)
        except (ProcessLookupError, FileNotFoundError):  # a thread that ended meanwhile
            pass


class PinnedWorkers(WorkerPlugin):
    """On each worker named in ``slots`` (address -> its slot on its host, :func:`host_slots`): native threads capped to
    the worker's thread count and, where the host has the cores, every thread pinned to cores ``slot * n ... slot * n + n - 1``
    of those it may use. A worker that joins later, or a host with fewer cores than its workers' threads, is left unpinned."""

    name = "cubecal-pinned-workers"

    def __init__(self, slots: dict[str, int]):
        self.slots = dict(slots)

    def setup(self, worker) -> None:
        n = max(int(worker.state.nthreads), 1)
        limit_threads(n)  # for the libraries not loaded yet
        slot = self.slots.get(worker.address)
        if slot is None or not hasattr(os, "sched_setaffinity"):
            return
        cores = sorted(os.sched_getaffinity(0))
        if (slot + 1) * n > len(cores):
            return
        _pin_every_thread(set(cores[slot * n:(slot + 1) * n]))


def pin_cluster_workers(client) -> dict[str, int]:
    """Register :class:`PinnedWorkers` for the cluster's current workers; returns their slots."""
    slots = host_slots(client.scheduler_info(n_workers=-1)["workers"])
    client.register_plugin(PinnedWorkers(slots))
    return slots
