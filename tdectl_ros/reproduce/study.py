"""
Which closed loops the reproduction runs, and running them.

A run is addressed by a :class:`RunKey`: the :class:`GroupId` of its batch
(a :class:`Reading` of the paper and a :class:`Law`) and the
:class:`MemberId` inside it (a :class:`~.paper.Case` and a :class:`Variant`).
:func:`study_groups` lists the batches a :class:`Settings` asks for;
:func:`run_study` runs each as one :func:`tdectl_ros.core.simulate_batch`
call, reduces every member to a :class:`RunRecord` and collects the
:class:`Evidence`.  :meth:`Study.get` raises :class:`MissingRunError` for a
run the study does not have.

Batches: ``simulate_batch`` needs one law, one control period, one duration,
the same option strings and the same plant modes across its members, so every
reading that changes an option or a plant mode is a batch of its own; readings
that only change numbers (the disturbance as printed, Mbar, J, K2) ride along
as members.  ``test_no_two_groups_could_share_a_batch`` checks that no two
groups could be merged.
"""

from dataclasses import dataclass, field
import math
import time
from typing import Any, Callable, Dict, List, Mapping, Optional, Tuple

import numpy as np

from .evidence import (chatter_split, ChatterSplit, config_facts, ConfigFacts, lemma1_evidence,
                       Lemma1Evidence, rho_along, theta_spans, torque_demand, TorqueDemand)
from .paper import Case
from .. import machine
from ..core import compute_metrics, Config, get_law, load_params_file, Metrics, simulate_batch
from ..core.backend import resolve_backend
from ..core.modes import AuxSystem, Compensation, DisturbanceType, Gravity, Mode
from ..resources import config_path

__all__ = ['Law', 'Reading', 'Variant', 'GroupId', 'MemberId', 'RunKey', 'MissingRunError',
           'Settings', 'Group', 'ShippedConfigs', 'RunRecord', 'GroupTiming', 'Evidence',
           'RunInfo', 'Study', 'ABLATIONS', 'CASES', 'GRAVITY_PRINTED_LAWS', 'study_groups',
           'member_config', 'run_study']


class Law(Mode):
    """The laws of the study (values: the ``law`` parameter), in the order of Table II."""

    TDE = 'tde_backstepping'        # ref. [23] reconstruction
    AUX = 'aux_backstepping'        # ref. [37] stand-in B1
    MODEL = 'model_backstepping'    # ref. [37] stand-in B2
    PROPOSED = 'proposed'

    @property
    def label(self) -> str:
        """Return the short label of the law registry (``'[23]'``, ``'[37]-B1'``, ...)."""
        return get_law(self.value).label

    @property
    def uses_mbar(self) -> bool:
        """Return True for the time-delay-estimation laws (the ones with an Mbar)."""
        return get_law(self.value).uses_mbar


class Reading(Mode):
    """A reading of the paper: what a batch changes with respect to the default."""

    MAIN = 'main'                                   # the default reading
    GRAVITY_PRINTED = 'gravity_printed'             # Eq. (45) as printed
    COMPENSATION_DERIVED = 'compensation_derived'   # Eq. (44) with the derived sign
    COMPENSATION_NONE = 'compensation_none'         # no compensation term
    NO_OBSERVER = 'no_observer'
    AUX_OFF = 'aux_off'
    AUX_NO_NORM_TERM = 'aux_no_norm_term'
    NO_ADAPTIVE = 'no_adaptive'
    COARSE = 'coarse'                               # the coarse control period
    RECOMMENDED = 'recommended'                     # recommended.yaml, coarse period


class Variant(Mode):
    """What a member changes in its case's configuration (numbers only)."""

    PAPER = 'paper'                             # the case as shipped
    DIST_PRINTED = 'dist_printed'               # the disturbance as printed
    MBAR_LEMMA1 = 'mbar_lemma1'                 # Settings.mbar_lemma1
    J_ALT = 'j_alt'                             # Settings.j_alt
    MBAR_LEMMA1_J_ALT = 'mbar_lemma1_j_alt'     # both
    RECOMMENDED = 'recommended'                 # recommended.yaml with the case's K2


@dataclass(frozen=True)
class GroupId:
    """One batch: a reading and a law."""

    reading: Reading
    law: Law

    def __str__(self) -> str:
        """Return ``reading/law``."""
        return f'{self.reading}/{self.law}'


@dataclass(frozen=True)
class MemberId:
    """One closed loop of a batch: a case and a variant of it."""

    case: Case
    variant: Variant = Variant.PAPER

    def __str__(self) -> str:
        """Return ``case<N>`` or ``case<N>/<variant>``."""
        tag = f'case{int(self.case)}'
        return tag if self.variant is Variant.PAPER else f'{tag}/{self.variant}'


@dataclass(frozen=True)
class RunKey:
    """The address of one run of the study."""

    group: GroupId
    member: MemberId

    def __str__(self) -> str:
        """Return ``reading/law member``."""
        return f'{self.group} {self.member}'


class MissingRunError(LookupError):
    """A run was asked for that the study does not have."""

    def __init__(self, key: RunKey, settings: 'Settings'):
        self.key = key
        scope = ('--quick' if settings.quick else '--no-ablations' if not settings.ablations
                 else 'the full study')
        super().__init__(f'run {key}: expected a run of this study ({scope}), got none; '
                         'study_groups() lists the runs a Settings asks for')


@dataclass(frozen=True)
class Settings:
    """
    What the study runs and how it judges the runs (defaults: the full reproduction).

    Attributes
    ----------
    period, duration : float
        L and T of the main runs, s.
    short_duration : float
        T of the gravity and ablation runs at L = ``period``, s.
    coarse_period : float
        The other reading of L, s (runs ``duration``).
    horizons : tuple of float
        T at which the metrics are also taken, s.
    mape_guard, mape_guards : float, tuple of float
        The MAPE guard of the tables, and the guards of the guard table, rad.
    mbar_lemma1 : tuple of float
        An Mbar that satisfies Lemma 1 on the paper's arm.
    j_alt : float
        An alternative observer gain J, 1/s.
    torque_classes : tuple of (float, str)
        Upper bounds of the chattering ratio (chattering index over that of
        the clipped ideal torque) and the Table II label of each class.
    theta_constant_tol : float
        theta_hat counts as constant when it departs from pure leakage by
        less than this fraction of theta(0).
    chatter_ratio : float
        The chattering counts as caused by the Lemma 1 violation when it is
        this many times larger inside the violating samples than outside.
    lemma1_step, lemma1_grid_points : float, int
        Sampling of the reference (s) and of the workspace (points per joint)
        for the Lemma 1 evidence.
    ablations : bool
        Run the gravity, ablation and coarse-period batches.
    quick : bool
        The short, coarse check run (no sensitivity and ablation batches).

    """

    period: float = 1e-4
    duration: float = 10.0
    short_duration: float = 2.0
    coarse_period: float = 1e-3
    horizons: Tuple[float, ...] = (2.0, 5.0, 10.0)
    mape_guard: float = 0.05
    mape_guards: Tuple[float, ...] = (0.0, 0.01, 0.05, 0.1)
    mbar_lemma1: Tuple[float, ...] = (0.25, 0.035)
    j_alt: float = 50.0
    torque_classes: Tuple[Tuple[float, str], ...] = (
        (2.0, 'Smooth'), (10.0, 'Small chattering'), (math.inf, 'Severe chattering'))
    theta_constant_tol: float = 0.01
    chatter_ratio: float = 3.0
    lemma1_step: float = 1e-3
    lemma1_grid_points: int = 73
    ablations: bool = True
    quick: bool = False

    @classmethod
    def quick_settings(cls) -> 'Settings':
        """Return the coarse, short settings of ``--quick`` (L = 1 ms, T = 2 s)."""
        return cls(period=1e-3, duration=2.0, short_duration=2.0, coarse_period=1e-3,
                   horizons=(1.0, 2.0), quick=True)

    @property
    def full(self) -> bool:
        """Return True when the sensitivity, ablation and coarse batches are run."""
        return self.ablations and not self.quick


@dataclass(frozen=True)
class Group:
    """One batch: a reading and a law at one period and duration, with its members."""

    key: GroupId
    period: float
    duration: float
    common: Mapping[str, Any]
    members: Tuple[MemberId, ...]
    keep_series: bool = False       # keep the time series of the PAPER members (figures)

    def keys(self) -> Tuple[RunKey, ...]:
        """Return the keys of the members."""
        return tuple(RunKey(self.key, m) for m in self.members)


# What each reading changes for the whole batch (option strings and plant modes).
_COMMON: Mapping[Reading, Mapping[str, Any]] = {
    Reading.GRAVITY_PRINTED: {'plant.gravity': Gravity.AS_PRINTED},
    Reading.COMPENSATION_DERIVED: {'options.compensation': Compensation.DERIVED},
    Reading.COMPENSATION_NONE: {'options.compensation': Compensation.NONE},
    Reading.NO_OBSERVER: {'options.observer': False},
    Reading.AUX_OFF: {'options.aux_system': AuxSystem.OFF},
    Reading.AUX_NO_NORM_TERM: {'options.aux_system': AuxSystem.NO_NORM_TERM},
    Reading.NO_ADAPTIVE: {'options.adaptive': False},
}

#: The ablations of the proposed law, in the order of the ablation table.
ABLATIONS = (Reading.NO_OBSERVER, Reading.AUX_OFF, Reading.AUX_NO_NORM_TERM,
             Reading.NO_ADAPTIVE, Reading.COMPENSATION_DERIVED, Reading.COMPENSATION_NONE)

#: The laws run with the gravity as printed.
GRAVITY_PRINTED_LAWS = (Law.TDE, Law.AUX, Law.PROPOSED)

CASES = tuple(Case)


def _members(law: Law, *, dist: bool) -> Tuple[MemberId, ...]:
    """Members of a main or coarse batch of ``law``."""
    out = [MemberId(c) for c in CASES]
    if dist:
        out += [MemberId(c, Variant.DIST_PRINTED) for c in CASES]
    if law.uses_mbar:
        out += [MemberId(c, Variant.MBAR_LEMMA1) for c in CASES]
    if law is Law.PROPOSED:
        out += [MemberId(Case.LARGER_GAIN, Variant.J_ALT),
                MemberId(Case.LARGER_GAIN, Variant.MBAR_LEMMA1_J_ALT)]
    return tuple(out)


def study_groups(s: Settings) -> List[Group]:
    """
    List the batches of the study (main runs first).

    Main runs (L = ``s.period``, T = ``s.duration``): one group per law; the
    disturbance as printed, the Lemma 1 Mbar and the alternative J ride along
    as members.  With ``s.full``, the gravity reading and the ablations of the
    proposed law get a group each over ``s.short_duration``; the coarse period
    runs every law again, and ``recommended.yaml``, over ``s.duration``.
    """
    L, T, Ts, Lc = s.period, s.duration, s.short_duration, s.coarse_period
    groups = [Group(GroupId(Reading.MAIN, law), L, T, {}, _members(law, dist=True), True)
              for law in Law]
    if not s.full:
        return groups
    plain = tuple(MemberId(c) for c in CASES)
    for law in GRAVITY_PRINTED_LAWS:
        groups.append(Group(GroupId(Reading.GRAVITY_PRINTED, law), L, Ts,
                            _COMMON[Reading.GRAVITY_PRINTED], plain))
    lemma1 = tuple(MemberId(c, Variant.MBAR_LEMMA1) for c in CASES)
    for reading in (Reading.COMPENSATION_DERIVED, Reading.COMPENSATION_NONE,
                    Reading.NO_OBSERVER, Reading.AUX_OFF, Reading.AUX_NO_NORM_TERM,
                    Reading.NO_ADAPTIVE):
        extra = lemma1 if reading is Reading.COMPENSATION_DERIVED else ()
        groups.append(Group(GroupId(reading, Law.PROPOSED), L, Ts, _COMMON[reading],
                            plain + extra))
    groups += [Group(GroupId(Reading.COARSE, law), Lc, T, {}, _members(law, dist=False))
               for law in Law]
    groups.append(Group(GroupId(Reading.RECOMMENDED, Law.PROPOSED), Lc, T, {},
                        tuple(MemberId(c, Variant.RECOMMENDED) for c in CASES)))
    return groups


@dataclass(frozen=True)
class ShippedConfigs:
    """The flat parameters of the shipped configurations the study builds on, read once."""

    flat: Mapping[str, Mapping[str, Any]]
    paths: Mapping[str, str]

    @classmethod
    def load(cls) -> 'ShippedConfigs':
        """Read the two paper cases and ``recommended.yaml``."""
        names = [c.config for c in CASES] + ['recommended']
        paths = {n: str(config_path(n)) for n in names}
        return cls({n: load_params_file(p) for n, p in paths.items()}, paths)

    def config(self, name: str) -> Config:
        """Return the validated configuration ``name`` as shipped."""
        return Config.from_params(self.flat[name], source=self.paths[name])


def _variant_overrides(member: MemberId, s: Settings, shipped: ShippedConfigs,
                       n_joints: int) -> Dict[str, Any]:
    v = member.variant
    out: Dict[str, Any] = {}
    if v is Variant.DIST_PRINTED:
        out['disturbance.type'] = DisturbanceType.PAPER_SIMULATION_AS_PRINTED
    if v in (Variant.MBAR_LEMMA1, Variant.MBAR_LEMMA1_J_ALT):
        out['gains.mbar'] = list(s.mbar_lemma1)
    if v in (Variant.J_ALT, Variant.MBAR_LEMMA1_J_ALT):
        out['gains.j'] = [s.j_alt] * n_joints
    if v is Variant.RECOMMENDED:
        out['gains.k2'] = shipped.flat[member.case.config]['gains.k2']
    return out


def member_config(group: Group, member: MemberId, s: Settings,
                  shipped: ShippedConfigs) -> Config:
    """
    Return the validated configuration of one member.

    The case's paper configuration (``recommended.yaml`` for
    :attr:`Variant.RECOMMENDED`, with its own options), then the group's law,
    period, duration and options, then the member's numbers.
    """
    name = 'recommended' if member.variant is Variant.RECOMMENDED else member.case.config
    params: Dict[str, Any] = dict(shipped.flat[name])
    params.update({'law': group.key.law.value, 'control_period': group.period,
                   'simulation.duration': group.duration})
    params.update(group.common)
    params.update(_variant_overrides(member, s, shipped, len(params['joints'])))
    return Config.from_params(params, source=shipped.paths[name])


@dataclass(frozen=True)
class RunRecord:
    """
    The reduced result of one run.

    ``metrics`` maps each horizon T (the study's horizons up to the run's
    duration, and the duration) to the metrics over ``[0, T)``.
    """

    key: RunKey
    period: float
    duration: float
    metrics: Mapping[float, Metrics]
    mape_by_guard: Mapping[float, np.ndarray]      # guard -> per-joint MAPE over the duration
    excluded_by_guard: Mapping[float, np.ndarray]
    theta_span: np.ndarray              # per joint, max - min of theta_hat (NaN if none)
    theta_lambda_span: np.ndarray       # per joint, largest departure from pure leakage
    theta_final: np.ndarray             # per joint, theta_hat at the end (NaN if none)
    series: Optional[Mapping[str, np.ndarray]] = None

    @property
    def final(self) -> Metrics:
        """Return the metrics over the whole run."""
        return self.metrics[self.duration]

    def at(self, horizon: float) -> Metrics:
        """
        Return the metrics over ``[0, horizon)``.

        Raises
        ------
        LookupError
            If the run has no metrics at that horizon.

        """
        try:
            return self.metrics[horizon]
        except KeyError:
            raise LookupError(f'run {self.key}: expected metrics at one of '
                              f'{sorted(self.metrics)} s, got T = {horizon!r}') from None


@dataclass(frozen=True)
class GroupTiming:
    """Wall-clock and CPU time of one batch (``simulate_batch`` and the reduction), s."""

    wall: float
    cpu: float


@dataclass(frozen=True)
class Evidence:
    """Everything the verdict explains the runs with."""

    demand: TorqueDemand
    demand_as_printed: TorqueDemand
    lemma1: Lemma1Evidence
    chatter: Mapping[Law, ChatterSplit]     # case 1, main runs of the TDE laws
    facts: ConfigFacts


@dataclass(frozen=True)
class RunInfo(machine.RunInfo):
    """How the study was run: the command, the time it took, the machine, the backend."""

    command: str = 'tdectl reproduce'
    # the core backend of the batches (``core.backend.resolve_backend('auto', batch=True)``)
    backend: str = field(default_factory=lambda: resolve_backend('auto', batch=True))


@dataclass(frozen=True)
class Study:
    """The records of every run, the evidence, and how they were made."""

    settings: Settings
    records: Mapping[RunKey, RunRecord]
    timings: Mapping[GroupId, GroupTiming]
    evidence: Evidence
    info: RunInfo = field(default_factory=RunInfo)

    def __getitem__(self, key: RunKey) -> RunRecord:
        """
        Return the record of ``key``.

        Raises
        ------
        MissingRunError
            If the study has no such run.

        """
        try:
            return self.records[key]
        except KeyError:
            raise MissingRunError(key, self.settings) from None

    def get(self, reading: Reading, law: Law, case: Case,
            variant: Variant = Variant.PAPER) -> RunRecord:
        """Return the record of one run (see :meth:`__getitem__`)."""
        return self[RunKey(GroupId(reading, law), MemberId(case, variant))]


def _reduce(group: Group, member: MemberId, cfg: Config, res: Any, b: int,
            s: Settings) -> RunRecord:
    t = res.t
    q, yd, u, tau = res.q[:, b], res.yd[:, b], res.u[:, b], res.tau_cmd[:, b]
    metrics: Dict[float, Metrics] = {}
    horizons = sorted({h for h in s.horizons if h <= group.duration + 1e-9} | {group.duration})
    for h in horizons:
        n = int(round(h / group.period))
        metrics[h] = compute_metrics(t[:n], q[:n], yd[:n], u[:n], tau[:n], limits=res.limits,
                                     mape_guard=s.mape_guard)
    mape_g, excl_g = {}, {}
    for g in s.mape_guards:
        if g == s.mape_guard:           # the metrics over the whole run have it already
            m = metrics[group.duration]
        else:
            with np.errstate(divide='ignore', invalid='ignore'):
                m = compute_metrics(t, q, yd, u, tau, limits=res.limits, mape_guard=g)
        mape_g[g], excl_g[g] = m.mape, m.mape_excluded
    theta = res.diagnostics['theta_hat'][:, b]
    nan = np.full(q.shape[-1], np.nan)
    if group.key.law is Law.PROPOSED:
        span, rest = theta_spans(theta, cfg)
        final = theta[-1].copy()
    else:
        span = rest = final = nan
    series = None
    if group.keep_series and member.variant is Variant.PAPER:
        series = {'t': t, 'q': q, 'yd': yd, 'u': u, 'tau_cmd': tau,
                  'D_hat': res.diagnostics['D_hat'][:, b], 'theta_hat': theta}
    return RunRecord(RunKey(group.key, member), group.period, group.duration, metrics, mape_g,
                     excl_g, span, rest, final, series)


def _run_group(g: Group, s: Settings, shipped: ShippedConfigs
               ) -> Tuple[List[Tuple[RunRecord, Config]], GroupTiming]:
    """Run one batch and reduce its members."""
    t0, c0 = time.perf_counter(), time.process_time()
    cfgs = [member_config(g, m, s, shipped) for m in g.members]
    res = simulate_batch(cfgs, duration=g.duration)
    out = [(_reduce(g, m, cfg, res, b, s), cfg) for b, (m, cfg) in enumerate(zip(g.members, cfgs))]
    return out, GroupTiming(time.perf_counter() - t0, time.process_time() - c0)


def run_study(s: Settings, *, log: Callable[[str], None] = lambda msg: None) -> Study:
    """
    Run every group of :func:`study_groups`, reduce each member, collect the evidence.

    Each group is one :func:`~tdectl_ros.core.simulate_batch` call; the shipped
    configurations are read once.  ``log`` receives a line per group.
    """
    groups = study_groups(s)
    shipped = ShippedConfigs.load()
    records: Dict[RunKey, RunRecord] = {}
    configs: Dict[RunKey, Config] = {}
    timings: Dict[GroupId, GroupTiming] = {}
    t_all = time.perf_counter()
    for i, g in enumerate(groups):
        log(f'running {g.key} ({len(g.members)} loops)')
        out, timing = _run_group(g, s, shipped)
        for rec, cfg in out:
            records[rec.key] = rec
            configs[rec.key] = cfg
        timings[g.key] = timing
        log(f'[{i + 1}/{len(groups)}] {g.key}: {len(out)} loops x '
            f'{int(round(g.duration / g.period))} steps (L = {g.period * 1e3:g} ms, '
            f'T = {g.duration:g} s) in {timing.wall:.1f} s (CPU {timing.cpu:.1f} s; total '
            f'{time.perf_counter() - t_all:.0f} s)')
    return Study(s, records, timings, _evidence(s, shipped, records, configs))


def _evidence(s: Settings, shipped: ShippedConfigs, records: Mapping[RunKey, RunRecord],
              configs: Mapping[RunKey, Config]) -> Evidence:
    """Compute the evidence, once per study."""
    cases = {c: shipped.config(c.config) for c in CASES}
    cfg1 = cases[Case.LARGER_GAIN]
    chatter: Dict[Law, ChatterSplit] = {}
    for law in (law for law in Law if law.uses_mbar):
        key = RunKey(GroupId(Reading.MAIN, law), MemberId(Case.LARGER_GAIN))
        ser = records[key].series
        assert ser is not None      # main groups keep the series of their PAPER members
        chatter[law] = chatter_split(ser['t'], ser['u'], rho_along(configs[key], ser['yd']))
    return Evidence(
        demand=torque_demand(cfg1, s.period),
        demand_as_printed=torque_demand(
            cfg1.with_params({'plant.gravity': Gravity.AS_PRINTED}), s.period),
        lemma1=lemma1_evidence(cfg1, s.mbar_lemma1, step=s.lemma1_step,
                               grid_points=s.lemma1_grid_points),
        chatter=chatter,
        facts=config_facts(cases, shipped.config('recommended'), period=s.period,
                           coarse_period=s.coarse_period))
