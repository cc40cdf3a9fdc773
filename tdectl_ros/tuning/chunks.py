"""
Batch chunks: the unit of work of ``tdectl tune`` and ``tdectl study``.

A :class:`Chunk` is a base configuration and a list of members, each a set
of flat parameter overrides of the base; :func:`evaluate_chunk` builds the
members' configurations, runs them in one
:func:`~tdectl_ros.core.simulate_batch` call and reduces every member to its
per-joint metrics (:data:`METRICS`).  It is a pure function of the chunk, so
any process can run it, and the batch simulator computes each member
independently of the others in its batch (``test_chunks.py`` checks this
bit for bit), so how the members are split into chunks does not change any
member's numbers.

:func:`plan_chunks` splits a list of members into chunks of at most
``chunk_size`` that the batch simulator can run together (members of one
chunk share their limits, the one varied quantity a batch must share).
"""

from dataclasses import dataclass, field
import os
import time
from typing import Any, Dict, List, Mapping, Sequence, Tuple

import numpy as np

from ..bound.summary import window_rmse, WINDOWS
from ..core.config import Config
from ..core.metrics import compute_metrics
from ..core.simulate import simulate_batch

__all__ = ['Chunk', 'ChunkResult', 'METRICS', 'WINDOWS', 'evaluate_chunk', 'plan_chunks',
           'gather_metrics', 'DEFAULT_CHUNK_SIZE']

#: Members per chunk unless told otherwise (docs/tuning.md, "Cost against the chunk size":
#: 4 to 16 members cost least per member, 128 about 1.3x more; 16 members of 10 s at 1 ms
#: hold ~45 MB of time series, and a 16 x 8 generation makes 8 chunks to share out).
DEFAULT_CHUNK_SIZE = 16

#: The per-joint metrics of every member (definitions in :mod:`tdectl_ros.core.metrics`).
METRICS = ('rmse', 'rmse_settled', 'max_abs_error', 'saturation_time', 'chattering')


@dataclass(frozen=True)
class Chunk:
    """
    One ``simulate_batch`` call's worth of members.

    Attributes
    ----------
    index : int
        Position of the chunk in its run (results are put back by it).
    base : Config
        The configuration every member starts from.
    members : tuple of mapping
        Flat parameter overrides of ``base``, one per member.
    duration : float
        Simulated time, s.
    settle : float
        Start of the ``rmse_settled`` window, s.
    ideal_chattering : bool
        Also compute the chattering index of each member's clipped
        inverse-dynamics torque along its reference (``chattering_ideal``).
    backend : str
        Backend of ``simulate_batch``.

    """

    index: int
    base: Config
    members: Tuple[Mapping[str, Any], ...]
    duration: float
    settle: float = 1.0
    ideal_chattering: bool = False
    backend: str = 'auto'


@dataclass(frozen=True)
class ChunkResult:
    """
    The metrics of a chunk's members: ``metrics[name]`` is ``(B, n)``.

    ``seconds`` and ``cpu_seconds`` are the wall and process CPU time of the
    evaluation, ``pid`` the process that ran it.
    """

    index: int
    metrics: Mapping[str, np.ndarray]
    seconds: float
    cpu_seconds: float
    pid: int
    members: int = field(default=0)


def _member_configs(chunk: Chunk) -> List[Config]:
    return [chunk.base.with_params(dict(m)) if m else chunk.base for m in chunk.members]


def evaluate_chunk(chunk: Chunk) -> ChunkResult:
    """
    Run the members of ``chunk`` in one batch and return their metrics.

    Metrics: :data:`METRICS` (``rmse_settled`` over ``t >= chunk.settle``),
    ``rmse_<window>`` for each window of the bound
    (:data:`tdectl_ros.bound.summary.WINDOWS`: ``whole``, ``from_2s``,
    ``from_4s``), and with
    ``chunk.ideal_chattering`` the ``chattering_ideal`` of each member.
    """
    start, cpu = time.perf_counter(), time.process_time()
    configs = _member_configs(chunk)
    res = simulate_batch(configs, duration=chunk.duration, backend=chunk.backend)
    m = compute_metrics(res.t, res.q, res.yd, res.u, res.tau_cmd, limits=res.limits,
                        settle_time=chunk.settle)
    out: Dict[str, np.ndarray] = {name: np.asarray(getattr(m, name), dtype=float)
                                  for name in METRICS}
    for name, (rmse, _) in window_rmse(res.t, res.q, res.yd).items():
        out[f'rmse_{name}'] = rmse
    if chunk.ideal_chattering:
        out['chattering_ideal'] = np.stack([ideal_chattering(c, res.t) for c in configs])
    return ChunkResult(chunk.index, out, time.perf_counter() - start,
                       time.process_time() - cpu, os.getpid(), len(configs))


def ideal_chattering(cfg: Config, t: np.ndarray) -> np.ndarray:
    """Return the chattering index of ``cfg``'s clipped inverse-dynamics torque on ``t``."""
    from ..analysis.anticipation import clipped_ideal_torque
    u = clipped_ideal_torque(cfg, t)
    return np.asarray(compute_metrics(t, u, u, u, u, saturated=np.zeros(u.shape, dtype=bool)
                                      ).chattering, dtype=float)


def _batch_key(base: Config, member: Mapping[str, Any]) -> Tuple[Any, ...]:
    lo = member.get('limits.effort_min', base.limits.effort_min)
    hi = member.get('limits.effort_max', base.limits.effort_max)
    return tuple(float(v) for v in lo), tuple(float(v) for v in hi)


def plan_chunks(base: Config, members: Sequence[Mapping[str, Any]], *, chunk_size: int,
                duration: float, settle: float, ideal_chattering: bool = False,
                first_index: int = 0, backend: str = 'auto'
                ) -> Tuple[List[Chunk], List[List[int]]]:
    """
    Split ``members`` into chunks; return them and, per chunk, the member positions.

    Members are grouped by their limits (first appearance first), each group
    cut into chunks of at most ``chunk_size`` in member order.
    """
    if chunk_size < 1:
        raise ValueError(f'chunk_size: expected >= 1, got {chunk_size}')
    groups: Dict[Tuple[Any, ...], List[int]] = {}
    for i, member in enumerate(members):
        groups.setdefault(_batch_key(base, member), []).append(i)
    chunks: List[Chunk] = []
    where: List[List[int]] = []
    for idx in groups.values():
        for s in range(0, len(idx), chunk_size):
            part = idx[s:s + chunk_size]
            chunks.append(Chunk(first_index + len(chunks), base,
                                tuple(dict(members[i]) for i in part), float(duration),
                                float(settle), ideal_chattering, backend))
            where.append(part)
    return chunks, where


def gather_metrics(results: Sequence[ChunkResult], where: Sequence[Sequence[int]],
                   count: int) -> Dict[str, np.ndarray]:
    """
    Put the chunk results back in member order: ``{metric: (count, n)}``.

    ``results[c]`` belongs to the chunk whose members are ``where[c]``.

    Raises
    ------
    ValueError
        When a member is given twice or not at all (a lost or duplicated result).

    """
    out: Dict[str, np.ndarray] = {}
    seen = np.zeros(count, dtype=int)
    for res, idx in zip(results, where):
        for name, values in res.metrics.items():
            if name not in out:
                out[name] = np.full((count,) + values.shape[1:], np.nan)
            out[name][list(idx)] = values
        seen[list(idx)] += 1
    if not np.all(seen == 1):
        raise ValueError(f'chunk results: expected each of {count} members once, got '
                         f'{int((seen == 0).sum())} missing and {int((seen > 1).sum())} '
                         'repeated')
    return out
