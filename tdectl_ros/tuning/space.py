"""
The gains ``tdectl tune`` searches, and the admissible region a candidate must lie in.

Search space
------------
Each tuned gain of a joint (or a scalar gain) is one coordinate in ``[0, 1]``,
mapped to the gain's range logarithmically (linearly for ``mu``):

=========  ============================================  =========================
gain       range                                         unit
=========  ============================================  =========================
``mbar``   ``[0.05 min_q M_ii(q), 2 max_q M_ii(q)]``     kg m^2 (nominal plant,
                                                         over the workspace below)
``k1``     ``[0.1, r / L]``                              1/s
``k2``     ``[0.1, r / L]``                              1/s
``j``      ``[1.0, r / L]``                              1/s
``p1``     ``[0.6, r / L]``                              1/s
``p2``     ``[1.0, 1e4]``                                N m s/rad
``sigma``  ``[0.1, 1e3]``                                s/rad
``mu``     ``[0.05, 0.95]`` (linear)
``beta``   ``[1e-4, 1.0]``
``gamma``  ``[1e-3, 1e2]``                               1/s
``kp``     tdc ``[1.0, (r / L)^2]``; pd ``[0.1, r Mbar_ii / L^2]``
``kd``     tdc ``[0.1, r / L]``; pd ``[0.01, r Mbar_ii / L]``
=========  ============================================  =========================

``r`` is the largest admitted ``K L`` (``--max-rate``, default 0.5): the
parameter table refuses ``K L >= 1`` (rule ``gains_act_within_a_period``), the
margin keeps the discrete loop far from that edge.  Every value is rounded
to 6 significant digits, so the gains written to the output file are exactly
the ones that were scored.

The gains tuned by default are the law's own choice
(:attr:`~tdectl_ros.core.laws.spec.LawSpec.tunable`); a gain the law declares
as a rate gain (:attr:`~tdectl_ros.core.laws.spec.LawSpec.rate_gains`) is
searched up to ``r`` times the table's bound on it: ``r / L`` for a rate,
``r / L^2`` for a square rate, times ``Mbar_ii`` for a torque gain that acts
through the inertia (the ``kp``, ``kd`` rows above: the first range is that
of a rate gain, the second that of a torque gain).

Admissible region
-----------------
A candidate is admissible when

1. it builds a valid :class:`~tdectl_ros.core.config.Config`: every type,
   bound and cross-field rule of the parameter table (:data:`RULES`), among
   them the proof conditions of the paper, which the table holds as bounds:
   ``p1 > 0.5`` (Eq. 41), ``J > 0.5`` (Eq. 13), ``0 < mu < 1`` (Eq. 29);
2. for a law with Mbar (the TDE laws), Lemma 1 holds with a margin: the
   largest spectral radius of ``I - M(q)^-1 Mbar`` on the nominal plant over
   the workspace the reference visits is at most ``rho_max`` (``--rho-max``,
   default 0.9).  That workspace is the box spanned per joint by the reference
   over the run (sampled every 1 ms) and the initial position, gridded with
   25 points per joint (:func:`reference_workspace`).

A candidate outside the region is never simulated; the optimiser is told a
penalty instead (see :mod:`tdectl_ros.tuning.tune`).
"""

from dataclasses import dataclass
import math
from typing import Any, Dict, Mapping, Optional, Sequence, Tuple

import numpy as np

from ..core.build import build_model, build_reference
from ..core.config import Config
from ..core.errors import ConfigError
from ..core.laws import get_law
from ..core.stability import check_lemma1, Lemma1Report, workspace_grid

__all__ = ['TUNABLE', 'Dimension', 'SearchSpace', 'Region', 'Candidate', 'search_space',
           'reference_workspace', 'round_gain', 'uses_mbar']

#: Every gain that can be tuned (``--gains``), with whether it has one value per joint.
TUNABLE: Mapping[str, bool] = {
    'mbar': True, 'k1': True, 'k2': True, 'j': True, 'p1': True, 'p2': True, 'kp': True,
    'kd': True, 'sigma': False, 'mu': False, 'beta': False, 'gamma': False}

#: Significant digits of every tuned value.
DIGITS = 6
#: Grid points per joint of the Lemma 1 workspace.
WORKSPACE_POINTS = 25


def round_gain(value: float) -> float:
    """Round ``value`` to :data:`DIGITS` significant digits."""
    return float(f'{float(value):.{DIGITS}g}')


def uses_mbar(law: str) -> bool:
    """Return True for the laws with an Mbar (where Lemma 1 applies)."""
    return get_law(law).uses_mbar


@dataclass(frozen=True)
class Dimension:
    """One coordinate of the search: a gain (of one joint), its range and its scale."""

    gain: str
    joint: Optional[int]
    lower: float
    upper: float
    log: bool = True

    @property
    def label(self) -> str:
        """Return ``mbar[0]`` (per joint) or ``mu`` (scalar)."""
        return self.gain if self.joint is None else f'{self.gain}[{self.joint}]'

    def to_unit(self, value: float) -> float:
        """Map a gain to ``[0, 1]`` (clipped into the range)."""
        v = min(max(float(value), self.lower), self.upper)
        if self.log:
            return (math.log(v) - math.log(self.lower)) / (math.log(self.upper)
                                                           - math.log(self.lower))
        return (v - self.lower) / (self.upper - self.lower)

    def from_unit(self, u: float) -> float:
        """Map ``u`` in ``[0, 1]`` (clipped) to the gain, rounded (:func:`round_gain`)."""
        u = min(max(float(u), 0.0), 1.0)
        if self.log:
            value = math.exp(math.log(self.lower) + u * (math.log(self.upper)
                                                         - math.log(self.lower)))
        else:
            value = self.lower + u * (self.upper - self.lower)
        return round_gain(min(max(value, self.lower), self.upper))


@dataclass(frozen=True)
class Candidate:
    """
    One point of the search, decoded.

    ``overrides`` are the flat gain parameters (``gains.k1: [..]``);
    ``config`` is ``None`` and ``reason`` says why when the candidate is not
    admissible; ``lemma1`` is the largest spectral radius over the workspace
    (NaN when not computed: a law without Mbar, or a candidate refused first
    by the table).
    """

    unit: Tuple[float, ...]
    overrides: Mapping[str, Any]
    config: Optional[Config]
    reason: Optional[str]
    lemma1: float

    @property
    def admissible(self) -> bool:
        """Return True when the candidate is inside the admissible region."""
        return self.reason is None


@dataclass(frozen=True)
class Region:
    """
    The admissible region's Lemma 1 part: the nominal model and the workspace grid.

    ``rho_max`` is the bound on the spectral radius; ``workspace`` the
    ``(P, n)`` grid (:func:`reference_workspace`).
    """

    rho_max: float
    workspace: np.ndarray
    lower: Tuple[float, ...]
    upper: Tuple[float, ...]
    applies: bool

    def lemma1(self, cfg: Config) -> Lemma1Report:
        """Return Lemma 1 of ``cfg``'s Mbar on ``cfg``'s plant over the workspace."""
        return check_lemma1(build_model(cfg), cfg.gains.mbar, self.workspace)

    def check(self, cfg: Config) -> Tuple[Optional[str], float]:
        """Return ``(None or the reason cfg is outside, max spectral radius or NaN)``."""
        if not self.applies:
            return None, math.nan
        rho = self.lemma1(cfg).max_spectral_radius
        if not rho <= self.rho_max:
            return (f'Lemma 1: max spectral radius of I - M(q)^-1 Mbar {rho:.4f} > '
                    f'{self.rho_max:g} over the workspace', rho)
        return None, rho

    def text(self) -> str:
        """Return the workspace box in words."""
        box = ', '.join(f'[{lo:+.3f}, {hi:+.3f}]' for lo, hi in zip(self.lower, self.upper))
        return (f'Lemma 1 max spectral radius <= {self.rho_max:g} on the nominal plant over '
                f'q in {box} rad ({self.workspace.shape[0]} points)')


def reference_workspace(cfg: Config, *, duration: Optional[float] = None,
                        points: int = WORKSPACE_POINTS
                        ) -> Tuple[np.ndarray, Tuple[float, ...], Tuple[float, ...]]:
    """
    Return the grid over the box the reference visits, and the box.

    The box spans, per joint, the reference sampled every 1 ms over
    ``[0, duration]`` (default ``simulation.duration``) and the initial
    position ``simulation.q0``; the grid has ``points`` per joint.
    """
    T = cfg.simulation.duration if duration is None else float(duration)
    t = np.arange(0.0, T + 1e-12, 1e-3)
    yd = np.asarray(build_reference(cfg).evaluate(t)[0], dtype=float)
    q0 = np.asarray(cfg.simulation.q0, dtype=float)
    lo = np.minimum(yd.min(axis=0), q0)
    hi = np.maximum(yd.max(axis=0), q0)
    return (workspace_grid(lo, hi, points), tuple(float(v) for v in lo),
            tuple(float(v) for v in hi))


@dataclass(frozen=True)
class SearchSpace:
    """The coordinates of the search for one law, and how a point becomes a configuration."""

    law: str
    dims: Tuple[Dimension, ...]

    @property
    def gains(self) -> Tuple[str, ...]:
        """Return the tuned gain names, in order."""
        return tuple(dict.fromkeys(d.gain for d in self.dims))

    def encode(self, cfg: Config) -> np.ndarray:
        """Return ``cfg``'s gains as a point of ``[0, 1]^d`` (clipped into the ranges)."""
        return np.array([d.to_unit(_gain_value(cfg, d)) for d in self.dims])

    def overrides(self, unit: Sequence[float], base: Config) -> Dict[str, Any]:
        """Return the flat gain parameters of point ``unit`` (other joints from ``base``)."""
        out: Dict[str, Any] = {}
        for d, u in zip(self.dims, unit):
            key = f'gains.{d.gain}'
            value = d.from_unit(u)
            if d.joint is None:
                out[key] = value
            else:
                current = out.get(key, list(getattr(base.gains, d.gain)))
                current[d.joint] = value
                out[key] = current
        return out

    def candidate(self, unit: Sequence[float], base: Config, region: Region) -> Candidate:
        """Decode ``unit`` and check it against the table and ``region``."""
        u = tuple(float(v) for v in unit)
        over = self.overrides(u, base)
        try:
            cfg = base.with_params(over)
        except ConfigError as err:
            reason = str(err).removeprefix('update: ')     # Config.with_params' source
            return Candidate(u, over, None, f'parameter table: {reason}', math.nan)
        outside, rho = region.check(cfg)
        return Candidate(u, over, None if outside else cfg, outside, rho)


def _gain_value(cfg: Config, d: Dimension) -> float:
    value = getattr(cfg.gains, d.gain)
    return float(value if d.joint is None else value[d.joint])


def _mass_diagonal(cfg: Config, workspace: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    mm = build_model(cfg).mass_matrix(workspace)
    diag = np.diagonal(mm, axis1=-2, axis2=-1)
    return diag.min(axis=0), diag.max(axis=0)


def search_space(cfg: Config, *, law: Optional[str] = None,
                 gains: Optional[Sequence[str]] = None, max_rate: float = 0.5,
                 workspace: Optional[np.ndarray] = None) -> SearchSpace:
    """
    Build the search space of ``law`` (default ``cfg.law``) around ``cfg`` (module docstring).

    Raises
    ------
    ConfigError
        For an unknown gain name, a gain the law does not use, or ``max_rate``
        outside ``(0, 1)``.

    """
    law = cfg.law if law is None else law
    names = tuple(get_law(law).tunable if not gains else gains)
    for name in names:
        if name not in TUNABLE:
            raise ConfigError(f'gains: expected names among {list(TUNABLE)}, got {name!r}')
    if len(set(names)) != len(names):
        raise ConfigError(f'gains: expected each name once, got {list(names)}')
    if 'mbar' in names and not uses_mbar(law):
        raise ConfigError(f'gains: law {law} has no Mbar')
    if not 0.0 < max_rate < 1.0:
        raise ConfigError(f'max_rate: expected a value in (0, 1) (the table refuses K L >= 1),'
                          f' got {max_rate:g}')
    L = cfg.control_period
    rate = max_rate / L
    n = cfg.n_joints
    if workspace is None:
        workspace = reference_workspace(cfg)[0]
    dims = []
    for name in names:
        for i in (range(n) if TUNABLE[name] else (None,)):
            lo, hi, log = _range(cfg, law, name, i, rate, L, max_rate, workspace)
            if not 0.0 < lo < hi:
                raise ConfigError(f'gains.{name}: empty search range [{lo:g}, {hi:g}] at '
                                  f'L = {L:g} s')
            dims.append(Dimension(name, i, lo, hi, log))
    return SearchSpace(law, tuple(dims))


def _range(cfg: Config, law: str, name: str, i: Optional[int], rate: float, L: float,
           max_rate: float, workspace: np.ndarray) -> Tuple[float, float, bool]:
    fixed = {'k1': (0.1, rate), 'k2': (0.1, rate), 'j': (1.0, rate), 'p1': (0.6, rate),
             'p2': (1.0, 1e4), 'sigma': (0.1, 1e3), 'beta': (1e-4, 1.0), 'gamma': (1e-3, 1e2)}
    if name in fixed:
        lo, hi = fixed[name]
        return lo, hi, True
    if name == 'mu':
        return 0.05, 0.95, False
    assert i is not None
    if name == 'mbar':
        dmin, dmax = _mass_diagonal(cfg, workspace)
        return 0.05 * float(dmin[i]), 2.0 * float(dmax[i]), True
    # kp, kd: as the law declares them (a rate or a torque gain through Mbar)
    declared = {r.gain: r for r in get_law(law).rate_gains}.get(name)
    order = declared.order if declared is not None else (2 if name == 'kp' else 1)
    if declared is not None and declared.per_mbar:
        return (0.1 if order == 2 else 0.01), max_rate * float(cfg.gains.mbar[i]) / L ** order, \
            True
    return (1.0 if order == 2 else 0.1), rate ** order, True
