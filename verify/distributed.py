"""Work spread over Dask workers: the cluster a command asks for, and the box coverage's cells on it.

:func:`dask_client` opens what ``--workers N`` (a local cluster of N worker processes) or ``--scheduler ADDRESS``
(a running cluster) names, and closes what it opened. :class:`DaskCellMap` evaluates the chunks of cells of one
round of the box coverage (:func:`flexcert.verify.coverage.cover_box`) on the workers, in order. The coverage
itself stays on the caller: it pops the same cells, gets the same bounds (a chunk's bounds do not depend on where
it is evaluated) and so builds the same cell tree with the same margins as in one process. A task whose worker
dies is run again on another (``retries``); one whose workers die twice is a :class:`~flexcert.sim.WorkerError`.
"""

from __future__ import annotations

import logging
from contextlib import contextmanager

from flexcert.sim import InputError, WorkerError

__all__ = ["dask_client", "cell_map", "DaskCellMap", "evaluate_cells", "CONNECT_TIMEOUT"]

#: seconds to wait for a scheduler named by ``--scheduler``
CONNECT_TIMEOUT = 30.0

#: glibc's trim threshold in the local cluster's worker processes (bytes; glibc's own default is 128 KiB growing
#: with use, Dask's 64 KiB)
MALLOC_TRIM = 128 * 2 ** 20


@contextmanager
def dask_client(workers: int | None = None, scheduler: str | None = None, client=None):
    """Yield ``(client, how)``: ``client`` as given, a client of ``scheduler``, or a local cluster of ``workers``
    processes (one thread each); ``how`` says which, for the record. What it opened is closed on exit."""
    import dask
    from distributed import Client, LocalCluster

    cluster = own = None
    # Dask starts a worker with glibc's trim threshold at 64 KiB, which hands every numpy temporary of the cell
    # bounds back to the system and makes them 2-3x slower; one BLAS thread per worker process is kept
    environ = dict(dask.config.get("distributed.nanny.pre-spawn-environ"), MALLOC_TRIM_THRESHOLD_=MALLOC_TRIM)
    with dask.config.set({"distributed.scheduler.allowed-failures": 1, "distributed.worker.daemon": False,
                          "distributed.nanny.pre-spawn-environ": environ,
                          "distributed.worker.profile.enabled": False}):    # its stack sampling slows the cells
        try:
            if client is not None:
                how = "client " + str(client.scheduler.address)
            elif scheduler is not None:
                try:
                    own = client = Client(scheduler, timeout=CONNECT_TIMEOUT)
                except (OSError, ValueError, TypeError) as exc:
                    raise InputError("--scheduler", f"cannot connect to {scheduler!r}: {exc}") from None
                how = f"scheduler {scheduler}"
            else:
                cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                       dashboard_address=":0", silence_logs=logging.ERROR)
                own = client = Client(cluster)
                how = f"LocalCluster, {workers} workers"
            yield client, how
        finally:
            if own is not None:
                own.close()
            if cluster is not None:
                cluster.close()


@contextmanager
def cell_map(workers: int = 1, scheduler: str | None = None, client=None):
    """Yield the ``cell_map`` of :func:`~flexcert.verify.coverage.cover_box` that certify's options ask for: None (the
    cells here) for one worker and no cluster, else a :class:`DaskCellMap` on :func:`dask_client`'s cluster."""
    if workers <= 1 and scheduler is None and client is None:
        yield None
        return
    with dask_client(workers, scheduler, client) as (client, how):
        yield DaskCellMap(client, how)


def evaluate_cells(cells, c, h):
    """The bounds of one chunk of cells (a worker's task): ``cells.evaluate(c, h)``."""
    return cells.evaluate(c, h)


class DaskCellMap:
    """``cell_map(cells, chunks) -> [bounds of each chunk]`` on a Dask client's workers (for
    :func:`~flexcert.verify.coverage.cover_box`).

    Parameters
    ----------
    client : distributed.Client
    how : str
        Where the cells run, as :func:`dask_client` says it (recorded in the coverage).
    task : callable
        The worker's function, ``task(cells, c, h)`` (:func:`evaluate_cells`; a test passes one that dies).
    """

    def __init__(self, client, how: str = "", task=evaluate_cells):
        self.client, self.how, self.task = client, how, task
        self._cells = None

    def __call__(self, cells, chunks) -> list:
        if cells is not self._cells:            # every worker imports and compiles now, side by side
            self._cells = cells
            c, h = chunks[0]
            self.client.run(evaluate_cells, cells, c[:1], h[:1])
        from distributed import KilledWorker

        # each task carries the evaluator (robot, weights: some 20 kB), not a scattered copy, which a dead worker
        # could take with it
        futures = [self.client.submit(self.task, cells, c, h, retries=1, pure=False) for c, h in chunks]
        try:
            return self.client.gather(futures)
        except KilledWorker as exc:             # each worker it was given died: not the cells' error
            self.client.cancel(futures)
            raise WorkerError(f"the box coverage's cells were lost with their Dask workers: {exc}") from exc
        except BaseException:                   # the task's own error (a bug) as it is, an interrupt
            self.client.cancel(futures)
            raise
