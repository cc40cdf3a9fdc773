"""
Where the chunks run: in this process, on an embedded local Dask cluster, or on a remote one.

* :class:`InProcessRunner` (default): :func:`~tdectl_ros.tuning.chunks.evaluate_chunk`
  on each chunk in turn, in this process; no server.
* ``workers=N``: a ``distributed.LocalCluster`` of ``N`` worker processes with
  one thread each, bound to 127.0.0.1, started by :func:`open_runner` and
  stopped when the runner is closed.
* ``scheduler=ADDRESS``: a client of an existing Dask scheduler
  (``tcp://host:8786``); its workers need tdectl_ros (and numba for speed)
  installed.  Closing the runner closes the client only.

On both Dask back ends every worker prepares the compiled batch loop (numba's
compilation, or its load from the on-disk cache) once, when it joins, through
a worker plugin, before it runs any chunk; a worker started later (a
replacement for a lost one) does the same.  :attr:`Runner.warm_up_seconds`
tells how long that took on each worker.

The results do not depend on the back end: a chunk's result is a pure
function of the chunk, and :meth:`Runner.run` returns the results in chunk
order.  When a Dask worker is lost, the scheduler runs its unfinished chunks
again on another worker (up to ``distributed.scheduler.allowed-failures``
times, 3 by default); each chunk's result is taken once, by its position,
and a second result for a position is an error (it cannot happen with Dask's
futures, but it is checked).

Dask is the optional extra ``scale`` (``pip install "tdectl_ros[scale]"``).
"""

from abc import ABC, abstractmethod
import time
from typing import Callable, Dict, List, Optional, Sequence

from .chunks import Chunk, ChunkResult, evaluate_chunk
from ..extras import require

__all__ = ['Runner', 'InProcessRunner', 'OnResult', 'open_runner']

#: Called with each chunk result as it arrives (progress, tests).
OnResult = Callable[[ChunkResult], None]


class Runner(ABC):
    """Runs lists of chunks; results in chunk order."""

    #: ``'in-process'``, ``'local Dask cluster'`` or ``'Dask scheduler ADDRESS'``.
    name: str = ''
    #: Worker processes that evaluate chunks (1 in process).
    workers: int = 1
    #: Seconds each worker spent preparing the compiled batch loop, by worker.
    warm_up_seconds: Dict[str, float]
    #: Seconds from the start of :func:`open_runner` to a ready runner.
    start_seconds: float = 0.0

    @abstractmethod
    def run(self, chunks: Sequence[Chunk], on_result: Optional[OnResult] = None
            ) -> List[ChunkResult]:
        """Evaluate ``chunks``; return their results in the same order."""

    def close(self) -> None:
        """Release what the runner started (nothing in process)."""

    def describe(self) -> str:
        """Return one line: the back end, its workers and their warm-up."""
        warm = ', '.join(f'{s:.1f}' for s in self.warm_up_seconds.values())
        return (f'{self.name}: {self.workers} worker(s), ready in {self.start_seconds:.1f} s '
                f'(numba warm-up per worker: {warm or "-"} s)')

    def __enter__(self) -> 'Runner':
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _take(results: List[Optional[ChunkResult]], position: int, result: ChunkResult,
          on_result: Optional[OnResult]) -> None:
    if results[position] is not None:
        raise RuntimeError(f'chunk {position}: a second result arrived; the result of each '
                           'chunk must be used once')
    results[position] = result
    if on_result is not None:
        on_result(result)


class InProcessRunner(Runner):
    """Evaluate the chunks one after the other in this process (the batch simulator, no server)."""

    name = 'in-process'
    workers = 1

    def __init__(self, backend: str = 'auto'):
        from ..core.backend import warm_up
        start = time.perf_counter()
        self.warm_up_seconds = {'this process': warm_up(backend, ('batch',))}
        self.start_seconds = time.perf_counter() - start

    def run(self, chunks: Sequence[Chunk], on_result: Optional[OnResult] = None
            ) -> List[ChunkResult]:
        """Evaluate ``chunks`` in turn."""
        results: List[Optional[ChunkResult]] = [None] * len(chunks)
        for i, chunk in enumerate(chunks):
            _take(results, i, evaluate_chunk(chunk), on_result)
        return [r for r in results if r is not None]


def open_runner(*, workers: Optional[int] = None, scheduler: Optional[str] = None,
                backend: str = 'auto') -> Runner:
    """
    Return the runner of the options: in process, ``workers`` local Dask workers, or ``scheduler``.

    Raises
    ------
    ValueError
        When both ``workers`` and ``scheduler`` are given, or ``workers < 1``.
    MissingExtraError
        When a Dask back end is asked for and Dask is not installed (the
        message names ``pip install "tdectl_ros[scale]"``).

    """
    if workers is not None and scheduler is not None:
        raise ValueError('give --workers or --scheduler, not both')
    if workers is None and scheduler is None:
        return InProcessRunner(backend)
    if workers is not None and workers < 1:
        raise ValueError(f'--workers: expected at least 1, got {workers}')
    require('scale', 'running on Dask (--workers, --scheduler)')
    from ._dask import DaskRunner
    return DaskRunner(workers=workers, scheduler=scheduler, backend=backend)
