"""Dask workers set up for runs: a worker plugin giving each its share of its machine's cores.

Registered by a batch on its cluster (:func:`setup_workers`), the plugin runs
:func:`sim.batch.runone.configure_worker` once in every worker process, before its first run:
on the workers there are, and on those that join or are restarted later (a worker killed and
brought back by its nanny), which a one-off ``client.run`` would miss. Imported only with
``--scheduler``: it needs ``dask.distributed``.
"""

from __future__ import annotations

import os
from typing import Any

from distributed import WorkerPlugin
from distributed.comm import get_address_host

from sim.batch.runone import configure_worker, thread_share

#: Name of the plugin on the cluster (registering again replaces it).
PLUGIN_NAME = "angprof-worker-setup"


class WorkerSetup(WorkerPlugin):
    """Configure a Dask worker process for runs (threads, allocator), once.

    Parameters
    ----------
    threads : int, optional
        Threads per run on every worker; default each worker's share of its host's cores.
    shares : dict of str to int
        Host -> threads per worker process, counted when the batch started; a worker on a host
        not in it asks the scheduler how many workers its host has.
    """

    idempotent = False

    def __init__(self, threads: int | None = None, shares: dict[str, int] | None = None) -> None:
        self.threads = threads
        self.shares = dict(shares or {})

    async def setup(self, worker: Any) -> None:
        """Called by the worker when the plugin is added, or when the worker starts."""
        share = self.threads
        if share is None:
            host = get_address_host(worker.address)
            share = self.shares.get(host)
            if share is None:
                ident = await worker.scheduler.identity()
                n = sum(get_address_host(a) == host for a in ident.get("workers", {}))
                share = thread_share(max(1, n))
        configure_worker(share)


def host_shares(client: Any) -> dict[str, int]:
    """Host -> threads per worker process: the host's cores over its worker processes."""
    info = client.scheduler_info()["workers"]
    cores = client.run(os.cpu_count)
    per_host: dict[str, list[str]] = {}
    for addr in info:
        per_host.setdefault(get_address_host(addr), []).append(addr)
    return {h: thread_share(len(a), cores.get(a[0])) for h, a in per_host.items()}


def setup_workers(client: Any, threads: int | None = None) -> None:
    """Register :class:`WorkerSetup` on the cluster (it runs on every worker, now and later)."""
    client.register_plugin(WorkerSetup(threads, host_shares(client)), name=PLUGIN_NAME)
