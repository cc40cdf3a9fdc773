"""
Validated configuration, read from the ROS parameter YAML files in ``config/``.

One parameter table serves the ROS nodes and the offline tools.  The table
is the set of dataclass fields below; each field's metadata carries the
description, unit, range, choices and whether it is read-only at run time.
The flat ROS parameter name of a field is ``<section>.<field>`` (top-level
fields have no section), e.g. ``gains.k1`` or ``limits.effort_max``.

A file holds ``ros__parameters`` under any node key (``/**``,
``tde_controller``, ``sim_robot``, ...); all sections are merged in file order,
nested dictionaries are flattened with dots, as ROS 2 does.  Keys under the
node-level namespaces of :data:`NODE_NAMESPACES` belong to the ROS layer and
are passed through untouched; any other unknown key is an error.
"""

from dataclasses import dataclass, field, fields, MISSING, replace
import difflib
import math
from pathlib import Path
from typing import Any, Dict, List, Mapping, Optional, Tuple, Union

from .errors import ConfigError
from .saturation import TorqueLimits

__all__ = ['Config', 'ParamSpec', 'param_table', 'load_config', 'load_params_file',
           'LAWS', 'NODE_NAMESPACES']

LAWS = ('proposed', 'tde_backstepping', 'aux_backstepping', 'model_backstepping', 'tdc', 'pd',
        'anticipating')

#: Parameter namespaces owned by the ROS nodes (validated there, not here).
NODE_NAMESPACES = ('io', 'safety', 'sim', 'recorder', 'player', 'diagnostics', 'input',
                   'output')
_NODE_KEYS = ('use_sim_time', 'qos_overrides', 'start_type_description_service')


def _p(default, description, unit='', *, lo=None, hi=None, choices=(), read_only=False,
       per_joint=False, min_open=False):
    meta = {'description': description, 'unit': unit, 'min': lo, 'max': hi,
            'choices': tuple(choices), 'read_only': read_only, 'per_joint': per_joint,
            'min_open': min_open}
    if isinstance(default, list):
        return field(default_factory=lambda: tuple(default), metadata=meta)
    return field(default=default, metadata=meta)


@dataclass(frozen=True)
class Gains:
    """Controller gains (diagonal matrices as per-joint lists)."""

    mbar: Tuple[float, ...] = _p([0.25, 0.035], 'TDE inertia Mbar (diagonal)', 'kg m^2',
                                 lo=0.0, min_open=True, per_joint=True)
    k1: Tuple[float, ...] = _p([2.0, 2.0], 'backstepping gain K1', '1/s', lo=0.0,
                               min_open=True, per_joint=True)
    k2: Tuple[float, ...] = _p([20.0, 20.0], 'backstepping gain K2', '1/s', lo=0.0,
                               min_open=True, per_joint=True)
    p1: Tuple[float, ...] = _p([2.0, 2.0], 'auxiliary-system gain p1 (> 0.5, Eq. 41)', '1/s',
                               lo=0.5, min_open=True, per_joint=True)
    p2: Tuple[float, ...] = _p([260.0, 260.0], 'auxiliary-system gain p2', 'N m s/rad',
                               lo=0.0, min_open=True, per_joint=True)
    j: Tuple[float, ...] = _p([100.0, 100.0], 'TDE-error observer gain J (> 0.5, Eq. 13)',
                              '1/s', lo=0.5, min_open=True, per_joint=True)
    beta: float = _p(0.01, 'adaptive-law leakage beta (Eq. 37)', '', lo=0.0)
    mu: float = _p(0.8, 'adaptive-law gain mu, 0 < mu < 1 (Eq. 29)', '', lo=0.0, hi=1.0,
                   min_open=True)
    sigma: float = _p(20.0, 'tansig slope sigma (Eq. 43)', 's/rad', lo=0.0, min_open=True)
    theta0: Tuple[float, ...] = _p([0.01, 0.01], 'initial adaptive bound theta_hat(0)', '',
                                   per_joint=True)
    kp: Tuple[float, ...] = _p([100.0, 100.0], 'PD/TDC proportional gain (tdc: 1/s^2, '
                               'pd: N m/rad)', '', lo=0.0, per_joint=True)
    kd: Tuple[float, ...] = _p([20.0, 20.0], 'PD/TDC derivative gain (tdc: 1/s, pd: N m s/rad)',
                               '', lo=0.0, per_joint=True)
    gamma: float = _p(1.0, 'model_backstepping: adaptation rate of the robust gain', '1/s',
                      lo=0.0)
    rho0: float = _p(0.0, 'model_backstepping: initial robust gain', 'rad/s^2', lo=0.0)


@dataclass(frozen=True)
class Options:
    """Variants of the laws (the paper's errata and the ablations)."""

    compensation: str = _p('derived', 'saturation compensation: Eq. (44) as printed '
                           '(paper), sign-corrected (derived) or none',
                           choices=('derived', 'paper', 'none'))
    observer: bool = _p(True, 'proposed: use the TDE-error observer (13)')
    aux_system: str = _p('full', 'proposed: auxiliary system (18) full, without the '
                         '|Mbar^-1|^2 |dtau|^2 term, or off',
                         choices=('full', 'no_norm_term', 'off'))
    adaptive: bool = _p(True, 'proposed: adaptive saturation-deviation bound (37)')
    velocity_source: str = _p('difference', 'velocity from Eq. (8) or the measured one',
                              choices=('difference', 'measured'))
    accel_filter_hz: float = _p(0.0, 'low-pass cutoff on the acceleration estimate and on '
                                'u_prev (0 = off)', 'Hz', lo=0.0)
    integration: str = _p('exact', 'one-step solution of the stiff states (z, lambda)',
                          choices=('exact', 'euler'))
    u_prev: str = _p('applied', 'TDE delayed torque u(t-L): the applied (saturated) '
                     'command, the commanded one (winds up; for demonstration), or the '
                     "effort the robot reports (JointState effort; else 'applied')",
                     choices=('applied', 'commanded', 'measured'))
    gravity_compensation: bool = _p(False, 'pd: add the model gravity torque')


@dataclass(frozen=True)
class AnticipationConfig:
    """Settings of law ``anticipating`` (planner of a feasible reference; see its module)."""

    grid: float = _p(0.01, 'plan grid: length of a plan cell and of a logged-data cell', 's',
                     lo=0.0, min_open=True)
    horizon: float = _p(0.8, 'length of each plan', 's', lo=0.0, min_open=True)
    replan_period: float = _p(0.05, 'time between plan requests (> install_delay)', 's',
                              lo=0.0, min_open=True)
    install_delay: float = _p(0.02, 'a plan requested at step k is installed at '
                              'k + install_delay / L (a worker has this long)', 's', lo=0.0,
                              min_open=True)
    first_plan: float = _p(0.5, 'time after a reset of the first plan request', 's', lo=0.0)
    min_data: float = _p(0.8, 'logged data needed before a demand model is fitted', 's',
                         lo=0.0)
    memory_periods: float = _p(2.0, 'fit window, in reference periods', '', lo=0.0,
                               min_open=True)
    max_memory: float = _p(20.0, 'longest fit window', 's', lo=0.0, min_open=True)
    max_harmonics: int = _p(8, 'largest number of Fourier harmonics tried per joint', '',
                            lo=0)
    lead: float = _p(0.3, 'forward-validation window, and how far from logged phases the '
                     'model is trusted', 's', lo=0.0, min_open=True)
    max_model_error: float = _p(0.03, 'largest validation RMS error of a usable model, as a '
                                'fraction of the torque range of the joint', '', lo=0.0)
    deadband: float = _p(3.0, 'the plan ignores predicted limit violations smaller than '
                         'this many validation RMS errors', '', lo=0.0)
    margin: float = _p(0.005, 'torque left free for feedback while following a plan, as a '
                       'fraction of the torque range', '', lo=0.0, hi=0.49)
    max_deviation: float = _p(0.25, 'a plan deviating more than this from the reference is '
                              'not used (fallback)', 'rad', lo=0.0, min_open=True)
    accel_weight: float = _p(1e-8, 'plan cost weight of the squared deviation acceleration',
                             's^4', lo=0.0)
    jerk_weight: float = _p(1e-9, 'plan cost weight of the squared deviation jerk', 's^6',
                            lo=0.0)
    terminal_weight: float = _p(0.0, 'plan cost weight of the final deviation', 's', lo=0.0)
    terminal_time: float = _p(0.3, 'time scale of the final deviation velocity in that cost',
                              's', lo=0.0)
    inertia_weight: float = _p(1e-3, 'pull of the inertia estimate towards its previous '
                               'value, per logged cell', '(N m)^2/(kg m^2)^2', lo=0.0)
    extrapolate: bool = _p(True, 'plan before a whole period has been logged (false: '
                           'ablation)')
    learn_inertia: bool = _p(True, 'identify the effective inertia (false: use Mbar; '
                             'ablation)')


@dataclass(frozen=True)
class ReferenceConfig:
    """Desired trajectory (sinusoid by default: the paper's)."""

    type: str = _p(  # noqa: A003 (the ROS parameter name)
        'sinusoid', 'reference kind', choices=('sinusoid', 'constant', 'step'))
    offset: Tuple[float, ...] = _p([0.0, 0.0], 'constant part (and step start)', 'rad',
                                   per_joint=True)
    sin_amplitude: Tuple[float, ...] = _p([0.4, 0.6], 'amplitude of sin(w t)', 'rad',
                                          per_joint=True)
    cos_amplitude: Tuple[float, ...] = _p([0.4, 0.6], 'amplitude of cos(w t)', 'rad',
                                          per_joint=True)
    omega: Tuple[float, ...] = _p([math.pi, math.pi], 'angular frequency w', 'rad/s',
                                  per_joint=True)
    step_time: float = _p(0.0, 'time of the step', 's')
    step_height: Tuple[float, ...] = _p([0.0, 0.0], 'height of the step', 'rad',
                                        per_joint=True)


@dataclass(frozen=True)
class DisturbanceConfig:
    """External disturbance applied by the simulated plant."""

    type: str = _p(  # noqa: A003 (the ROS parameter name)
        'paper_simulation', 'disturbance of Sec. 5 (4 sin(3 pi t) reading), as printed '
        '(constant 0 term), of Sec. 6, or none',
        choices=('paper_simulation', 'paper_simulation_as_printed', 'paper_experiment', 'none'))
    scale: float = _p(1.0, 'multiplier of the disturbance torque')


@dataclass(frozen=True)
class PlantConfig:
    """Simulated plant (and the nominal model of the model-based laws)."""

    model: str = _p('two_link', 'robot model', choices=('two_link', 'omni'))
    gravity: str = _p('corrected', 'gravity of Eq. (45): corrected or as printed',
                      choices=('corrected', 'as_printed'))
    friction: str = _p('position', 'friction 0.02 sin(q) as printed, 0.02 sin(qd), or none',
                       choices=('position', 'velocity', 'none'))
    masses: Tuple[float, ...] = _p([2.0, 0.85], 'two_link: point masses m1, m2', 'kg',
                                   lo=0.0, min_open=True)
    lengths: Tuple[float, ...] = _p([0.38, 0.31], 'two_link: link lengths r1, r2', 'm',
                                    lo=0.0, min_open=True)
    g: float = _p(9.8, 'gravity acceleration', 'm/s^2', lo=0.0)
    friction_coeff: float = _p(0.02, 'friction amplitude', 'N m', lo=0.0)
    omni_parameter_set: str = _p('omni_scaled', 'omni: inertial parameter set (core/omni.py)',
                                 choices=('omni_scaled', 'premium_1_5'))
    omni_inertia_scale: float = _p(1.0, 'omni: multiplier of every inertial parameter',
                                   lo=0.0, min_open=True)
    omni_locked_angles: Tuple[float, ...] = _p([0.0, 0.5, 0.0], 'omni: angle at which each '
                                               'base joint (waist, shoulder, elbow) not in '
                                               '`joints` is held', 'rad')


@dataclass(frozen=True)
class SimulationConfig:
    """Offline simulation settings."""

    duration: float = _p(10.0, 'simulated time', 's', lo=0.0, min_open=True)
    q0: Tuple[float, ...] = _p([0.55, 0.55], 'initial position', 'rad', per_joint=True)
    qd0: Tuple[float, ...] = _p([0.0, 0.0], 'initial velocity', 'rad/s', per_joint=True)
    substeps: int = _p(0, 'RK4 substeps per control period (0: enough for h <= 1 ms)',
                       lo=0)


@dataclass(frozen=True)
class Config:
    """The whole validated configuration of one closed loop."""

    joints: Tuple[str, ...] = _p(['joint1', 'joint2'], 'controlled joints, in controller '
                                 'order (mapped by name)', read_only=True)
    control_period: float = _p(0.001, 'control period L (also the TDE delay)', 's',
                               lo=1e-5, hi=0.1, read_only=True)
    law: str = _p('proposed', 'control law', choices=LAWS, read_only=True)
    limits: 'LimitsConfig' = field(default_factory=lambda: LimitsConfig())
    gains: Gains = field(default_factory=Gains)
    options: Options = field(default_factory=Options)
    anticipation: AnticipationConfig = field(default_factory=AnticipationConfig)
    reference: ReferenceConfig = field(default_factory=ReferenceConfig)
    disturbance: DisturbanceConfig = field(default_factory=DisturbanceConfig)
    plant: PlantConfig = field(default_factory=PlantConfig)
    simulation: SimulationConfig = field(default_factory=SimulationConfig)

    def __post_init__(self):
        _validate(self)

    @property
    def n_joints(self) -> int:
        """Return the number of controlled joints."""
        return len(self.joints)

    @property
    def torque_limits(self) -> TorqueLimits:
        """Return the limits as a :class:`TorqueLimits`."""
        return TorqueLimits(self.limits.effort_min, self.limits.effort_max)

    def to_params(self) -> Dict[str, Any]:
        """Flat ``{ros_parameter_name: value}`` (lists for per-joint values)."""
        out: Dict[str, Any] = {}
        for spec in param_table():
            value = spec.get(self)
            out[spec.name] = list(value) if isinstance(value, tuple) else value
        return out

    @classmethod
    def from_params(cls, params: Mapping[str, Any], *, source: str = '') -> 'Config':
        """Build from flat ROS parameters; missing ones take their defaults."""
        return _build(params, source)

    def with_params(self, updates: Mapping[str, Any]) -> 'Config':
        """Return a new validated config with some flat parameters replaced."""
        merged = self.to_params()
        merged.update(updates)
        return _build(merged, 'update')


@dataclass(frozen=True)
class LimitsConfig:
    """Per-joint actuator limits (read-only at run time)."""

    effort_min: Tuple[float, ...] = _p([-16.0, -16.0], 'lower torque limit per joint', 'N m',
                                       read_only=True, per_joint=True)
    effort_max: Tuple[float, ...] = _p([15.0, 15.0], 'upper torque limit per joint', 'N m',
                                       read_only=True, per_joint=True)


_SECTIONS = {'limits': LimitsConfig, 'gains': Gains, 'options': Options,
             'anticipation': AnticipationConfig, 'reference': ReferenceConfig,
             'disturbance': DisturbanceConfig,
             'plant': PlantConfig, 'simulation': SimulationConfig}


@dataclass(frozen=True)
class ParamSpec:
    """One row of the parameter table (what a node declares)."""

    name: str
    default: Any
    description: str
    unit: str
    min: Optional[float]  # noqa: A003 (ROS descriptor vocabulary)
    max: Optional[float]  # noqa: A003
    min_open: bool
    choices: Tuple[str, ...]
    read_only: bool
    per_joint: bool

    @property
    def section(self) -> str:
        """Return the part before the first dot ('' for top-level parameters)."""
        return self.name.split('.')[0] if '.' in self.name else ''

    def get(self, config: Config) -> Any:
        """Read this parameter from a config."""
        obj: Any = config
        for part in self.name.split('.'):
            obj = getattr(obj, part)
        return obj

    @property
    def full_description(self) -> str:
        """Return the description with unit and choices, as shown in ROS tools."""
        text = self.description
        if self.unit:
            text += f' [{self.unit}]'
        if self.choices:
            text += f"; one of: {', '.join(self.choices)}"
        return text


def _specs_of(cls, prefix: str) -> List[ParamSpec]:
    out = []
    for f in fields(cls):
        if f.name in _SECTIONS and not prefix:
            out.extend(_specs_of(_SECTIONS[f.name], f.name + '.'))
            continue
        m = f.metadata
        default = f.default_factory() if f.default_factory is not MISSING else f.default
        out.append(ParamSpec(prefix + f.name, default, m['description'],
                             m['unit'], m['min'], m['max'], m['min_open'], m['choices'],
                             m['read_only'], m['per_joint']))
    return out


_TABLE: Optional[Tuple[ParamSpec, ...]] = None


def param_table() -> Tuple[ParamSpec, ...]:
    """All parameters, in declaration order."""
    global _TABLE  # computed once; immutable afterwards
    if _TABLE is None:
        _TABLE = tuple(_specs_of(Config, ''))
    return _TABLE


def _coerce(spec: ParamSpec, value: Any, where: str) -> Any:
    """Check the type of one value against its default; return it normalised."""
    d = spec.default
    name = f'{where}{spec.name}'
    if isinstance(d, bool):
        if not isinstance(value, bool):
            raise ConfigError(f'{name}: expected true or false, got {value!r}')
        return value
    if isinstance(d, int):
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f'{name}: expected an integer, got {value!r}')
        return value
    if isinstance(d, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f'{name}: expected a number ({spec.unit or "no unit"}), '
                              f'got {value!r}')
        value = float(value)
        if not math.isfinite(value):
            raise ConfigError(f'{name}: expected a finite number, got {value!r}')
        return value
    if isinstance(d, str):
        if not isinstance(value, str):
            raise ConfigError(f'{name}: expected a string, got {value!r}')
        if spec.choices and value not in spec.choices:
            raise ConfigError(f'{name}: expected one of {list(spec.choices)}, got {value!r}')
        return value
    if isinstance(d, tuple):
        if isinstance(value, (str, bytes)) or not hasattr(value, '__iter__'):
            raise ConfigError(f'{name}: expected a list, got {value!r}')
        items = list(value)
        if d and isinstance(d[0], str):
            if not all(isinstance(v, str) and v for v in items):
                raise ConfigError(f'{name}: expected a list of non-empty strings, got {items!r}')
            return tuple(items)
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in items):
            raise ConfigError(f'{name}: expected a list of numbers, got {items!r}')
        arr = [float(v) for v in items]
        if not all(math.isfinite(v) for v in arr):
            raise ConfigError(f'{name}: expected finite numbers, got {arr!r}')
        return tuple(arr)
    raise ConfigError(f'{name}: unsupported default type')  # pragma: no cover


def _check_range(spec: ParamSpec, value: Any) -> None:
    values = value if isinstance(value, tuple) else (value,)
    if not values or isinstance(values[0], str):
        return
    lo, hi = spec.min, spec.max
    strict_hi = spec.name == 'gains.mu'        # 0 < mu < 1 (Eq. 29)
    parts = []
    if lo is not None:
        parts.append(f"{'>' if spec.min_open else '>='} {lo}")
    if hi is not None:
        parts.append(f"{'<' if strict_hi else '<='} {hi}")
    for v in values:
        low_bad = lo is not None and (v < lo or (spec.min_open and v == lo))
        high_bad = hi is not None and (v > hi or (strict_hi and v == hi))
        if low_bad or high_bad:
            shown = list(values) if isinstance(value, tuple) else value
            raise ConfigError(f"{spec.name}: expected values {' and '.join(parts)}, "
                              f'got {shown}')


def _is_node_key(key: str) -> bool:
    return key.split('.')[0] in NODE_NAMESPACES or key in _NODE_KEYS


def _build(params: Mapping[str, Any], source: str) -> Config:
    where = f'{source}: ' if source else ''
    table = {s.name: s for s in param_table()}
    unknown = [k for k in params if k not in table and not _is_node_key(k)]
    if unknown:
        key = unknown[0]
        close = difflib.get_close_matches(key, list(table), n=1)
        hint = f' (did you mean {close[0]!r}?)' if close else ''
        raise ConfigError(f'{where}{key}: unknown parameter{hint}; known parameters are listed '
                          'by `tdectl params`')
    values: Dict[str, Any] = {}
    for name, spec in table.items():
        if name in params:
            value = _coerce(spec, params[name], where)
            try:
                _check_range(spec, value)
            except ConfigError as err:
                raise ConfigError(f'{where}{err}') from None
            values[name] = value
    top: Dict[str, Any] = {}
    sections: Dict[str, Dict[str, Any]] = {k: {} for k in _SECTIONS}
    for name, value in values.items():
        if '.' in name:
            sec, key = name.split('.', 1)
            sections[sec][key] = value
        else:
            top[name] = value
    try:
        return Config(**top, **{k: _SECTIONS[k](**v) for k, v in sections.items()})
    except ConfigError as err:
        raise ConfigError(f'{where}{err}') from None


def _validate(cfg: Config) -> None:
    """Cross-field rules; each failure names the field and what was expected."""
    n = len(cfg.joints)
    if n == 0:
        raise ConfigError('joints: expected at least one joint name')
    if len(set(cfg.joints)) != n:
        raise ConfigError(f'joints: expected unique names, got {list(cfg.joints)}')
    for spec in param_table():
        if spec.per_joint:
            value = spec.get(cfg)
            if len(value) != n:
                raise ConfigError(f'{spec.name}: expected {n} values (one per joint in '
                                  f'{list(cfg.joints)}), got {len(value)}')
    try:
        TorqueLimits(cfg.limits.effort_min, cfg.limits.effort_max)
    except ConfigError as err:
        raise ConfigError(str(err).replace('limits:', 'limits.effort_min/effort_max:')) from None
    if len(cfg.plant.omni_locked_angles) != 3:
        raise ConfigError('plant.omni_locked_angles: expected 3 values (waist, shoulder, '
                          f'elbow), got {len(cfg.plant.omni_locked_angles)}')
    if cfg.plant.model == 'two_link':
        if n != 2:
            raise ConfigError(f'plant.model: two_link expects 2 joints, got {n}')
        for name in ('masses', 'lengths'):
            if len(getattr(cfg.plant, name)) != 2:
                raise ConfigError(f'plant.{name}: expected 2 values for two_link, '
                                  f'got {len(getattr(cfg.plant, name))}')
    if cfg.law == 'tdc' and not any(cfg.gains.kp):
        raise ConfigError('gains.kp: expected a value > 0 for at least one joint for law tdc')
    if cfg.options.integration == 'euler' and cfg.law in ('tdc', 'pd', 'model_backstepping'):
        raise ConfigError(f'options.integration: euler applies to the TDE backstepping laws '
                          f'only, not to {cfg.law}')


def _flatten(prefix: str, value: Any, out: Dict[str, Any]) -> None:
    if isinstance(value, Mapping):
        for k, v in value.items():
            _flatten(f'{prefix}.{k}' if prefix else str(k), v, out)
    else:
        out[prefix] = value


def load_params_file(path: Union[str, Path]) -> Dict[str, Any]:
    """
    Read a ROS 2 parameter file and return its flat parameters.

    All ``ros__parameters`` sections (any node key, any namespace depth) are
    merged in file order.

    Raises
    ------
    ConfigError
        If the file is missing, is not YAML, or holds no ``ros__parameters``.

    """
    import yaml  # PyYAML: the YAML parser every ROS 2 install ships (python3-yaml)

    path = Path(path)
    try:
        text = path.read_text()
    except OSError as err:
        raise ConfigError(f'{path}: cannot read the parameter file ({err.strerror})') from err
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise ConfigError(f'{path}: not valid YAML: {err}') from err
    sections: List[Mapping[str, Any]] = []

    def find(node: Any) -> None:
        if isinstance(node, Mapping):
            for k, v in node.items():
                if k == 'ros__parameters':
                    if not isinstance(v, Mapping):
                        raise ConfigError(f'{path}: ros__parameters must be a mapping')
                    sections.append(v)
                else:
                    find(v)

    find(doc)
    if not sections:
        raise ConfigError(f'{path}: expected a ROS 2 parameter file (<node>: ros__parameters: '
                          '...), found no ros__parameters')
    flat: Dict[str, Any] = {}
    for sec in sections:
        _flatten('', sec, flat)
    return flat


def load_config(path: Union[str, Path], overrides: Optional[Mapping[str, Any]] = None
                ) -> Config:
    """Load and validate a configuration file, with optional flat overrides."""
    flat = load_params_file(path)
    if overrides:
        flat.update(overrides)
    return Config.from_params(flat, source=str(path))


def replace_section(cfg: Config, section: str, **changes: Any) -> Config:
    """``dataclasses.replace`` on one section, validated (used by sweeps)."""
    return replace(cfg, **{section: replace(getattr(cfg, section), **changes)})
