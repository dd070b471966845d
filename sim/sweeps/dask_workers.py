"""A Dask cluster's workers set up as a sweep's pool workers are (``sim.sweeps.trial.init_worker``): each worker pinned to
cores of its own on its host, as many as its threads, with its native thread pools capped to them, and its memory
allocator reusing large freed blocks as a pool worker's does.

Unpinned, a worker's libraries may size their thread pools by the cores the machine has (Dask's nanny caps only BLAS
and OpenMP, ``distributed.nanny.pre-spawn-environ``). ``cubecal bench``'s ``sweep_trials_per_min_dask_2w`` printed a
trial of 4.383 s in a Dask worker against 2.574 s in a pinned pool worker before pinning, and 3.805 against 2.382 s with
it. The rest of the gap was the allocator: the nanny also sets ``MALLOC_TRIM_THRESHOLD_=65536``, and a trim threshold set
by hand turns off glibc's dynamic mmap threshold, so that every array over 128 KiB is a fresh mmap whose pages fault in
when first written. A trial allocates many image-sized temporaries; a cProfile of the same four Zivid trials in each
(scratch ``dask_prof.py``) put ``_squared_distances`` at 1.076 s in the Dask worker against 0.213 s in the pool's, and
array copies at 0.559 against 0.123 s. :func:`reuse_freed_blocks` sets the thresholds where glibc's dynamic rule would
take them for such a program: the committed bench run printed a trial of 2.558 s in a Dask worker against 2.445 s in a
pool worker (``sweep_dask_over_pool_2w`` 0.951).
Imported only when a sweep runs on Dask (``distributed`` is a twin dependency).
"""

from __future__ import annotations

import os
from urllib.parse import urlparse

from distributed.diagnostics.plugin import WorkerPlugin

from .trial import limit_threads

__all__ = ["PinnedWorkers", "host_slots", "pin_cluster_workers", "reuse_freed_blocks"]

#: glibc's largest dynamic mmap threshold on a 64-bit machine (``DEFAULT_MMAP_THRESHOLD_MAX``, 4 MiB times the size of a
#: long): where its dynamic rule takes the threshold for a program that frees arrays of that size or larger, with the trim
#: threshold at twice it. mallopt's parameter numbers, from glibc's ``malloc.h``.
MMAP_THRESHOLD_BYTES = 32 * 1024 * 1024
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3


def reuse_freed_blocks() -> bool:
    """Let this process's allocator keep freed blocks of up to ``MMAP_THRESHOLD_BYTES`` and reuse them, as glibc does by
    default once a program has freed blocks that large; returns whether it was set (False off glibc).

    Undoes what a Dask nanny's ``MALLOC_TRIM_THRESHOLD_`` does to a numpy workload (module docstring). The process keeps
    up to twice that much freed memory at the top of its heap instead of returning it at once. No number changes: where
    an array lives does not change what is computed in it.
    """
    import ctypes
    import platform

    if platform.system() != "Linux" or platform.libc_ver()[0] != "glibc":
        return False
    libc = ctypes.CDLL("libc.so.6")
    return bool(libc.mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES)) and bool(libc.mallopt(_M_TRIM_THRESHOLD, 2 * MMAP_THRESHOLD_BYTES))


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
    """On each worker: native threads capped to the worker's thread count and large freed blocks kept for reuse
    (:func:`reuse_freed_blocks`); on each named in ``slots`` (address -> its slot on its host, :func:`host_slots`), where
    the host has the cores, every thread pinned to cores ``slot * n ... slot * n + n - 1`` of those it may use. A worker
    that joins later, or a host with fewer cores than its workers' threads, is left unpinned."""

    name = "cubecal-pinned-workers"

    def __init__(self, slots: dict[str, int]):
        self.slots = dict(slots)

    def setup(self, worker) -> None:
        n = max(int(worker.state.nthreads), 1)
        limit_threads(n)  # for the libraries not loaded yet
        reuse_freed_blocks()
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
