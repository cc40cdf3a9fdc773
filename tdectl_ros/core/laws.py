"""
The registry of control laws: one entry per value of the ``law`` parameter.

Every place that needs to know the laws (the parameter table's choices, the
builder, the nodes, ``tdectl reproduce``, the tests) reads :data:`LAWS`.  An
entry names the controller class, the function that builds the law's frozen
parameter dataclass from a :class:`~tdectl_ros.core.config.Config`, whether
the law needs the robot model, and the labels used in reports.

Adding a law: write its ``Controller`` subclass and parameter dataclass, then
add a :class:`LawSpec` to :data:`_ENTRIES` below.
"""

from dataclasses import dataclass, fields, replace
from types import MappingProxyType
from typing import Any, Callable, Mapping, Tuple, Type, TYPE_CHECKING

from .controllers.anticipating import AnticipatingParams, AnticipatingTDE
from .controllers.base import Controller
from .controllers.baselines import (ClassicTDC, ModelBackstepping, ModelBacksteppingParams,
                                    PDController, PDParams, TDCParams)
from .controllers.proposed import BacksteppingParams, BacksteppingTDE
from .errors import ConfigError
from .modes import AuxSystem, Compensation
from .planning.planner import PlannerSettings

if TYPE_CHECKING:  # pragma: no cover
    from .config import Config

__all__ = ['LawSpec', 'LAWS', 'LAW_NAMES', 'get_law', 'law_params']


@dataclass(frozen=True)
class LawSpec:
    """
    One control law.

    Attributes
    ----------
    name : str
        The value of the ``law`` parameter.
    description : str
        One line for tables and ``--help``.
    controller : type
        The :class:`Controller` subclass.
    params : callable
        ``params(cfg) -> frozen parameter dataclass`` of the law.
    needs_model : callable
        ``needs_model(cfg) -> bool``: the law uses the robot model (then the
        builder passes ``model=`` to the controller).
    label : str
        Short label used in reports (e.g. the reference number in the paper).
    backstepping : bool
        A member of the TDE backstepping family (takes ``options.integration``).
    member_references : bool
        In a batch the controller takes each member's reference
        (``member_references=``): the law looks ahead along it.

    """

    name: str
    description: str
    controller: Type[Controller]
    params: Callable[['Config'], Any]
    needs_model: Callable[['Config'], bool]
    label: str
    backstepping: bool = False
    member_references: bool = False


def _backstepping(cfg: 'Config') -> BacksteppingParams:
    g, o = cfg.gains, cfg.options
    return BacksteppingParams(
        mbar=g.mbar, k1=g.k1, k2=g.k2, p1=g.p1, p2=g.p2, j=g.j, beta=g.beta, mu=g.mu,
        sigma=g.sigma, theta0=g.theta0, compensation=o.compensation, observer=o.observer,
        aux_system=o.aux_system, adaptive=o.adaptive, velocity_source=o.velocity_source,
        accel_filter_hz=o.accel_filter_hz, integration=o.integration, u_prev_source=o.u_prev)


def _tde_backstepping(cfg: 'Config') -> BacksteppingParams:
    """Ref. [23] reconstruction: no observer, no auxiliary system, no adaptive term."""
    return replace(_backstepping(cfg), observer=False, aux_system=AuxSystem.OFF,
                   adaptive=False, compensation=Compensation.NONE)


def _aux_backstepping(cfg: 'Config') -> BacksteppingParams:
    """Ref. [37] stand-in B1: the auxiliary system without its norm term, nothing else."""
    return replace(_backstepping(cfg), observer=False, aux_system=AuxSystem.NO_NORM_TERM,
                   adaptive=False, compensation=Compensation.NONE)


def _tdc(cfg: 'Config') -> TDCParams:
    g, o = cfg.gains, cfg.options
    return TDCParams(mbar=g.mbar, kp=g.kp, kd=g.kd, velocity_source=o.velocity_source,
                     accel_filter_hz=o.accel_filter_hz, u_prev_source=o.u_prev)


def _pd(cfg: 'Config') -> PDParams:
    g, o = cfg.gains, cfg.options
    return PDParams(kp=g.kp, kd=g.kd, gravity_compensation=o.gravity_compensation,
                    velocity_source=o.velocity_source)


def _model_backstepping(cfg: 'Config') -> ModelBacksteppingParams:
    g, o = cfg.gains, cfg.options
    return ModelBacksteppingParams(k1=g.k1, k2=g.k2, p1=g.p1, p2=g.p2, sigma=g.sigma,
                                   gamma=g.gamma, beta=g.beta, rho0=g.rho0,
                                   velocity_source=o.velocity_source)


def _planner(cfg: 'Config') -> PlannerSettings:
    a = cfg.anticipation
    return PlannerSettings(**{f.name: getattr(a, f.name) for f in fields(a)})


def _anticipating(cfg: 'Config') -> AnticipatingParams:
    """Build the proposed law as tracker, plus the planner of a feasible reference."""
    return AnticipatingParams(_backstepping(cfg), _planner(cfg))


def _never(cfg: 'Config') -> bool:
    return False


def _always(cfg: 'Config') -> bool:
    return True


def _pd_needs_model(cfg: 'Config') -> bool:
    return bool(cfg.options.gravity_compensation)


_ENTRIES: Tuple[LawSpec, ...] = (
    LawSpec('proposed', 'TDE + observer + auxiliary system + adaptive bound + backstepping '
            '(Liu, Wang, Yang)', BacksteppingTDE, _backstepping, _never, 'proposed',
            backstepping=True),
    LawSpec('tde_backstepping', 'TDE + backstepping (ref. [23] reconstruction)',
            BacksteppingTDE, _tde_backstepping, _never, '[23]', backstepping=True),
    LawSpec('aux_backstepping', 'TDE + backstepping + auxiliary system without its norm '
            'term (ref. [37] stand-in B1)', BacksteppingTDE, _aux_backstepping, _never,
            '[37]-B1', backstepping=True),
    LawSpec('model_backstepping', 'model-based backstepping with the auxiliary system '
            '(ref. [37] stand-in B2)', ModelBackstepping, _model_backstepping, _always,
            '[37]-B2'),
    LawSpec('tdc', 'classic time-delay control (Hsia and Gao; Youcef-Toumi and Ito)',
            ClassicTDC, _tdc, _never, 'TDC'),
    LawSpec('pd', 'joint PD (+ model gravity compensation)', PDController, _pd,
            _pd_needs_model, 'PD'),
    LawSpec('anticipating', 'the proposed law tracking a feasible reference planned ahead of '
            'the torque limits from its own data (model-free)', AnticipatingTDE, _anticipating,
            _never, 'anticipating', backstepping=True, member_references=True),
)

#: Every law by name, in the order of the parameter table's choices.
LAWS: Mapping[str, LawSpec] = MappingProxyType({e.name: e for e in _ENTRIES})

#: The law names (the ``law`` parameter's choices).
LAW_NAMES: Tuple[str, ...] = tuple(LAWS)


def get_law(name: str) -> LawSpec:
    """
    Return the registry entry of ``name``.

    Raises
    ------
    ConfigError
        If no law has that name (the message lists them).

    """
    try:
        return LAWS[name]
    except KeyError:
        raise ConfigError(f'law: expected one of {list(LAW_NAMES)}, got {name!r}') from None


def law_params(cfg: 'Config') -> Any:
    """Build the parameter dataclass of ``cfg.law`` (per-joint values as ``(n,)`` arrays)."""
    return get_law(cfg.law).params(cfg)
