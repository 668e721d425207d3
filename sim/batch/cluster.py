"""Dask workers set up for runs: a worker plugin giving each its share of its machine's cores.

Registered by a batch on its cluster (:func:`setup_workers`), the plugin runs
:func:`sim.batch.runone.configure_worker` once in every worker process, before its first run:
on the workers there are, and on those that join or are restarted later (a worker killed and
brought back by its nanny), which a one-off ``client.run`` would miss. Imported only with
``--scheduler``: it needs ``dask.distributed``.
"""

from __future__ import annotations

from typing import Any

from distributed import WorkerPlugin
from distributed.comm import get_address_host

from sim.batch.errors import BatchError
from sim.batch.runone import configure_worker, thread_share

#: Name of the plugin on the cluster (registering again replaces it).
PLUGIN_NAME = "angprof-worker-setup"


class WorkerSetup(WorkerPlugin):
    """Configure a Dask worker process for runs (threads, allocator), once.

    Parameters
    ----------
    threads : int, optional
        Threads per run on every worker; default each worker's share of its machine's cores:
        the cores over the worker processes the scheduler knows on that host when the worker
        is set up.
    """

    idempotent = False

    def __init__(self, threads: int | None = None) -> None:
        self.threads = threads

    async def setup(self, worker: Any) -> None:
        """Called by the worker when the plugin is added, or when the worker starts."""
        share = self.threads
        if share is None:
            host = get_address_host(worker.address)
            ident = await worker.scheduler.identity()
            n = sum(get_address_host(a) == host for a in ident.get("workers", {}))
            share = thread_share(max(1, n))
        configure_worker(share)


def setup_workers(client: Any, threads: int | None = None) -> None:
    """Register :class:`WorkerSetup` on the cluster (it runs on every worker, now and later).

    Raises
    ------
    BatchError
        A worker could not be set up (typically: angprof is not installed there).
    """
    try:
        client.register_plugin(WorkerSetup(threads), name=PLUGIN_NAME)
    except Exception as exc:  # raised from a worker: its own error, whatever it is
        raise BatchError(f"--scheduler: a Dask worker could not be set up for runs (is angprof "
                         f"installed on every worker?): {type(exc).__name__}: {exc}") from None
