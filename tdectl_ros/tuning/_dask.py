"""
The Dask back ends of :mod:`tdectl_ros.tuning.backends` (imported only when Dask is installed).

:class:`DaskRunner` submits one task per chunk (a fresh key per run and
chunk, ``pure=False``: nothing is shared with an earlier run) and takes the
results as they complete.  :class:`WarmUp` is the worker plugin that
prepares numba's batch loop on every worker when it joins.
"""

import logging
import time
from typing import Dict, List, Optional, Sequence
import uuid

from distributed import as_completed, Client, LocalCluster
from distributed.diagnostics.plugin import WorkerPlugin

from .backends import _take, OnResult, Runner
from .chunks import Chunk, ChunkResult, evaluate_chunk

__all__ = ['DaskRunner', 'SchedulerError', 'WarmUp', 'PLUGIN_NAME']

#: Name under which :class:`WarmUp` is registered on the workers.
PLUGIN_NAME = 'tdectl-warm-up'


#: Seconds to wait for the scheduler's TCP port to accept a connection.
PROBE_TIMEOUT = 3.0
#: Seconds for the Dask handshake once the port answers.
CONNECT_TIMEOUT = 10.0


class SchedulerError(ValueError):
    """The Dask scheduler of ``--scheduler`` cannot be reached (one line, with the address)."""


def _reason(err: BaseException) -> str:
    text = ' '.join(str(err).split()) or type(err).__name__
    return text if len(text) <= 200 else text[:197] + '...'


def _probe(address: str, timeout: float) -> None:
    """
    Raise :class:`SchedulerError` unless the scheduler's port accepts a TCP connection.

    Dask's own client retries a refused connection until its timeout (120 s by
    default) and then raises a long chained traceback; this answers in at most
    ``timeout`` seconds, naming the address.  Addresses that are not
    ``tcp://`` or ``tls://`` (``inproc://``, a scheduler file) are left to Dask.
    """
    import socket
    from urllib.parse import urlsplit

    scheme, sep, _ = address.partition('://')
    if sep and scheme not in ('tcp', 'tls'):
        return
    parts = urlsplit(address if sep else f'tcp://{address}')
    try:
        host, port = parts.hostname, parts.port
    except ValueError as err:
        raise SchedulerError(f'--scheduler {address}: expected tcp://HOST:PORT ({err})') from None
    if not host or port is None:
        raise SchedulerError(f'--scheduler {address}: expected tcp://HOST:PORT')
    try:
        with socket.create_connection((host, port), timeout=timeout):
            pass
    except socket.timeout:
        raise SchedulerError(f'--scheduler {address}: no answer within {timeout:g} s') from None
    except OSError as err:
        raise SchedulerError(f'--scheduler {address}: cannot connect '
                             f'({err.strerror or _reason(err)})') from None


class WarmUp(WorkerPlugin):
    """On each worker, compile (or load from numba's cache) the batch loop before any task."""

    idempotent = True

    def __init__(self, backend: str = 'auto'):
        self.backend = backend
        self.seconds = float('nan')

    def setup(self, worker) -> None:
        """Prepare the batch loop; remember how long it took."""
        from ..core.backend import warm_up
        self.seconds = warm_up(self.backend, ('batch',))


def _warm_up_seconds(dask_worker) -> float:
    """Return the seconds the worker's :class:`WarmUp` took (run on each worker)."""
    plugin = dask_worker.plugins.get(PLUGIN_NAME)
    return float('nan') if plugin is None else float(plugin.seconds)


class DaskRunner(Runner):
    """Evaluate chunks on Dask: an embedded ``LocalCluster`` (``workers``) or a ``scheduler``."""

    def __init__(self, *, workers: Optional[int] = None, scheduler: Optional[str] = None,
                 backend: str = 'auto', timeout: float = 120.0):
        start = time.perf_counter()
        self.cluster: Optional[LocalCluster] = None
        if scheduler is not None:
            _probe(scheduler, min(timeout, PROBE_TIMEOUT))
            try:
                self.client = Client(scheduler, timeout=min(timeout, CONNECT_TIMEOUT))
            except (OSError, TimeoutError, ValueError, TypeError) as err:
                raise SchedulerError(f'--scheduler {scheduler}: cannot connect to a Dask '
                                     f'scheduler there ({_reason(err)})') from None
            self.name = f'Dask scheduler {scheduler}'
        else:
            assert workers is not None
            self.cluster = LocalCluster(n_workers=int(workers), threads_per_worker=1,
                                        processes=True, host='127.0.0.1', scheduler_port=0,
                                        dashboard_address=None, silence_logs=logging.ERROR)
            self.client = Client(self.cluster, timeout=timeout)
            self.name = 'local Dask cluster'
        try:
            if workers is not None:
                self.client.wait_for_workers(int(workers), timeout=timeout)
            self.client.register_plugin(WarmUp(backend), name=PLUGIN_NAME)
            self.warm_up_seconds: Dict[str, float] = dict(self.client.run(_warm_up_seconds))
        except BaseException:
            self.close()
            raise
        self.workers = len(self.warm_up_seconds)
        self.start_seconds = time.perf_counter() - start

    def worker_pids(self) -> Dict[str, int]:
        """Return the process id of each worker, by address."""
        import os
        return dict(self.client.run(os.getpid))

    def run(self, chunks: Sequence[Chunk], on_result: Optional[OnResult] = None
            ) -> List[ChunkResult]:
        """Submit every chunk, take each result once as it completes, return them in order."""
        run_id = uuid.uuid4().hex[:12]
        futures = [self.client.submit(evaluate_chunk, chunk, key=f'tdectl-{run_id}-{i}',
                                      pure=False)
                   for i, chunk in enumerate(chunks)]
        position = {f.key: i for i, f in enumerate(futures)}
        results: List[Optional[ChunkResult]] = [None] * len(chunks)
        try:
            for future, result in as_completed(futures, with_results=True):
                _take(results, position[future.key], result, on_result)
        finally:
            pending = [f for f in futures if not f.done()]
            if pending:
                self.client.cancel(pending)
        return [r for r in results if r is not None]

    def close(self) -> None:
        """Close the client, and the cluster when this runner started it."""
        client = getattr(self, 'client', None)
        if client is not None:
            client.close()
        if self.cluster is not None:
            self.cluster.close()
            self.cluster = None
