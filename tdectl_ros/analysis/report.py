"""
Metrics table, CSV and figures of recorded runs: ``tdectl analyze``.

The time axis is the controller state's ``stamp`` row (one sample per
control step).  Per joint, :func:`aligned_series` takes from the state topic
the measured position ``q``, the reference ``yd``, the commanded and the
applied torque, the saturation flags and the diagnostics, and from
``/joint_states`` the velocity (and reported effort) of the latest sample
whose ``header.stamp`` is not after the control step (NaN when there is
none: "no data" is never a zero).  The metrics are
:func:`tdectl_ros.core.metrics.compute_metrics` with the recorded saturation
flags, so a bag of a closed loop gives the numbers of the same offline
simulation.

CSV columns: ``t``, then per joint ``q_i, qd_i, yd_i, tau_cmd_i, u_i``
(``i`` = 1, 2, ... in the state's joint order, as ``tdectl simulate --csv``
writes them), then per joint ``saturated_i`` and one column per remaining
state signal ``<signal>_i``.
"""

import csv
from dataclasses import dataclass, field
from pathlib import Path
import sys
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

from .bag import Bag, BagDamagedError, BagError, JOINT_STATE_TOPIC, read_bag, recover, STATE_TOPIC
from ..bound.summary import bound_ratio_table, BoundFileError, load_bound
from ..core.metrics import compute_metrics, format_table, Metrics
from ..extras import MissingExtraError, require

__all__ = ['Series', 'aligned_series', 'bag_metrics', 'infer_limits', 'run_analyze',
           'series_columns', 'write_series_csv']

#: Columns written per joint, in order, before the diagnostics.
CORE_COLUMNS = ('q', 'qd', 'yd', 'tau_cmd', 'u')
_STATE_CORE = ('stamp', 'q', 'yd', 'tau_cmd', 'u', 'saturated')


@dataclass(frozen=True)
class Series:
    """Per-step series of one run: ``t`` ``(K,)`` s and ``(K, n)`` arrays."""

    t: np.ndarray
    joints: Tuple[str, ...]
    q: np.ndarray          # rad
    qd: np.ndarray         # rad/s
    yd: np.ndarray         # rad
    tau_cmd: np.ndarray    # N m
    u: np.ndarray          # N m
    saturated: np.ndarray  # bool
    effort: Optional[np.ndarray] = None      # N m, as the robot reported it
    extra: Dict[str, np.ndarray] = field(default_factory=dict)


def _latest(stamps: np.ndarray, values: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Sample of ``values`` with the latest stamp <= t (NaN before the first)."""
    order = np.argsort(stamps, kind='stable')
    s = stamps[order]
    # 1 us tolerance: stamps and times come from different float conversions
    # of the same ns (at epoch times a double resolves ~0.2 us).
    idx = np.searchsorted(s, t + 1e-6, side='right') - 1
    out = np.full(t.shape, np.nan)
    ok = idx >= 0
    out[ok] = values[order][idx[ok]]
    return out


def aligned_series(bag: Bag) -> Series:
    """Build the :class:`Series` of ``bag`` on the controller state's time axis."""
    st = bag.state
    if st is None:
        raise BagError(f'{bag.path}: no controller state to analyse')
    missing = [s for s in _STATE_CORE if s not in st.signals]
    if missing:
        raise BagError(f'{bag.path}: state layout lacks {missing} (has {st.signals})')
    t = st.t
    K, n = t.size, len(st.joints)
    qd = np.full((K, n), np.nan)
    effort = np.full((K, n), np.nan)
    js = bag.joint_states
    if js is not None:
        for j, name in enumerate(st.joints):
            if name in js.names:
                col = js.names.index(name)
                qd[:, j] = _latest(js.stamp, js.velocity[:, col], t)
                effort[:, j] = _latest(js.stamp, js.effort[:, col], t)
    extra = {s: st[s] for s in st.signals if s not in _STATE_CORE}
    return Series(t, st.joints, st['q'], qd, st['yd'], st['tau_cmd'], st['u'],
                  st['saturated'] > 0.5, effort if js is not None else None, extra)


def bag_metrics(series: Series, *, mape_guard: float = 0.05, settle_time: float = 1.0
                ) -> Metrics:
    """Return the per-joint metrics of ``series`` (recorded saturation flags)."""
    return compute_metrics(series.t, series.q, series.yd, series.u, series.tau_cmd,
                           saturated=series.saturated, mape_guard=mape_guard,
                           settle_time=settle_time)


def infer_limits(bag: Bag, series: Series) -> Optional[Tuple[np.ndarray, np.ndarray]]:
    """
    Return the torque limits ``(effort_min, effort_max)`` of a run, if known.

    From the bag's custom data when the writer stored them, or the
    ``effort_min``/``effort_max`` rows of the controller state; otherwise, per
    joint, the applied torque of the saturated samples (``u`` equals the
    limit the command crossed).  A limit never reached is NaN; ``None`` when
    nothing is known.
    """
    stored = bag.limits()
    if stored is not None and stored[0].size == len(series.joints):
        return stored
    if bag.state is not None and {'effort_min', 'effort_max'} <= set(bag.state.signals):
        lo_rec, hi_rec = bag.state['effort_min'], bag.state['effort_max']
        if lo_rec.size and np.all(np.isfinite(lo_rec)) and np.all(np.isfinite(hi_rec)):
            return lo_rec[0].copy(), hi_rec[0].copy()      # published with every state
    lo = np.full(len(series.joints), np.nan)
    hi = np.full(len(series.joints), np.nan)
    for j in range(len(series.joints)):
        sat = series.saturated[:, j]
        over = sat & (series.tau_cmd[:, j] > series.u[:, j])
        under = sat & (series.tau_cmd[:, j] < series.u[:, j])
        if over.any():
            hi[j] = float(np.median(series.u[over, j]))
        if under.any():
            lo[j] = float(np.median(series.u[under, j]))
    if not (np.isfinite(lo).any() or np.isfinite(hi).any()):
        return None
    return lo, hi


def series_columns(joints: Sequence[str], extra: Sequence[str] = ()) -> List[str]:
    """Return the CSV header for ``joints`` and the extra per-joint signals."""
    idx = range(1, len(joints) + 1)
    cols = ['t'] + [f'{c}_{i}' for i in idx for c in CORE_COLUMNS]
    return cols + [f'{s}_{i}' for i in idx for s in extra]


def write_series_csv(path, series: Series) -> Path:
    """Write ``series`` as CSV (columns in the module docstring); return the path."""
    extra_names = ['saturated'] + list(series.extra)
    blocks = [series.t[:, None]]
    for j in range(len(series.joints)):
        blocks.append(np.stack([series.q[:, j], series.qd[:, j], series.yd[:, j],
                                series.tau_cmd[:, j], series.u[:, j]], axis=1))
    for j in range(len(series.joints)):
        cols = [series.saturated[:, j].astype(float)] + [series.extra[s][:, j]
                                                         for s in series.extra]
        blocks.append(np.stack(cols, axis=1))
    table = np.concatenate(blocks, axis=1)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open('w', newline='') as fh:
        writer = csv.writer(fh)
        writer.writerow(series_columns(series.joints, extra_names))
        # repr-exact floats: the CSV round-trips to the same doubles.
        writer.writerows([[repr(float(v)) for v in row] for row in table])
    return path


def _load(path: str, recover_damaged: bool) -> Tuple[Bag, str]:
    """Read the bag at ``path``; with ``recover_damaged`` rebuild it first when it is damaged."""
    bag_path = Path(path)
    topics = (STATE_TOPIC, JOINT_STATE_TOPIC)
    if not recover_damaged:
        return read_bag(bag_path, topics=topics), ''
    why = 'no metadata.yaml'
    if bag_path.is_dir() and (bag_path / 'metadata.yaml').is_file():
        try:
            return read_bag(bag_path, topics=topics), ''
        except BagDamagedError as err:
            why = str(err)
    elif not bag_path.is_dir():
        read_bag(bag_path)          # raises the error that says what the path is
    rec = recover(bag_path)
    found = any(s.damage for s in rec.scans) or any(rec.undecodable.values())
    note = f'{bag_path}: ' + ('' if found else f'{why}; ') + rec.summary()
    try:
        return read_bag(rec.path, topics=topics), note
    except BagError as err:
        raise BagError(f'{err} (after recovery: {note})') from err


def run_analyze(bag_path: str, *, compare: Sequence[str] = (), output: Optional[str] = None,
                csv: Optional[str] = None, mape_guard: float = 0.05, settle_time: float = 1.0,
                plots: bool = True, bound_file: Optional[str] = None, recover: bool = False,
                out=None) -> int:
    """
    Run ``tdectl analyze``: metrics table, figures and CSV of recorded bags.

    ``bag_path`` and ``compare`` are bag directories; figures go to ``output``
    (default ``<BAG>_analysis``), the aligned series of the first bag to ``csv``;
    ``bound_file`` is a summary of ``tdectl bound``; ``recover`` rebuilds a
    damaged bag before analysing it.  Returns the exit code (2: one-line error).
    """
    out = sys.stdout if out is None else out
    try:
        require(('bag', 'plot') if plots else ('bag',),
                'reading bags and drawing figures (skip them with --no-plots)' if plots
                else 'reading bags')
        if mape_guard < 0.0:
            raise BagError(f'--mape-guard: expected a value >= 0 rad, got {mape_guard}')
        bound = load_bound(bound_file) if bound_file else None
        runs: List[Tuple[str, Series]] = []
        limits = None
        rows: Dict[str, Metrics] = {}
        for path in [bag_path] + list(compare):
            bag, note = _load(path, recover)
            if note:
                print(note, file=out)
            series = aligned_series(bag)
            if runs and series.joints != runs[0][1].joints:
                raise BagError(f'{path}: joints {series.joints} differ from those of '
                               f'{bag_path} {runs[0][1].joints}')
            label = bag.path.name or str(bag.path)
            while label in rows:
                label += "'"
            rows[label] = bag_metrics(series, mape_guard=mape_guard, settle_time=settle_time)
            runs.append((label, series))
            if limits is None:
                limits = infer_limits(bag, series)
        print(format_table(rows, runs[0][1].joints), file=out)
        for label, series in runs:
            if bound is not None:
                print(f'{label}: ' + bound_ratio_table(bound, series.t, series.q, series.yd,
                                                       series.joints), file=out)
        if plots:
            first = Path(bag_path)
            out_dir = Path(output) if output else first.with_name(first.name + '_analysis')
            from .plots import plot_runs
            files = plot_runs(runs, out_dir, limits=limits)
            print(f'figures: {len(files)} PNG files in {out_dir}', file=out)
        if csv:
            csv_path = write_series_csv(csv, runs[0][1])
            print(f'csv: {csv_path} ({runs[0][1].t.size} rows)', file=out)
    except (BagError, BoundFileError, OSError, MissingExtraError) as err:
        text = ' '.join(str(err).split())       # one line, whatever the source said
        print(f'tdectl analyze: error: {text}', file=sys.stderr)
        return 2
    return 0
