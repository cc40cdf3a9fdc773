"""
The bound's summary file (YAML) and the comparison of a run against it.

Numpy and PyYAML only: ``tdectl simulate --bound`` and ``tdectl analyze
--bound`` use this module without CasADi.

RMSE windows (all with the definitions of :mod:`tdectl_ros.core.metrics`,
on the control-sample grid ``t_k = t_0 + k L``, ``k < K``, ``T = K L``):

===========  =================  ===================================
name         samples            printed as
===========  =================  ===================================
``whole``    all                ``0 <= t < T``
``from_2s``  ``t_k - t_0 >= 2``  ``t >= 2 s``
``from_4s``  ``t_k - t_0 >= 4``  ``4 <= t < T``
===========  =================  ===================================

A window with no sample has RMSE NaN (``null`` in the file).
"""

from dataclasses import dataclass
import math
from pathlib import Path
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple, Union

import numpy as np

from ..core.metrics import compute_metrics

__all__ = ['BoundFileError', 'BoundSummary', 'SUMMARY_KIND', 'SUMMARY_VERSION', 'WINDOWS',
           'Window', 'bound_ratio_table', 'load_bound', 'window_rmse']

#: Value of the ``kind`` key that marks a bound summary file.
SUMMARY_KIND = 'tdectl_bound_summary'
#: Version of the summary layout written by this package.
SUMMARY_VERSION = 1


@dataclass(frozen=True)
class Window:
    """An RMSE window: samples with ``t - t_0 >= start`` up to the end of the run."""

    name: str
    start: float
    label: str


#: The three windows every bound reports.
WINDOWS = (Window('whole', 0.0, '0 <= t < T'), Window('from_2s', 2.0, 't >= 2 s'),
           Window('from_4s', 4.0, '4 <= t < T'))


class BoundFileError(ValueError):
    """A file is not a readable bound summary."""


def window_rmse(t: np.ndarray, q: np.ndarray, yd: np.ndarray,
                windows: Sequence[Window] = WINDOWS) -> Dict[str, Tuple[np.ndarray, int]]:
    """
    Return ``{window name: (per-joint RMSE (n,), number of samples)}``.

    The RMSE is ``rmse_settled`` of :func:`tdectl_ros.core.metrics.compute_metrics`
    with ``settle_time`` = the window's start (NaN for an empty window).
    """
    t = np.asarray(t, dtype=float)
    q = np.asarray(q, dtype=float)
    out = {}
    for w in windows:
        m = compute_metrics(t, q, yd, q, q, saturated=np.zeros(q.shape, dtype=bool),
                            settle_time=w.start)
        out[w.name] = (np.asarray(m.rmse_settled, dtype=float),
                       int(np.count_nonzero((t - t[0]) >= w.start)))
    return out


@dataclass(frozen=True)
class BoundSummary:
    """
    What a bound summary file holds (see :meth:`BoundResult.write_summary`).

    ``rmse`` maps a window name of :data:`WINDOWS` to the per-joint RMSE
    (rad, NaN for an empty window) of the verified trajectory.
    """

    joints: Tuple[str, ...]
    control_period: float
    grid: float
    duration: float
    rmse: Mapping[str, np.ndarray]
    samples: Mapping[str, int]
    converged: bool
    status: str
    config: Optional[str] = None
    path: Optional[str] = None


def _nan_to_none(values: Sequence[float]) -> List[Optional[float]]:
    return [None if not math.isfinite(float(v)) else float(v) for v in values]


def _none_to_nan(values: Any, where: str) -> np.ndarray:
    if not isinstance(values, list) or not values:
        raise BoundFileError(f'{where}: expected a list of numbers (or null), got {values!r}')
    try:
        return np.array([math.nan if v is None else float(v) for v in values])
    except (TypeError, ValueError) as err:
        raise BoundFileError(f'{where}: expected numbers (or null), got {values!r}') from err


def load_bound(path: Union[str, Path]) -> BoundSummary:
    """
    Read a summary file written by ``tdectl bound`` (``bound_summary.yaml``).

    A directory is accepted too: its ``bound_summary.yaml`` is read.

    Raises
    ------
    BoundFileError
        When the file is missing, is not YAML, or is not a bound summary
        (``kind: tdectl_bound_summary``, version 1) with its fields.

    """
    import yaml
    p = Path(path)
    if p.is_dir():
        p = p / 'bound_summary.yaml'
    try:
        text = p.read_text(encoding='utf-8')
    except (OSError, UnicodeDecodeError) as err:
        raise BoundFileError(f'{p}: cannot read the bound summary ({err})') from err
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise BoundFileError(f'{p}: not a YAML file ({err})') from err
    if not isinstance(data, dict) or data.get('kind') != SUMMARY_KIND:
        got = data.get('kind') if isinstance(data, dict) else type(data).__name__
        raise BoundFileError(f'{p}: expected a bound summary (kind: {SUMMARY_KIND}, written by '
                             f'tdectl bound), got kind {got!r}')
    if data.get('version') != SUMMARY_VERSION:
        raise BoundFileError(f'{p}: expected summary version {SUMMARY_VERSION}, '
                             f'got {data.get("version")!r}')
    try:
        joints = tuple(str(j) for j in data['joints'])
        windows = data['windows']
        rmse = {w.name: _none_to_nan(windows[w.name]['rmse'], f'{p}: windows.{w.name}.rmse')
                for w in WINDOWS}
        samples = {w.name: int(windows[w.name]['samples']) for w in WINDOWS}
        solver = data['solver']
        summary = BoundSummary(
            joints=joints, control_period=float(data['control_period']),
            grid=float(data['grid']), duration=float(data['duration']), rmse=rmse,
            samples=samples, converged=bool(solver['converged']), status=str(solver['status']),
            config=data.get('config'), path=str(p))
    except (KeyError, TypeError, ValueError) as err:
        if isinstance(err, BoundFileError):
            raise
        raise BoundFileError(f'{p}: bound summary lacks or mangles a field ({err!r})') from err
    for name, values in rmse.items():
        if values.size != len(joints):
            raise BoundFileError(f'{p}: windows.{name}.rmse: expected {len(joints)} values '
                                 f'(joints {list(joints)}), got {values.size}')
    return summary


def bound_ratio_table(bound: BoundSummary, t: np.ndarray, q: np.ndarray, yd: np.ndarray,
                      joints: Sequence[str]) -> str:
    """
    Return lines that give each joint's RMSE of a run as a multiple of the bound's.

    The run's windows are measured from its first sample ``t[0]``; a window is
    compared only when it covers the same span as the bound's (same duration
    to half a sample), otherwise the line says why not.
    """
    t = np.asarray(t, dtype=float)
    if len(joints) != len(bound.joints):
        raise BoundFileError(f'--bound: the bound has {len(bound.joints)} joints '
                             f'{list(bound.joints)}, the run {len(joints)} {list(joints)}')
    L = float(np.median(np.diff(t))) if t.size > 1 else bound.control_period
    T_run = float(t[-1] - t[0]) + L
    run = window_rmse(t, q, yd)
    status = '' if bound.converged else f', solver NOT converged ({bound.status})'
    lines = [f'RMSE as a multiple of the bound ({bound.path or "bound"}: grid '
             f'{bound.grid * 1e3:g} ms, T = {bound.duration:g} s{status})']
    if tuple(joints) != bound.joints:
        lines.append(f'note: joint names differ: run {list(joints)}, bound {list(bound.joints)}')
    same_span = abs(T_run - bound.duration) <= 0.5 * L
    width = max(len(w.label) for w in WINDOWS)
    for w in WINDOWS:
        cells = []
        for j, name in enumerate(joints):
            b = float(bound.rmse[w.name][j])
            r = float(run[w.name][0][j])
            if not same_span:
                cells.append(f'{name} n/a (run T = {T_run:g} s, bound T = {bound.duration:g} s)')
            elif not (math.isfinite(b) and math.isfinite(r)):
                cells.append(f'{name} n/a (empty window)')
            elif b <= 0.0:
                cells.append(f'{name} {r:.4f} / {b:.4f} rad (bound is 0)')
            else:
                cells.append(f'{name} {r:.4f} / {b:.4f} rad = {r / b:.2f}x')
        lines.append(f'  {w.label.ljust(width)}  ' + '   '.join(cells))
    return '\n'.join(lines)
