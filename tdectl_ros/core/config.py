"""
The parameter table of every tdectl node and tool, and the validated configuration.

One table serves the ``controller``, ``sim_robot``, ``recorder``, ``player``
and ``command_guard`` nodes and the offline tools (``tdectl simulate`` and the
others).  The table is the set of fields of the frozen dataclasses below; each
field's metadata carries the description, the unit, the bounds (open or
closed), the choices (a :mod:`~tdectl_ros.core.modes` Enum), whether it is
read-only at run time, whether it holds one value per joint, and which nodes
declare it.  The flat parameter name of a field is ``<section>.<field>``
(top-level fields have no section), e.g. ``gains.k1`` or ``safety.joint_state_timeout``.

* Defaults come from the table; ``config/recommended.yaml`` equals them (a test
  checks it), so a node started without a parameter file runs the recommended
  setting.
* Types, choices and bounds are enforced here, from the table, for files,
  ROS parameters and runtime updates alike; the ROS layer only turns the
  table into parameter descriptors.
* Cross-field rules are the named functions in :data:`RULES`; each returns
  ``None`` or the reason the configuration is refused.
* A :class:`Config` is a typed, frozen snapshot: nodes read it once at start
  (``configure``) and swap in a new validated one for a runtime update.

A parameter file holds ``ros__parameters`` under any node key (``/**``,
``tde_controller``, ...); all sections are merged in file order and nested
dictionaries are flattened with dots, as ROS 2 does.  An unknown key is an
error with a suggestion, except the keys ROS itself owns (``use_sim_time``,
``qos_overrides.*``).
"""

from dataclasses import dataclass, field, fields, MISSING
import difflib
from enum import Enum
import math
from pathlib import Path
from typing import (Any, Callable, Dict, FrozenSet, List, Mapping, Optional, Tuple, Type,
                    Union)

from .errors import ConfigError
from .laws import get_law, LAW_NAMES
from .modes import (AuxSystem, choices, Compensation, DisturbanceType, FakeDriver,
                    ForceMessage, Friction, Gravity, GuardMessage, Integration, Mode,
                    OmniParameterSet,
                    OutputKind, parse_mode, PlantModel, ReferenceType, StampSource, Trigger,
                    UPrevSource, VelocitySource)
from .saturation import TorqueLimits
from .. import wire

__all__ = ['Config', 'ParamSpec', 'RULES', 'NODES', 'param_table', 'node_params',
           'load_config', 'load_params_file', 'ROS_OWNED_KEYS']

#: The nodes that declare parameters from this table.
CONTROLLER, SIM_ROBOT, RECORDER, PLAYER, GUARD = (
    'controller', 'sim_robot', 'recorder', 'player', 'command_guard')
NODES = (CONTROLLER, SIM_ROBOT, RECORDER, PLAYER, GUARD)
_CORE = (CONTROLLER, SIM_ROBOT)      # the closed loop's configuration: both loop nodes
_CTRL = (CONTROLLER,)
_SIM = (SIM_ROBOT,)

#: Keys of a parameter file that belong to ROS itself (never an error).
ROS_OWNED_KEYS = ('use_sim_time', 'start_type_description_service')
_ROS_OWNED_PREFIXES = ('qos_overrides.',)


def _p(default: Any, description: str, unit: str = '', *, lo: Optional[float] = None,
       hi: Optional[float] = None, lo_open: bool = False, hi_open: bool = False,
       mode: Optional[Type[Mode]] = None, read_only: bool = False, per_joint: bool = False,
       nodes: Tuple[str, ...] = _CORE) -> Any:
    meta = {'description': description, 'unit': unit, 'min': lo, 'max': hi,
            'min_open': lo_open, 'max_open': hi_open, 'mode': mode, 'read_only': read_only,
            'per_joint': per_joint, 'nodes': nodes}
    if isinstance(default, list):
        return field(default_factory=lambda: tuple(default), metadata=meta)
    return field(default=default, metadata=meta)


# --------------------------------------------------------------------------- core sections

@dataclass(frozen=True)
class LimitsConfig:
    """Per-joint actuator limits (read-only at run time)."""

    effort_min: Tuple[float, ...] = _p([-16.0, -16.0], 'lower torque limit per joint', 'N m',
                                       read_only=True, per_joint=True)
    effort_max: Tuple[float, ...] = _p([15.0, 15.0], 'upper torque limit per joint', 'N m',
                                       read_only=True, per_joint=True)


@dataclass(frozen=True)
class Gains:
    """Controller gains (diagonal matrices as per-joint lists)."""

    mbar: Tuple[float, ...] = _p([0.25, 0.035], 'TDE inertia Mbar (diagonal)', 'kg m^2',
                                 lo=0.0, lo_open=True, per_joint=True)
    k1: Tuple[float, ...] = _p([2.0, 2.0], 'backstepping gain K1', '1/s', lo=0.0,
                               lo_open=True, per_joint=True)
    k2: Tuple[float, ...] = _p([20.0, 20.0], 'backstepping gain K2', '1/s', lo=0.0,
                               lo_open=True, per_joint=True)
    p1: Tuple[float, ...] = _p([2.0, 2.0], 'auxiliary-system gain p1 (> 0.5, Eq. 41)', '1/s',
                               lo=0.5, lo_open=True, per_joint=True)
    p2: Tuple[float, ...] = _p([260.0, 260.0], 'auxiliary-system gain p2', 'N m s/rad',
                               lo=0.0, lo_open=True, per_joint=True)
    j: Tuple[float, ...] = _p([50.0, 50.0], 'TDE-error observer gain J (> 0.5, Eq. 13)',
                              '1/s', lo=0.5, lo_open=True, per_joint=True)
    beta: float = _p(0.01, 'adaptive-law leakage beta (Eq. 37)', '', lo=0.0)
    mu: float = _p(0.8, 'adaptive-law gain mu, 0 < mu < 1 (Eq. 29)', '', lo=0.0, hi=1.0,
                   lo_open=True, hi_open=True)
    sigma: float = _p(20.0, 'tansig slope sigma (Eq. 43)', 's/rad', lo=0.0, lo_open=True)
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

    compensation: Compensation = _p(Compensation.DERIVED, 'saturation compensation: Eq. (44) '
                                    'as printed (paper), sign-corrected (derived) or none',
                                    mode=Compensation)
    observer: bool = _p(True, 'proposed: use the TDE-error observer (13)')
    aux_system: AuxSystem = _p(AuxSystem.FULL, 'proposed: auxiliary system (18) full, without '
                               'the |Mbar^-1|^2 |dtau|^2 term, or off', mode=AuxSystem)
    adaptive: bool = _p(True, 'proposed: adaptive saturation-deviation bound (37)')
    velocity_source: VelocitySource = _p(VelocitySource.DIFFERENCE, 'velocity from Eq. (8) or '
                                         'the measured one', mode=VelocitySource)
    accel_filter_hz: float = _p(0.0, 'low-pass cutoff on the acceleration estimate and on '
                                'u_prev (0 = off)', 'Hz', lo=0.0)
    integration: Integration = _p(Integration.EXACT, 'one-step solution of the stiff states '
                                  '(z, lambda)', mode=Integration)
    u_prev: UPrevSource = _p(UPrevSource.MEASURED, 'TDE delayed torque u(t-L): the applied '
                             '(saturated) command, the commanded one (winds up; for '
                             'demonstration), or the effort the robot reports (JointState '
                             "effort; else 'applied')", mode=UPrevSource)
    gravity_compensation: bool = _p(False, 'pd: add the model gravity torque')


@dataclass(frozen=True)
class AnticipationConfig:
    """Settings of law ``anticipating`` (planner of a feasible reference; see its module)."""

    grid: float = _p(0.01, 'plan grid: length of a plan cell and of a logged-data cell', 's',
                     lo=0.0, lo_open=True)
    horizon: float = _p(1.2, 'length of each plan', 's', lo=0.0, lo_open=True)
    replan_period: float = _p(0.05, 'time between plan requests (> install_delay)', 's',
                              lo=0.0, lo_open=True)
    install_delay: float = _p(0.02, 'a plan requested at step k is installed at '
                              'k + install_delay / L (a worker has this long)', 's', lo=0.0,
                              lo_open=True)
    first_plan: float = _p(0.5, 'time after a reset of the first plan request', 's', lo=0.0)
    min_data: float = _p(1.1, 'logged data needed before a demand model is fitted', 's',
                         lo=0.0)
    memory_periods: float = _p(2.0, 'fit window, in reference periods', '', lo=0.0,
                               lo_open=True)
    max_memory: float = _p(20.0, 'longest fit window', 's', lo=0.0, lo_open=True)
    max_harmonics: int = _p(8, 'largest number of Fourier harmonics tried per joint', '',
                            lo=0)
    lead: float = _p(0.3, 'forward-validation window, and how far from logged phases the '
                     'model is trusted', 's', lo=0.0, lo_open=True)
    max_model_error: float = _p(0.03, 'largest validation RMS error of a usable model, as a '
                                'fraction of the torque range of the joint', '', lo=0.0)
    deadband: float = _p(2.0, 'the plan ignores predicted limit violations smaller than '
                         'this many validation RMS errors', '', lo=0.0)
    margin: float = _p(0.005, 'torque left free for feedback while following a plan, as a '
                       'fraction of the torque range', '', lo=0.0, hi=0.49)
    max_deviation: float = _p(1.0, 'a plan deviating more than this from the reference is '
                              'not used (fallback)', 'rad', lo=0.0, lo_open=True)
    accel_weight: float = _p(1e-8, 'plan cost weight of the squared deviation acceleration',
                             's^4', lo=0.0)
    jerk_weight: float = _p(1e-9, 'plan cost weight of the squared deviation jerk', 's^6',
                            lo=0.0)
    terminal_weight: float = _p(0.3, 'plan cost weight of the final deviation', 's', lo=0.0)
    terminal_time: float = _p(0.3, 'time scale of the final deviation velocity in that cost',
                              's', lo=0.0)
    inertia_weight: float = _p(1e-3, 'pull of the inertia estimate towards its previous '
                               'value, per logged cell', '(N m)^2/(kg m^2)^2', lo=0.0)
    extrapolate: bool = _p(True, 'plan before a whole period has been logged (false: '
                           'ablation)')
    learn_inertia: bool = _p(True, 'identify the effective inertia (false: use Mbar; '
                             'ablation)')
    fourier_model: bool = _p(True, "periodic reference: also fit today's demand model "
                             '(accelerations and a Fourier series in the reference period)')
    state_model: bool = _p(True, 'regress the torque on features of the state that span '
                           'rigid-body dynamics and friction (false: on the accelerations '
                           'only; ablation)')
    state_memory: float = _p(8.0, 'fit window of the state-and-time model', 's', lo=0.0,
                             lo_open=True)
    state_harmonics: int = _p(4, 'periodic reference: Fourier harmonics of its period in the '
                              'state-and-time model', '', lo=0)
    max_frequencies: int = _p(3, 'largest number of disturbance frequencies identified from '
                              'the residual (0: no time model; ablation)', '', lo=0)
    max_frequency: float = _p(20.0, 'highest disturbance frequency searched', 'rad/s', lo=0.0,
                              lo_open=True)
    ridge: float = _p(1e-6, 'ridge weight of the state-and-time regression, per data row on '
                      'columns scaled to unit RMS', '', lo=0.0)
    band_growth: bool = _p(True, 'the deadband of a model with time terms grows with the '
                           'extrapolation beyond its data')
    linearise_at_plan: bool = _p(True, 'predict the demand along the plan in force (false: '
                                 'along the reference)')
    return_torque: float = _p(0.25, 'without a credible model a plan returns to the reference '
                              'asking at most this fraction of the torque range beyond what '
                              'the reference needs (0: unlimited)', '', lo=0.0)
    coarse_after: float = _p(0.4, 'plan cells are grid long up to this time after the plan '
                             'start, coarse_grid long beyond', 's', lo=0.0)
    coarse_grid: float = _p(0.02, 'length of the plan cells after coarse_after', 's', lo=0.0,
                            lo_open=True)
    coupling: bool = _p(True, "a joint's plan may not push another joint whose model is "
                        'trusted past its limits (through the coupling of the inertia)')
    refit_period: float = _p(0.1, 'new data after which a demand model is fitted again (at most '
                             'one model per plan; plans in between reuse it)', 's', lo=0.0,
                             lo_open=True)
    identify_period: float = _p(0.5, 'new data after which the disturbance frequencies are '
                                'identified again', 's', lo=0.0, lo_open=True)


@dataclass(frozen=True)
class ReferenceConfig:
    """Desired trajectory (sinusoid by default: the paper's)."""

    type: ReferenceType = _p(  # noqa: A003 (the ROS parameter name)
        ReferenceType.SINUSOID, 'reference kind', mode=ReferenceType)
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

    type: DisturbanceType = _p(  # noqa: A003 (the ROS parameter name)
        DisturbanceType.PAPER_SIMULATION, 'disturbance of Sec. 5 (4 sin(3 pi t) reading), as '
        'printed (constant 0 term), of Sec. 6, or none', mode=DisturbanceType)
    scale: float = _p(1.0, 'multiplier of the disturbance torque')


@dataclass(frozen=True)
class PlantConfig:
    """Simulated plant (and the nominal model of the model-based laws)."""

    model: PlantModel = _p(PlantModel.TWO_LINK, 'robot model', mode=PlantModel)
    gravity: Gravity = _p(Gravity.CORRECTED, 'gravity of Eq. (45): corrected or as printed',
                          mode=Gravity)
    friction: Friction = _p(Friction.POSITION, 'friction 0.02 sin(q) as printed, 0.02 sin(qd), '
                            'or none', mode=Friction)
    masses: Tuple[float, ...] = _p([2.0, 0.85], 'two_link: point masses m1, m2', 'kg',
                                   lo=0.0, lo_open=True)
    lengths: Tuple[float, ...] = _p([0.38, 0.31], 'two_link: link lengths r1, r2', 'm',
                                    lo=0.0, lo_open=True)
    g: float = _p(9.8, 'gravity acceleration', 'm/s^2', lo=0.0)
    friction_coeff: float = _p(0.02, 'friction amplitude', 'N m', lo=0.0)
    omni_parameter_set: OmniParameterSet = _p(OmniParameterSet.OMNI_SCALED, 'omni: inertial '
                                              'parameter set (core/omni.py)',
                                              mode=OmniParameterSet)
    omni_inertia_scale: float = _p(1.0, 'omni: multiplier of every inertial parameter',
                                   lo=0.0, lo_open=True)
    omni_locked_angles: Tuple[float, ...] = _p([0.0, 0.5, 0.0], 'omni: angle at which each '
                                               'base joint (waist, shoulder, elbow) not in '
                                               '`joints` is held', 'rad')


@dataclass(frozen=True)
class SimulationConfig:
    """Offline simulation settings."""

    duration: float = _p(10.0, 'simulated time', 's', lo=0.0, lo_open=True)
    q0: Tuple[float, ...] = _p([0.55, 0.55], 'initial position', 'rad', per_joint=True)
    qd0: Tuple[float, ...] = _p([0.0, 0.0], 'initial velocity', 'rad/s', per_joint=True)
    substeps: int = _p(0, 'RK4 substeps per control period (0: enough for h <= 1 ms)',
                       lo=0)


# --------------------------------------------------------------------------- node sections

@dataclass(frozen=True)
class IoConfig:
    """Topics of the closed loop."""

    joint_states_topic: str = _p(wire.JOINT_STATES_TOPIC, 'JointState topic (controller '
                                 'input, sim_robot output)', read_only=True)
    command_topic: str = _p(wire.COMMAND_TOPIC, 'Float64MultiArray effort topic (controller '
                            'output, sim_robot input)', read_only=True)
    command_joint_state_topic: str = _p('', 'also publish the applied effort as a JointState '
                                        "here ('' = off)", read_only=True, nodes=_CTRL)
    state_decimation: int = _p(1, 'publish ~/state every N control steps (0 = off)', lo=0,
                               nodes=_CTRL)


@dataclass(frozen=True)
class LoopConfig:
    """How the control loop is scheduled."""

    lockstep: bool = _p(False, 'lock-step mode: one command per joint state, step time = the '
                        'state stamp (with sim_robot; the controller needs no /clock)',
                        read_only=True)
    trigger: Trigger = _p(Trigger.TIMER, 'real time: step on a steady-clock timer at the '
                          'control period (timer) or on each new joint state, rate-limited to '
                          'the control period (sample)', mode=Trigger, read_only=True,
                          nodes=_CTRL)
    stamp_source: StampSource = _p(StampSource.AUTO, 'time of a sample for the law: its '
                                   'header stamp, the receive time, or auto (the stamp unless '
                                   'the first sample is unstamped)', mode=StampSource,
                                   read_only=True, nodes=_CTRL)
    autostart: bool = _p(True, 'configure (and activate, per safety.start_enabled) at start, '
                         'so no lifecycle call is needed', read_only=True, nodes=_CTRL)
    jitter_tolerance: float = _p(0.45, 'a sample interval within this fraction of L of a '
                                 'whole number of periods counts as exactly that many '
                                 '(stamp jitter); 0 = use the raw stamps', lo=0.0, hi=0.49,
                                 read_only=True, nodes=_CTRL)
    max_gap_periods: int = _p(50, 'a sample interval longer than this many periods restarts '
                              'the law bumplessly instead of differencing across it (a '
                              'stalled process, a frozen driver)', lo=2, read_only=True,
                              nodes=_CTRL)


@dataclass(frozen=True)
class SafetyConfig:
    """Watchdog and input plausibility (read-only after start)."""

    joint_state_timeout: float = _p(0.05, 'no valid joint state for this long (steady clock): '
                                    'publish the safe effort', 's', lo=1e-4, hi=10.0,
                                    read_only=True, nodes=_CTRL)
    start_enabled: bool = _p(True, 'activate at start with loop.autostart (else '
                             '~/set_enabled or a lifecycle activate starts it)',
                             read_only=True, nodes=_CTRL)
    max_joint_speed: Tuple[float, ...] = _p([50.0, 50.0], 'a sample implying a faster joint '
                                            'motion than this is rejected (encoder wrap, '
                                            'glitch); the Omni configs set 20', 'rad/s',
                                            lo=0.0, lo_open=True,
                                            per_joint=True, read_only=True, nodes=_CTRL)
    implausible_latch: int = _p(3, 'this many rejected implausible samples in a row latch a '
                                'fault: safe effort until ~/reset or re-activation', lo=1,
                                read_only=True, nodes=_CTRL)
    gain_ramp_time: float = _p(0.2, 'runtime gain changes are ramped in over this time', 's',
                               lo=0.0, hi=10.0, read_only=True, nodes=_CTRL)
    allow_multiple_publishers: bool = _p(False, 'accept joint states while more than one node '
                                         'publishes them (else: safe effort and an error)',
                                         read_only=True, nodes=_CTRL)


@dataclass(frozen=True)
class DiagnosticsConfig:
    """The /diagnostics output."""

    period: float = _p(1.0, 'period of the /diagnostics message', 's', lo=0.01, hi=60.0,
                       read_only=True, nodes=_CTRL + (GUARD,))


@dataclass(frozen=True)
class InputConfig:
    """Mapping of the JointState fields to controller units (``JointMap``)."""

    signs: Tuple[float, ...] = _p([1.0, 1.0], 'axis sign per joint (+1.0 or -1.0)',
                                  per_joint=True, read_only=True, nodes=_CTRL)
    offsets: Tuple[float, ...] = _p([0.0, 0.0], 'position offset per joint, added after '
                                    'scaling', 'rad', per_joint=True, read_only=True,
                                    nodes=_CTRL)
    position_scale: Tuple[float, ...] = _p([1.0, 1.0], 'controller units per wire unit '
                                           '(positions)', 'rad per wire unit', lo=0.0,
                                           lo_open=True, per_joint=True, read_only=True,
                                           nodes=_CTRL)
    effort_scale: Tuple[float, ...] = _p([1.0, 1.0], 'wire units per N m (1000.0 for mN m)',
                                         'wire unit per N m', lo=0.0, lo_open=True,
                                         per_joint=True, read_only=True, nodes=_CTRL)


@dataclass(frozen=True)
class OutputConfig:
    """The command message (one adapter per kind, :mod:`tdectl_ros.ros.adapters`)."""

    adapter: OutputKind = _p(OutputKind.FLOAT64_ARRAY, 'command message: Float64MultiArray '
                             'efforts (ros2_control), a JointState with names and efforts, or '
                             'the Cartesian force of an Omni driver', mode=OutputKind,
                             read_only=True)
    topic: str = _p('', "command topic ('' = io.command_topic; for the sim_robot fake driver "
                    "'' = /phantom/force_feedback)", read_only=True)
    frame_id: str = _p('', 'cartesian_force, wrench_stamped: header frame_id', read_only=True)
    message: ForceMessage = _p(ForceMessage.WRENCH_STAMPED, 'cartesian_force: force message '
                               'type (WrenchStamped or Vector3)', mode=ForceMessage,
                               read_only=True)
    axes: Tuple[float, ...] = _p([1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
                                 'cartesian_force: signed permutation from the omni base frame '
                                 'to the driver frame (3x3, row-major, 9 values)',
                                 read_only=True)
    max_force: float = _p(3.3, 'cartesian_force: bound on the force magnitude', 'N', lo=0.0,
                          lo_open=True, read_only=True)
    force_scale: float = _p(1.0, 'cartesian_force: wire units per N', 'wire unit per N',
                            lo=0.0, lo_open=True, read_only=True)
    base_joints: Tuple[str, ...] = _p(['waist', 'shoulder', 'elbow'], 'cartesian_force: '
                                      'JointState names of the waist, shoulder and elbow (for '
                                      'J(q))', read_only=True)
    raw_angles: bool = _p(False, 'cartesian_force: the JointState carries raw OpenHaptics '
                          "angles (kinisi, saw), not omni_common's", read_only=True)


@dataclass(frozen=True)
class SimConfig:
    """The ``sim_robot`` node."""

    fake_driver: FakeDriver = _p(FakeDriver.NONE, 'imitate a Phantom Omni driver (plant.model: '
                                 'omni): publish its position-only six-joint JointState on '
                                 '/phantom/joint_states (or io.joint_states_topic when not the '
                                 'default) and take its force message on output.topic',
                                 mode=FakeDriver, nodes=_SIM)
    fake_gimbal: Tuple[float, ...] = _p([0.0, 0.0, 0.0], 'fake driver: the yaw, pitch, roll '
                                        'angles it reports', 'rad', nodes=_SIM)
    duration: float = _p(0.0, 'stop after this much simulated time (0 = run forever); in real '
                         'time counted from the first command', 's', lo=0.0, nodes=_SIM)
    wait_for_command: bool = _p(True, 'real time: hold the initial state until the first '
                                'command arrives', nodes=_SIM)
    publish_clock: bool = _p(True, 'publish /clock (rosgraph_msgs/Clock) with the sim time',
                             nodes=_SIM)
    wait_for_subscribers: int = _p(1, 'lock-step: start once this many JointState subscribers '
                                   'are matched', lo=0, nodes=_SIM)
    resend_period: float = _p(0.2, 'lock-step: re-publish the state if no command arrived for '
                              'this long (wall time)', 's', lo=0.001, nodes=_SIM)
    command_timeout: float = _p(0.02, 'real time: apply zero torque when the newest command '
                                'is older than this (steady clock), or answers a state older '
                                'than this', 's', lo=1e-4, hi=10.0, nodes=_SIM)


@dataclass(frozen=True)
class RecorderConfig:
    """The ``recorder`` node."""

    topics: Tuple[str, ...] = _p(list(wire.RECORDED_TOPICS), 'topics to record (subscribed '
                                 'once they have a publisher)', nodes=(RECORDER,))
    output_dir: str = _p('runs', 'directory of the bag', nodes=(RECORDER,))
    bag_name: str = _p('', "bag directory name; '' = tdectl_YYYYmmdd_HHMMSS; never "
                       'overwritten', nodes=(RECORDER,))
    discovery_period: float = _p(0.5, 'period of the look for new topics', 's', lo=0.01,
                                 hi=60.0, nodes=(RECORDER,))
    flush_period: float = _p(0.2, 'period of forced chunk flushes (bounds the loss on a '
                             'crash)', 's', lo=0.01, hi=60.0, nodes=(RECORDER,))
    chunk_size: int = _p(256 * 1024, 'bytes of messages after which a chunk is written',
                         'byte', lo=4096, hi=64 * 1024 * 1024, nodes=(RECORDER,))
    qos_depth: int = _p(1000, 'subscription history depth', lo=1, hi=100000,
                        nodes=(RECORDER,))


@dataclass(frozen=True)
class PlayerConfig:
    """The ``player`` node."""

    bag: str = _p('', 'rosbag2 directory to play', nodes=(PLAYER,))
    rate: float = _p(1.0, 'replay speed factor', '', lo=0.01, hi=100.0, nodes=(PLAYER,))
    start_offset: float = _p(0.0, 'skip this much of the bag', 's', lo=0.0, nodes=(PLAYER,))
    loop: bool = _p(False, 'start again at the end', nodes=(PLAYER,))
    topics: Tuple[str, ...] = _p([''], "recorded topics to play ('' or empty = all)",
                                 nodes=(PLAYER,))
    remap: Tuple[str, ...] = _p([''], 'topic remappings "from:=to"', nodes=(PLAYER,))
    publish_clock: bool = _p(True, 'publish /clock (recorded /clock if the bag has one, else '
                             'log time)', nodes=(PLAYER,))
    qos_depth: int = _p(1000, 'publisher history depth', lo=1, hi=100000, nodes=(PLAYER,))


@dataclass(frozen=True)
class GuardConfig:
    """The ``command_guard`` node: beside the driver, it forwards, clamps and times out."""

    input_topic: str = _p(wire.GUARDED_COMMAND_TOPIC, 'commands from the controller (point the '
                          "controller's io.command_topic or output.topic here)",
                          nodes=(GUARD,))
    output_topic: str = _p(wire.COMMAND_TOPIC, "the driver's command topic", nodes=(GUARD,))
    message: GuardMessage = _p(GuardMessage.FLOAT64_ARRAY, 'what is forwarded: efforts, a '
                               'Cartesian force, or a Vector3 relayed into '
                               'omni_msgs/OmniFeedback', mode=GuardMessage, nodes=(GUARD,))
    timeout: float = _p(0.01, 'no fresh command for this long (steady clock): publish the safe '
                        'command', 's', lo=1e-4, hi=10.0, nodes=(GUARD,))
    effort_min: Tuple[float, ...] = _p([-16.0, -16.0], "float64_array: the guard's own lower "
                                       'bound per joint, in wire units', per_joint=True,
                                       nodes=(GUARD,))
    effort_max: Tuple[float, ...] = _p([15.0, 15.0], "float64_array: the guard's own upper "
                                       'bound per joint, in wire units', per_joint=True,
                                       nodes=(GUARD,))
    max_force: float = _p(3.3, 'force messages: bound on the force magnitude, in wire units',
                          lo=0.0, lo_open=True, nodes=(GUARD,))
    check_period: float = _p(0.001, 'period of the staleness check (steady clock)', 's',
                             lo=1e-4, hi=1.0, nodes=(GUARD,))


_SECTIONS: Dict[str, type] = {
    'limits': LimitsConfig, 'gains': Gains, 'options': Options,
    'anticipation': AnticipationConfig, 'reference': ReferenceConfig,
    'disturbance': DisturbanceConfig, 'plant': PlantConfig, 'simulation': SimulationConfig,
    'io': IoConfig, 'loop': LoopConfig, 'safety': SafetyConfig,
    'diagnostics': DiagnosticsConfig, 'input': InputConfig, 'output': OutputConfig,
    'sim': SimConfig, 'recorder': RecorderConfig, 'player': PlayerConfig,
    'guard': GuardConfig,
}


@dataclass(frozen=True)
class Config:
    """The whole validated configuration: one typed, frozen snapshot of the table."""

    joints: Tuple[str, ...] = _p(['joint1', 'joint2'], 'controlled joints, in controller '
                                 'order (mapped by name)', read_only=True, nodes=_CORE + (GUARD,))
    control_period: float = _p(0.001, 'control period L (also the TDE delay)', 's',
                               lo=1e-5, hi=0.1, read_only=True)
    law: str = _p('proposed', 'control law (core/laws.py)', read_only=True)
    limits: LimitsConfig = field(default_factory=LimitsConfig)
    gains: Gains = field(default_factory=Gains)
    options: Options = field(default_factory=Options)
    anticipation: AnticipationConfig = field(default_factory=AnticipationConfig)
    reference: ReferenceConfig = field(default_factory=ReferenceConfig)
    disturbance: DisturbanceConfig = field(default_factory=DisturbanceConfig)
    plant: PlantConfig = field(default_factory=PlantConfig)
    simulation: SimulationConfig = field(default_factory=SimulationConfig)
    io: IoConfig = field(default_factory=IoConfig)
    loop: LoopConfig = field(default_factory=LoopConfig)
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    diagnostics: DiagnosticsConfig = field(default_factory=DiagnosticsConfig)
    input: InputConfig = field(default_factory=InputConfig)  # noqa: A003 (the ROS namespace)
    output: OutputConfig = field(default_factory=OutputConfig)
    sim: SimConfig = field(default_factory=SimConfig)
    recorder: RecorderConfig = field(default_factory=RecorderConfig)
    player: PlayerConfig = field(default_factory=PlayerConfig)
    guard: GuardConfig = field(default_factory=GuardConfig)

    def __post_init__(self):
        reason = _first_failure(self)
        if reason is not None:
            raise ConfigError(reason)

    @property
    def n_joints(self) -> int:
        """Return the number of controlled joints."""
        return len(self.joints)

    @property
    def torque_limits(self) -> TorqueLimits:
        """Return the limits as a :class:`TorqueLimits`."""
        return TorqueLimits(self.limits.effort_min, self.limits.effort_max)

    def to_params(self, names: Optional[Any] = None) -> Dict[str, Any]:
        """Flat ``{parameter name: value}`` (lists for sequences, strings for modes)."""
        out: Dict[str, Any] = {}
        for spec in param_table():
            if names is not None and spec.name not in names:
                continue
            out[spec.name] = spec.plain(spec.get(self))
        return out

    @classmethod
    def from_params(cls, params: Mapping[str, Any], *, source: str = '') -> 'Config':
        """Build from flat parameters; missing ones take their defaults."""
        return _build(params, source)

    def with_params(self, updates: Mapping[str, Any]) -> 'Config':
        """Return a new validated config with some flat parameters replaced."""
        merged = self.to_params()
        merged.update(updates)
        return _build(merged, 'update')

    def changed(self, other: 'Config') -> Tuple[str, ...]:
        """Names of the parameters whose values differ between ``self`` and ``other``."""
        return tuple(s.name for s in param_table() if s.get(self) != s.get(other))


# --------------------------------------------------------------------------- the table

@dataclass(frozen=True)
class ParamSpec:
    """
    One row of the parameter table.

    ``kind`` is the type a ROS node declares (``bool``, ``int``, ``float``,
    ``str``, ``float[]``, ``str[]``); ``choices`` lists the allowed strings of a
    mode; ``min``/``max`` are bounds, open where ``min_open``/``max_open``;
    ``nodes`` names the nodes that declare the parameter.
    """

    name: str
    default: Any
    description: str
    unit: str
    min: Optional[float]  # noqa: A003 (ROS descriptor vocabulary)
    max: Optional[float]  # noqa: A003
    min_open: bool
    max_open: bool
    mode: Optional[Type[Mode]]
    read_only: bool
    per_joint: bool
    nodes: Tuple[str, ...]

    @property
    def section(self) -> str:
        """Return the part before the first dot ('' for top-level parameters)."""
        return self.name.split('.')[0] if '.' in self.name else ''

    @property
    def choices(self) -> Tuple[str, ...]:
        """Return the allowed strings (empty unless the parameter is a mode or ``law``)."""
        if self.mode is not None:
            return choices(self.mode)
        if self.name == 'law':
            return LAW_NAMES
        return ()

    @property
    def kind(self) -> str:
        """ROS type of the parameter."""
        d = self.default
        if isinstance(d, bool):
            return 'bool'
        if isinstance(d, int):
            return 'int'
        if isinstance(d, float):
            return 'float'
        if isinstance(d, str):
            return 'str'
        if d and isinstance(d[0], str):
            return 'str[]'
        return 'float[]'

    def get(self, config: Config) -> Any:
        """Read this parameter from a config."""
        obj: Any = config
        for part in self.name.split('.'):
            obj = getattr(obj, part)
        return obj

    @staticmethod
    def plain(value: Any) -> Any:
        """Return ``value`` as a file or ROS parameter holds it (list, str, number)."""
        if isinstance(value, Enum):
            return value.value
        if isinstance(value, tuple):
            return list(value)
        return value

    @property
    def bounds_text(self) -> str:
        """Return the bounds as ``> 0.0, <= 1.0`` (empty without bounds)."""
        parts = []
        if self.min is not None:
            parts.append(f"{'>' if self.min_open else '>='} {self.min!r}")
        if self.max is not None:
            parts.append(f"{'<' if self.max_open else '<='} {self.max!r}")
        return ', '.join(parts)

    @property
    def full_description(self) -> str:
        """Return the description with unit, choices and bounds, as shown in ROS tools."""
        text = self.description
        if self.unit:
            text += f' [{self.unit}]'
        if self.choices:
            text += f"; one of: {', '.join(self.choices)}"
        if self.bounds_text:
            text += f'; {self.bounds_text}'
        if self.per_joint:
            text += '; one value per joint'
        return text

    def coerce(self, value: Any, where: str = '') -> Any:
        """
        Check the type, choices and bounds of one value; return it normalised.

        Raises
        ------
        ConfigError
            Naming the parameter, what was expected and what was got.

        """
        value = _coerce_type(self, value, where)
        _check_bounds(self, value, where)
        return value


def _coerce_type(spec: ParamSpec, value: Any, where: str) -> Any:
    name = f'{where}{spec.name}'
    kind = spec.kind
    if kind == 'bool':
        if not isinstance(value, bool):
            raise ConfigError(f'{name}: expected true or false, got {value!r}')
        return value
    if kind == 'int':
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f'{name}: expected an integer, got {value!r}')
        return value
    if kind == 'float':
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f'{name}: expected a number ({spec.unit or "no unit"}), '
                              f'got {value!r}')
        value = float(value)
        if not math.isfinite(value):
            raise ConfigError(f'{name}: expected a finite number, got {value!r}')
        return value
    if kind == 'str':
        if not isinstance(value, str):
            raise ConfigError(f'{name}: expected a string, got {value!r}')
        if spec.mode is not None:
            return parse_mode(spec.mode, value, name)
        if spec.choices and value not in spec.choices:
            raise ConfigError(f'{name}: expected one of {list(spec.choices)}, got {value!r}')
        return value
    if isinstance(value, (str, bytes)) or not hasattr(value, '__iter__'):
        raise ConfigError(f'{name}: expected a list, got {value!r}')
    items = list(value)
    if kind == 'str[]':
        if not all(isinstance(v, str) for v in items):
            raise ConfigError(f'{name}: expected a list of strings, got {items!r}')
        return tuple(items)
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in items):
        raise ConfigError(f'{name}: expected a list of numbers, got {items!r}')
    arr = [float(v) for v in items]
    if not all(math.isfinite(v) for v in arr):
        raise ConfigError(f'{name}: expected finite numbers, got {arr!r}')
    return tuple(arr)


def _check_bounds(spec: ParamSpec, value: Any, where: str) -> None:
    if spec.min is None and spec.max is None:
        return
    values = value if isinstance(value, tuple) else (value,)
    lo, hi = spec.min, spec.max
    for v in values:
        low_bad = lo is not None and (v < lo or (spec.min_open and v == lo))
        high_bad = hi is not None and (v > hi or (spec.max_open and v == hi))
        if low_bad or high_bad:
            shown = list(values) if isinstance(value, tuple) else value
            parts = spec.bounds_text.replace(', ', ' and ')
            raise ConfigError(f'{where}{spec.name}: expected values {parts}, got {shown}')


def _specs_of(cls: type, prefix: str) -> List[ParamSpec]:
    out: List[ParamSpec] = []
    for f in fields(cls):
        if f.name in _SECTIONS and not prefix:
            out.extend(_specs_of(_SECTIONS[f.name], f.name + '.'))
            continue
        m = f.metadata
        default = f.default_factory() if f.default_factory is not MISSING else f.default
        out.append(ParamSpec(prefix + f.name, default, m['description'], m['unit'], m['min'],
                             m['max'], m['min_open'], m['max_open'], m['mode'],
                             m['read_only'], m['per_joint'], m['nodes']))
    return out


_TABLE: Tuple[ParamSpec, ...] = tuple(_specs_of(Config, ''))
_BY_NAME: Mapping[str, ParamSpec] = {s.name: s for s in _TABLE}


def param_table() -> Tuple[ParamSpec, ...]:
    """All parameters, in declaration order."""
    return _TABLE


def node_params(node: str) -> Tuple[ParamSpec, ...]:
    """Return the parameters node ``node`` declares (one of :data:`NODES`)."""
    if node not in NODES:
        raise ConfigError(f'node: expected one of {list(NODES)}, got {node!r}')
    return tuple(s for s in _TABLE if node in s.nodes)


def _is_ros_owned(key: str) -> bool:
    return key in ROS_OWNED_KEYS or key.startswith(_ROS_OWNED_PREFIXES)


def unknown_key_error(key: str, where: str = '') -> ConfigError:
    """Return the error for a key that is not in the table, with a suggestion."""
    close = difflib.get_close_matches(key, list(_BY_NAME), n=1)
    hint = f' (did you mean {close[0]!r}?)' if close else ''
    return ConfigError(f'{where}{key}: unknown parameter{hint}; the parameters are listed by '
                       '`tdectl params`')


def _build(params: Mapping[str, Any], source: str) -> Config:
    where = f'{source}: ' if source else ''
    for key in params:
        if key not in _BY_NAME and not _is_ros_owned(key):
            raise unknown_key_error(key, where)
    top: Dict[str, Any] = {}
    sections: Dict[str, Dict[str, Any]] = {k: {} for k in _SECTIONS}
    for name, value in params.items():
        spec = _BY_NAME.get(name)
        if spec is None:
            continue
        value = spec.coerce(value, where)
        if spec.section:
            sections[spec.section][name.split('.', 1)[1]] = value
        else:
            top[name] = value
    try:
        return Config(**top, **{k: _SECTIONS[k](**v) for k, v in sections.items()})
    except ConfigError as err:
        raise ConfigError(f'{where}{err}') from None


# --------------------------------------------------------------------------- rules

Rule = Callable[[Config], Optional[str]]


def joints_named_once(cfg: Config) -> Optional[str]:
    """Check: at least one joint, each name once."""
    n = len(cfg.joints)
    if n == 0 or not all(cfg.joints):
        return f'joints: expected at least one non-empty joint name, got {list(cfg.joints)}'
    if len(set(cfg.joints)) != n:
        return f'joints: expected unique names, got {list(cfg.joints)}'
    return None


def one_value_per_joint(cfg: Config) -> Optional[str]:
    """Check: every per-joint parameter has one value per joint."""
    n = len(cfg.joints)
    for spec in _TABLE:
        if spec.per_joint:
            value = spec.get(cfg)
            if len(value) != n:
                return (f'{spec.name}: expected {n} values (one per joint in '
                        f'{list(cfg.joints)}), got {len(value)}')
    return None


def law_is_registered(cfg: Config) -> Optional[str]:
    """Check that ``law`` names an entry of the law registry."""
    if cfg.law not in LAW_NAMES:
        return f'law: expected one of {list(LAW_NAMES)}, got {cfg.law!r}'
    return None


def limits_ordered(cfg: Config) -> Optional[str]:
    """Check that ``effort_min < effort_max`` for every joint."""
    try:
        TorqueLimits(cfg.limits.effort_min, cfg.limits.effort_max)
    except ConfigError as err:
        return str(err).replace('limits:', 'limits.effort_min/effort_max:')
    return None


def omni_locked_angles_are_three(cfg: Config) -> Optional[str]:
    """Check that the Omni has three base joints to lock."""
    if len(cfg.plant.omni_locked_angles) != 3:
        return ('plant.omni_locked_angles: expected 3 values (waist, shoulder, elbow), got '
                f'{len(cfg.plant.omni_locked_angles)}')
    return None


def two_link_has_two_joints(cfg: Config) -> Optional[str]:
    """Check that the two-link arm has two joints, two masses and two lengths."""
    if cfg.plant.model is not PlantModel.TWO_LINK:
        return None
    if cfg.n_joints != 2:
        return f'plant.model: two_link expects 2 joints, got {cfg.n_joints}'
    for name in ('masses', 'lengths'):
        if len(getattr(cfg.plant, name)) != 2:
            return (f'plant.{name}: expected 2 values for two_link, got '
                    f'{len(getattr(cfg.plant, name))}')
    return None


def tdc_has_a_position_gain(cfg: Config) -> Optional[str]:
    """Check: classic TDC needs ``kp > 0`` on at least one joint."""
    if cfg.law == 'tdc' and not any(cfg.gains.kp):
        return 'gains.kp: expected a value > 0 for at least one joint for law tdc'
    return None


def euler_only_for_backstepping(cfg: Config) -> Optional[str]:
    """Check that ``options.integration: euler`` applies to the TDE backstepping family only."""
    if cfg.options.integration is Integration.EULER and cfg.law in LAW_NAMES and \
            not get_law(cfg.law).backstepping:
        return (f'options.integration: euler applies to the TDE backstepping laws only, not '
                f'to {cfg.law}')
    return None


def input_signs_are_unit(cfg: Config) -> Optional[str]:
    """Check: each ``input.signs`` entry is +1.0 or -1.0."""
    for i, s in enumerate(cfg.input.signs):
        if s not in (1.0, -1.0):
            return f'input.signs[{i}]: expected +1.0 or -1.0, got {s!r}'
    return None


def output_axes_are_a_signed_permutation(cfg: Config) -> Optional[str]:
    """Check that ``output.axes`` is a 3x3 signed permutation matrix."""
    a = cfg.output.axes
    if len(a) != 9:
        return f'output.axes: expected 9 values (a row-major 3x3 matrix), got {len(a)}'
    rows = [a[0:3], a[3:6], a[6:9]]
    cols = [a[0::3], a[1::3], a[2::3]]
    ok = all(v in (-1.0, 0.0, 1.0) for v in a) and all(
        sum(1 for v in line if v != 0.0) == 1 for line in rows + cols)
    if not ok:
        return (f'output.axes: expected a signed permutation matrix (one +-1 per row and '
                f'column), got {[list(r) for r in rows]}')
    return None


def output_base_joints_distinct(cfg: Config) -> Optional[str]:
    """Check that ``output.base_joints`` names the waist, shoulder and elbow once each."""
    base = cfg.output.base_joints
    if len(base) != 3 or len(set(base)) != 3 or not all(base):
        return (f'output.base_joints: expected 3 distinct names (waist, shoulder, elbow), '
                f'got {list(base)}')
    return None


def fake_driver_needs_omni(cfg: Config) -> Optional[str]:
    """Check that the fake Omni driver simulates the Omni."""
    if cfg.sim.fake_driver is not FakeDriver.NONE and cfg.plant.model is not PlantModel.OMNI:
        return (f'sim.fake_driver: {cfg.sim.fake_driver} needs plant.model: omni, got '
                f'{cfg.plant.model.value!r}')
    if len(cfg.sim.fake_gimbal) != 3:
        return (f'sim.fake_gimbal: expected 3 angles (yaw, pitch, roll), got '
                f'{list(cfg.sim.fake_gimbal)}')
    return None


def guard_bounds_ordered(cfg: Config) -> Optional[str]:
    """Check that the guard's bounds hold ``effort_min < effort_max`` per joint."""
    for i, (lo, hi) in enumerate(zip(cfg.guard.effort_min, cfg.guard.effort_max)):
        if not lo < hi:
            return (f'guard.effort_min/effort_max: expected effort_min < effort_max for every '
                    f'joint, got [{lo}, {hi}] for joint {i}')
    return None


def gains_act_within_a_period(cfg: Config) -> Optional[str]:
    """
    Check that no gain makes the discrete law reverse within one control period.

    A first-order error dynamics ``e_dot = -K e`` sampled at ``L`` becomes
    ``e_{k+1} = (1 - K L) e_k``: for ``K L >= 1`` the error changes sign every
    period and the torque goes bang-bang between the limits (``K L > 2``:
    it diverges).  So every rate gain of the law in use must satisfy
    ``K L < 1``: ``k1``, ``k2``, ``p1``, the observer ``j`` (TDE backstepping
    family, model backstepping), ``kd`` of TDC, and ``kp L^2 < 1`` for TDC's
    position gain (its ``1/s^2`` units).  PD gains are torques per error; they
    are bounded through the inertia the TDE laws assume, ``Mbar``:
    ``kd L / Mbar < 1`` and ``kp L^2 / Mbar < 1``.
    """
    L = cfg.control_period
    g = cfg.gains
    law = cfg.law
    checks: List[Tuple[str, Tuple[float, ...], float, str]] = []
    if law in LAW_NAMES and get_law(law).backstepping:
        checks += [('k1', g.k1, L, '1/L'), ('k2', g.k2, L, '1/L'), ('p1', g.p1, L, '1/L'),
                   ('j', g.j, L, '1/L')]
    elif law == 'model_backstepping':
        checks += [('k1', g.k1, L, '1/L'), ('k2', g.k2, L, '1/L'), ('p1', g.p1, L, '1/L')]
    elif law == 'tdc':
        checks += [('kd', g.kd, L, '1/L'), ('kp', g.kp, L * L, '1/L^2')]
    elif law == 'pd':
        checks += [('kd', tuple(k / m for k, m in zip(g.kd, g.mbar)), L, 'Mbar/L'),
                   ('kp', tuple(k / m for k, m in zip(g.kp, g.mbar)), L * L, 'Mbar/L^2')]
    for name, values, scale, bound in checks:
        for i, v in enumerate(values):
            if v * scale >= 1.0:
                return (f'gains.{name}[{i}]: expected a value below {bound} = '
                        f'{(g.mbar[i] if bound.startswith("Mbar") else 1.0) / scale:.6g} for '
                        f'law {law} at L = {L:g} s, got {_gain_value(g, name, i):.6g}: with '
                        'it the error would reverse sign every period and the torque go '
                        'bang-bang between the limits')
    return None


def _gain_value(g: Gains, name: str, i: int) -> float:
    return float(getattr(g, name)[i])


#: The cross-field rules, checked in this order; the first failure is reported.
RULES: Tuple[Rule, ...] = (
    joints_named_once, one_value_per_joint, law_is_registered, limits_ordered,
    omni_locked_angles_are_three, two_link_has_two_joints, tdc_has_a_position_gain,
    euler_only_for_backstepping, input_signs_are_unit, output_axes_are_a_signed_permutation,
    output_base_joints_distinct, fake_driver_needs_omni, guard_bounds_ordered,
    gains_act_within_a_period,
)


def _first_failure(cfg: Config) -> Optional[str]:
    for rule in RULES:
        reason = rule(cfg)
        if reason is not None:
            return reason
    return None


# --------------------------------------------------------------------------- files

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


def declared_names(node: str) -> FrozenSet[str]:
    """Names of the parameters node ``node`` declares."""
    return frozenset(s.name for s in node_params(node))
