"""
The parameter table of every tdectl node and tool, and the validated configuration.

One table serves the ``controller``, ``sim_robot``, ``recorder``, ``player``
and ``command_guard`` nodes and the offline tools (``tdectl simulate`` and the
others).  Its rows are the fields of frozen dataclasses, one per section
(:func:`~tdectl_ros.core.table.param` fields; the machinery of a row is in
:mod:`tdectl_ros.core.table`).  The control sections are here; the sections
only the nodes read (``io``, ``diagnostics``, ``sim``, ``recorder``,
``player``, ``guard``) live beside the nodes, in :mod:`tdectl_ros.ros.sections`
(no ROS imported), and join the table through :func:`register_section` when
the package is imported.  The flat parameter name of a field is
``<section>.<field>`` (top-level fields have no section), e.g. ``gains.k1`` or
``safety.joint_state_timeout``.

* Defaults come from the table; ``config/recommended.yaml`` equals them (a test
  checks it), so a node started without a parameter file runs the recommended
  setting.
* Types, choices and bounds are enforced here, from the table, for files,
  ROS parameters and runtime updates alike; the ROS layer only turns the
  table into parameter descriptors.
* Cross-field rules are the named functions in :data:`RULES` (and those a
  registered section brings, :func:`rules`); each returns ``None`` or the
  reason the configuration is refused.
* A :class:`Config` is a typed, frozen snapshot: nodes read it once at start
  (``configure``) and swap in a new validated one for a runtime update.

A parameter file holds ``ros__parameters`` under any node key (``/**``,
``tde_controller``, ...); all sections are merged in file order and nested
dictionaries are flattened with dots, as ROS 2 does.  An unknown key is an
error with a suggestion, except the keys ROS itself owns (``use_sim_time``,
``qos_overrides.*``).
"""

from dataclasses import dataclass, field, fields
import difflib
from importlib import import_module
import math
from pathlib import Path
import threading
from typing import (Any, Callable, Dict, FrozenSet, List, Mapping, Optional, overload, Sequence,
                    Tuple, Type, TYPE_CHECKING, TypeVar, Union)

from .errors import ConfigError
from .laws import DEFAULT_LAW, get_law, law_names
from .modes import (AuxSystem, Compensation, DisturbanceType, ForceMessage, Friction, Gravity,
                    Integration, OmniParameterSet, OutputKind, PlantModel, ReferenceType,
                    StampSource, Trigger, UPrevSource, VelocitySource)
from .saturation import TorqueLimits
from .table import (CONTROLLER, field_spec, GUARD, is_ros_owned, LOOP_NODES, NODES, param,
                    ParamSpec, PLAYER, RECORDER, ROS_OWNED_KEYS, section_specs, SIM_ROBOT)

__all__ = ['Config', 'ParamSpec', 'RULES', 'NODES', 'param_table', 'node_params',
           'load_config', 'load_params_file', 'ROS_OWNED_KEYS', 'register_section', 'rules',
           'CONTROLLER', 'SIM_ROBOT', 'RECORDER', 'PLAYER', 'GUARD']

_CTRL = (CONTROLLER,)
_p = param
_S = TypeVar('_S')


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
    """
    Controller gains (diagonal matrices as per-joint lists).

    Every gain has an absolute range of its own (no bound here depends on another
    gain); each law adds the rate bounds it declares (``K L < 1``, the table below
    the parameters in the README), checked by :func:`gains_act_within_a_period`.
    """

    mbar: Tuple[float, ...] = _p([0.25, 0.035], 'TDE inertia Mbar (diagonal)', 'kg m^2',
                                 lo=0.0, lo_open=True, hi=1e3, per_joint=True)
    k1: Tuple[float, ...] = _p([2.0, 2.0], 'backstepping gain K1', '1/s', lo=0.0,
                               lo_open=True, hi=1e5, per_joint=True)
    k2: Tuple[float, ...] = _p([20.0, 20.0], 'backstepping gain K2', '1/s', lo=0.0,
                               lo_open=True, hi=1e5, per_joint=True)
    p1: Tuple[float, ...] = _p([2.0, 2.0], 'auxiliary-system gain p1 (> 0.5, Eq. 41)', '1/s',
                               lo=0.5, lo_open=True, hi=1e5, per_joint=True)
    p2: Tuple[float, ...] = _p([260.0, 260.0], 'auxiliary-system gain p2', 'N m s/rad',
                               lo=0.0, lo_open=True, hi=1e6, per_joint=True)
    j: Tuple[float, ...] = _p([50.0, 50.0], 'TDE-error observer gain J (> 0.5, Eq. 13)',
                              '1/s', lo=0.5, lo_open=True, hi=1e5, per_joint=True)
    beta: float = _p(0.01, 'adaptive-law leakage beta (Eq. 37)', '', lo=0.0, hi=1e3)
    mu: float = _p(0.8, 'adaptive-law gain mu, 0 < mu < 1 (Eq. 29)', '', lo=0.0, hi=1.0,
                   lo_open=True, hi_open=True)
    sigma: float = _p(20.0, 'tansig slope sigma (Eq. 43)', 's/rad', lo=0.0, lo_open=True,
                      hi=1e4)
    theta0: Tuple[float, ...] = _p([0.01, 0.01], 'initial adaptive bound theta_hat(0)', '',
                                   lo=-1e3, hi=1e3, per_joint=True)
    kp: Tuple[float, ...] = _p([100.0, 100.0], 'PD/TDC proportional gain (tdc: 1/s^2, '
                               'pd: N m/rad)', '', lo=0.0, hi=1e7, per_joint=True)
    kd: Tuple[float, ...] = _p([20.0, 20.0], 'PD/TDC derivative gain (tdc: 1/s, pd: N m s/rad)',
                               '', lo=0.0, hi=1e5, per_joint=True)
    gamma: float = _p(1.0, 'model_backstepping: adaptation rate of the robust gain', '1/s',
                      lo=0.0, hi=1e4)
    rho0: float = _p(0.0, 'model_backstepping: initial robust gain', 'rad/s^2', lo=0.0,
                     hi=1e4)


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
                             "effort; else 'applied', see effort_fallback_hz)",
                             mode=UPrevSource)
    effort_fallback_hz: float = _p(50.0, "u_prev 'measured', a sample without a usable "
                                   'effort (none, NaN, implausible): the applied command is '
                                   'low-passed with the acceleration estimate at this cutoff '
                                   '(unless accel_filter_hz is set); 0 = unfiltered, which '
                                   'chatters when commands reach the robot late', 'Hz',
                                   lo=0.0, hi=1e6)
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
    """External disturbance applied by the simulated plant (fixed while a node runs)."""

    type: DisturbanceType = _p(  # noqa: A003 (the ROS parameter name)
        DisturbanceType.PAPER_SIMULATION, 'disturbance of Sec. 5 (4 sin(3 pi t) reading), as '
        'printed (constant 0 term), of Sec. 6, or none', mode=DisturbanceType, read_only=True)
    scale: float = _p(1.0, 'multiplier of the disturbance torque', read_only=True)


@dataclass(frozen=True)
class PlantConfig:
    """Simulated plant (and the nominal model of the model-based laws; fixed while running)."""

    model: PlantModel = _p(PlantModel.TWO_LINK, 'robot model', mode=PlantModel, read_only=True)
    gravity: Gravity = _p(Gravity.CORRECTED, 'gravity of Eq. (45): corrected or as printed',
                          mode=Gravity, read_only=True)
    friction: Friction = _p(Friction.POSITION, 'friction 0.02 sin(q) as printed, 0.02 sin(qd), '
                            'or none', mode=Friction, read_only=True)
    masses: Tuple[float, ...] = _p([2.0, 0.85], 'two_link: point masses m1, m2', 'kg',
                                   lo=0.0, lo_open=True, read_only=True)
    lengths: Tuple[float, ...] = _p([0.38, 0.31], 'two_link: link lengths r1, r2', 'm',
                                    lo=0.0, lo_open=True, read_only=True)
    g: float = _p(9.8, 'gravity acceleration', 'm/s^2', lo=0.0, read_only=True)
    friction_coeff: float = _p(0.02, 'friction amplitude', 'N m', lo=0.0, read_only=True)
    omni_parameter_set: OmniParameterSet = _p(OmniParameterSet.OMNI_SCALED, 'omni: inertial '
                                              'parameter set (core/omni.py)',
                                              mode=OmniParameterSet, read_only=True)
    omni_inertia_scale: float = _p(1.0, 'omni: multiplier of every inertial parameter',
                                   lo=0.0, lo_open=True, read_only=True)
    omni_locked_angles: Tuple[float, ...] = _p([0.0, 0.5, 0.0], 'omni: angle at which each '
                                               'base joint (waist, shoulder, elbow) not in '
                                               '`joints` is held', 'rad', read_only=True)


@dataclass(frozen=True)
class SimulationConfig:
    """Offline simulation settings (the simulator's initial state; fixed while running)."""

    duration: float = _p(10.0, 'simulated time', 's', lo=0.0, lo_open=True, read_only=True)
    q0: Tuple[float, ...] = _p([0.55, 0.55], 'initial position', 'rad', per_joint=True,
                               read_only=True)
    qd0: Tuple[float, ...] = _p([0.0, 0.0], 'initial velocity', 'rad/s', per_joint=True,
                                read_only=True)
    substeps: int = _p(0, 'RK4 substeps per control period (0: enough for h <= 1 ms)',
                       lo=0, read_only=True)


# --------------------------------------------------------------------------- node sections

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
    thread_priority: int = _p(0, 'SCHED_FIFO priority of the control thread while active '
                              "(1-99; ros2_control's controller manager takes 50), so the "
                              'loop preempts the simulator, the planner and everything else '
                              'at normal priority; 0: the normal scheduler. Needs CAP_SYS_NICE '
                              'or an rtprio limit: refused, the node says so once and runs at '
                              'normal priority', lo=0, hi=99, read_only=True, nodes=_CTRL)
    control_cpu: int = _p(-1, 'the CPU the control thread runs on while active '
                          "(sched_setaffinity; cf. ros2_control_node's cpu_affinity), the "
                          "node's other threads (DDS, watchdog, the planner's) moved to the "
                          "process's other CPUs, so that none of them delays a step; -1: the "
                          'scheduler places every thread. A CPU the machine refuses: the '
                          'node says so once and nothing moves', lo=-1, read_only=True,
                          nodes=_CTRL)
    planner_cpu: int = _p(-1, 'the CPU the planner process of a planning law runs on '
                          '(sched_setaffinity), so that it never takes the control '
                          "thread's core (e.g. the controller under taskset -c 0, this 1); "
                          "-1: the controller's CPUs. A CPU the machine refuses: the node "
                          "says so once and the planner runs on the controller's CPUs",
                          lo=-1, read_only=True, nodes=_CTRL)


@dataclass(frozen=True)
class SafetyConfig:
    """Watchdog and input plausibility (read-only after start)."""

    joint_state_timeout: float = _p(0.05, 'no valid joint state for this long (steady clock): '
                                    'publish the safe effort', 's', lo=1e-4, hi=10.0,
                                    read_only=True, nodes=_CTRL)
    start_enabled: bool = _p(True, 'activate at start with loop.autostart (else '
                             '~/set_enabled or a lifecycle activate starts it)',
                             read_only=True, nodes=_CTRL)
    max_joint_speed: Tuple[float, ...] = _p([1000.0, 1000.0], 'plausibility of a sample that '
                                            'has no velocity before it (the first after a '
                                            'start or a restart): a faster motion from the '
                                            'last accepted sample is rejected (an encoder '
                                            'wrap); the Omni configs set 20', 'rad/s',
                                            lo=0.0, lo_open=True,
                                            per_joint=True, read_only=True, nodes=_CTRL)
    max_joint_acceleration: Tuple[float, ...] = _p([1e5, 1e5], 'plausibility of every other '
                                                   'sample: a position farther from the one '
                                                   'the last velocity predicts than '
                                                   'a dt^2 + 1 mrad is rejected (a wrap, '
                                                   'a glitch); real motion, however fast, '
                                                   'passes', 'rad/s^2', lo=0.0, lo_open=True,
                                                   per_joint=True, read_only=True,
                                                   nodes=_CTRL)
    effort_margin: float = _p(0.1, 'a reported effort outside the limits by more than this '
                              'fraction of the torque range is implausible (wrong units, a '
                              'glitch): not used, counted; the law then takes the torque it '
                              'commanded', '', lo=0.0, read_only=True, nodes=_CTRL)
    implausible_latch: int = _p(3, 'this many rejected implausible samples in a row latch a '
                                'fault: safe effort until ~/reset or re-activation', lo=1,
                                read_only=True, nodes=_CTRL)
    gain_ramp_time: float = _p(0.2, 'runtime gain changes are ramped in over this time', 's',
                               lo=0.0, hi=10.0, read_only=True, nodes=_CTRL)
    allow_multiple_publishers: bool = _p(False, 'accept joint states while more than one node '
                                         'publishes them (else: safe effort and an error)',
                                         read_only=True, nodes=_CTRL)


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


_SECTIONS: Dict[str, type] = {
    'limits': LimitsConfig, 'gains': Gains, 'options': Options,
    'anticipation': AnticipationConfig, 'reference': ReferenceConfig,
    'disturbance': DisturbanceConfig, 'plant': PlantConfig, 'simulation': SimulationConfig,
    'loop': LoopConfig, 'safety': SafetyConfig, 'input': InputConfig, 'output': OutputConfig,
}


@dataclass(frozen=True)
class Config:
    """The whole validated configuration: one typed, frozen snapshot of the table."""

    joints: Tuple[str, ...] = _p(['joint1', 'joint2'], 'controlled joints, in controller '
                                 'order (mapped by name)', read_only=True,
                                 nodes=LOOP_NODES + (GUARD,))
    control_period: float = _p(0.001, 'control period L (also the TDE delay)', 's',
                               lo=1e-5, hi=0.1, read_only=True)
    law: str = _p(DEFAULT_LAW, "control law (core/laws: the package's laws and those "
                  'installed through the tdectl_ros.laws entry points)', read_only=True,
                  choices_of=law_names)
    limits: LimitsConfig = field(default_factory=LimitsConfig)
    gains: Gains = field(default_factory=Gains)
    options: Options = field(default_factory=Options)
    anticipation: AnticipationConfig = field(default_factory=AnticipationConfig)
    reference: ReferenceConfig = field(default_factory=ReferenceConfig)
    disturbance: DisturbanceConfig = field(default_factory=DisturbanceConfig)
    plant: PlantConfig = field(default_factory=PlantConfig)
    simulation: SimulationConfig = field(default_factory=SimulationConfig)
    loop: LoopConfig = field(default_factory=LoopConfig)
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    input: InputConfig = field(default_factory=InputConfig)  # noqa: A003 (the ROS namespace)
    output: OutputConfig = field(default_factory=OutputConfig)
    #: The registered sections (:func:`register_section`), ``(name, section)`` pairs in
    #: registration order; read them as attributes (``cfg.guard``) or with :meth:`section`.
    node_sections: Tuple[Tuple[str, Any], ...] = field(
        default_factory=lambda: _default_node_sections(), repr=False)

    def __post_init__(self) -> None:
        reason = _first_failure(self)
        if reason is not None:
            raise ConfigError(reason)

    @overload
    def section(self, kind: str) -> Any: ...

    @overload
    def section(self, kind: Type[_S]) -> _S: ...

    def section(self, kind: Any) -> Any:
        """
        Return a registered section, by name (``'guard'``) or by class (typed).

        ``cfg.section(GuardConfig).timeout`` is what typed code writes;
        ``KeyError`` if there is no such section.
        """
        for key, value in self.node_sections:
            if key == kind or (isinstance(kind, type) and isinstance(value, kind)):
                return value
        raise KeyError(f'no section {kind!r}: the registered ones are '
                       f'{[k for k, _ in self.node_sections]}')

    if not TYPE_CHECKING:      # typed code reads a registered section through section()
        def __getattr__(self, name: str) -> Any:
            """Return the registered section ``name`` (``cfg.guard``, ``cfg.io``, ...)."""
            if name != 'node_sections':
                for key, value in self.__dict__.get('node_sections', ()):
                    if key == name:
                        return value
            raise AttributeError(f'{type(self).__name__!r} object has no attribute {name!r}')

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

_TOP_FIELDS = frozenset(f.name for f in fields(Config))


@dataclass(frozen=True)
class _Registered:
    cls: type
    after: str
    rules: Tuple['Rule', ...]


#: The sections registered from outside the core, by name, in registration order.
_REGISTERED: Dict[str, _Registered] = {}
_LOCK = threading.RLock()
_TABLE: Optional[Tuple[ParamSpec, ...]] = None
_LOADED = False
_BY_NAME: Dict[str, ParamSpec] = {}


def register_section(name: str, cls: type, *, after: str = '',
                     rules: Sequence['Rule'] = ()) -> None:
    """
    Add a section to the table: rows ``<name>.<field>`` from the dataclass ``cls``.

    For the sections only the nodes read (:mod:`tdectl_ros.ros.sections`).
    ``after`` places its rows after those of another section (default: at the
    end of the table); ``rules`` are checked after :data:`RULES`, in
    registration order.  Registering the same section again (a re-import) is a
    no-op; another class under a name in use is an error.
    """
    with _LOCK:
        known = _REGISTERED.get(name)
        if known is not None and known.cls.__qualname__ == cls.__qualname__:
            return
        if known is not None or name in _SECTIONS or name in _TOP_FIELDS:
            raise ConfigError(f'section {name!r}: a section of that name exists already')
        _REGISTERED[name] = _Registered(cls, after, tuple(rules))
        global _TABLE
        _TABLE = None


def _load_sections() -> None:
    """Import the modules that register sections (``tdectl_ros.TABLE_SECTIONS``), once."""
    global _LOADED
    if _LOADED:
        return
    with _LOCK:
        if _LOADED:
            return
        _LOADED = True
        import tdectl_ros
        for name in getattr(tdectl_ros, 'TABLE_SECTIONS', ()):
            import_module(name)


def _default_node_sections() -> Tuple[Tuple[str, Any], ...]:
    _load_sections()
    return tuple((name, reg.cls()) for name, reg in _REGISTERED.items())


def _table() -> Tuple[ParamSpec, ...]:
    global _TABLE
    _load_sections()
    table = _TABLE
    if table is not None:
        return table
    with _LOCK:
        order: List[Tuple[str, type]] = [(name, cls) for name, cls in _SECTIONS.items()]
        for name, reg in _REGISTERED.items():
            names = [n for n, _ in order]
            at = names.index(reg.after) + 1 if reg.after in names else len(order)
            order.insert(at, (name, reg.cls))
        out = [field_spec(f) for f in fields(Config)
               if f.name != 'node_sections' and f.name not in _SECTIONS]
        for name, cls in order:
            out.extend(section_specs(cls, name + '.'))
        table = tuple(out)
        _BY_NAME.clear()
        _BY_NAME.update({spec.name: spec for spec in table})
        _TABLE = table
        return table


def param_table() -> Tuple[ParamSpec, ...]:
    """All parameters, in declaration order (the registered sections included)."""
    return _table()


def node_params(node: str) -> Tuple[ParamSpec, ...]:
    """Return the parameters node ``node`` declares (one of :data:`NODES`)."""
    if node not in NODES:
        raise ConfigError(f'node: expected one of {list(NODES)}, got {node!r}')
    return tuple(s for s in _table() if node in s.nodes)


def _by_name() -> Mapping[str, ParamSpec]:
    _table()
    return _BY_NAME


def unknown_key_error(key: str, where: str = '') -> ConfigError:
    """Return the error for a key that is not in the table, with a suggestion."""
    close = difflib.get_close_matches(key, list(_by_name()), n=1)
    hint = f' (did you mean {close[0]!r}?)' if close else ''
    return ConfigError(f'{where}{key}: unknown parameter{hint}; the parameters are listed by '
                       '`tdectl params`')


def _build(params: Mapping[str, Any], source: str) -> Config:
    where = f'{source}: ' if source else ''
    by_name = _by_name()
    for key in params:
        if key not in by_name and not is_ros_owned(key):
            raise unknown_key_error(key, where)
    top: Dict[str, Any] = {}
    sections: Dict[str, Dict[str, Any]] = {k: {} for k in (*_SECTIONS, *_REGISTERED)}
    for name, value in params.items():
        spec = by_name.get(name)
        if spec is None:
            continue
        value = spec.coerce(value, where)
        if spec.section:
            sections[spec.section][name.split('.', 1)[1]] = value
        else:
            top[name] = value
    try:
        return Config(**top, **{k: _SECTIONS[k](**sections[k]) for k in _SECTIONS},
                      node_sections=tuple((k, reg.cls(**sections[k]))
                                          for k, reg in _REGISTERED.items()))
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
    for spec in _table():
        if spec.per_joint:
            value = spec.get(cfg)
            if len(value) != n:
                return (f'{spec.name}: expected {n} values (one per joint in '
                        f'{list(cfg.joints)}), got {len(value)}')
    return None


def law_is_registered(cfg: Config) -> Optional[str]:
    """Check that ``law`` names a law of the registry (the message names a broken plugin)."""
    try:
        get_law(cfg.law)
    except ConfigError as err:
        return str(err)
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


def options_the_law_reads(cfg: Config) -> Optional[str]:
    """Check that ``options.integration: euler`` is set only for a law that reads it."""
    if cfg.options.integration is Integration.EULER and cfg.law in law_names() and \
            'integration' not in get_law(cfg.law).options:
        return (f'options.integration: euler applies to the laws that read it (the TDE '
                f'backstepping laws), not to {cfg.law}')
    return None


def law_rules(cfg: Config) -> Optional[str]:
    """Check the law's own parameters and rules (its parameter class, :attr:`LawSpec.rules`)."""
    if cfg.law not in law_names():
        return None
    spec = get_law(cfg.law)
    try:
        spec.params(cfg)           # the law's own validation (e.g. 0 < mu < 1)
    except ConfigError as err:
        return str(err)
    for rule in spec.rules:
        reason = rule(cfg)
        if reason is not None:
            return reason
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


def gains_act_within_a_period(cfg: Config) -> Optional[str]:
    """
    Check that no gain makes the discrete law reverse within one control period.

    A first-order error dynamics ``e_dot = -K e`` sampled at ``L`` becomes
    ``e_{k+1} = (1 - K L) e_k``: for ``K L >= 1`` the error changes sign every
    period and the torque goes bang-bang between the limits (``K L > 2``:
    it diverges).  So every rate gain the law declares
    (:attr:`~tdectl_ros.core.laws.spec.LawSpec.rate_gains`) must satisfy
    ``K L < 1`` (order 1, 1/s), ``K L^2 < 1`` (order 2, 1/s^2); a torque gain
    that acts through the inertia the TDE laws assume is divided by ``Mbar``
    first (``K L / Mbar < 1``, ``K L^2 / Mbar < 1``).
    """
    if cfg.law not in law_names():
        return None
    L = cfg.control_period
    g = cfg.gains
    for rate in get_law(cfg.law).rate_gains:
        raw = getattr(g, rate.gain)
        raw = tuple(raw) if isinstance(raw, tuple) else (float(raw),) * cfg.n_joints
        scale = L ** rate.order
        bound = ('Mbar/' if rate.per_mbar else '1/') + \
            ('L' if rate.order == 1 else f'L^{rate.order}')
        for i, value in enumerate(raw):
            v = value / g.mbar[i] if rate.per_mbar else value
            if v * scale >= 1.0:
                limit = (g.mbar[i] if rate.per_mbar else 1.0) / scale
                return (f'gains.{rate.gain}[{i}]: expected a value below {bound} = {limit:.6g} '
                        f'for law {cfg.law} at L = {L:g} s, got {float(value):.6g}: with it '
                        'the error would reverse sign every period and the torque go '
                        'bang-bang between the limits')
    return None


#: The cross-field rules, checked in this order; the first failure is reported.
RULES: Tuple[Rule, ...] = (
    joints_named_once, one_value_per_joint, law_is_registered, limits_ordered,
    omni_locked_angles_are_three, two_link_has_two_joints, law_rules, options_the_law_reads,
    input_signs_are_unit, output_axes_are_a_signed_permutation, output_base_joints_distinct,
    gains_act_within_a_period,
)


def rules() -> Tuple[Rule, ...]:
    """Return every cross-field rule: :data:`RULES`, then the registered sections' own."""
    return RULES + tuple(r for reg in _REGISTERED.values() for r in reg.rules)


def _first_failure(cfg: Config) -> Optional[str]:
    for rule in rules():
        reason = rule(cfg)
        if reason is not None:
            return reason
    return None


# --------------------------------------------------------------------------- files

def load_params_file(path: Union[str, Path]) -> Dict[str, Any]:
    """
    Read a ROS 2 parameter file and return its flat parameters.

    All ``ros__parameters`` sections (any node key, any namespace depth) are
    merged in file order.  The file is read by :mod:`tdectl_ros.core.paramfile`:
    bounded in size, depth and values, scalars typed by ROS's own rule (so
    ``1.0e300`` is a number here as it is for the nodes).

    Raises
    ------
    ConfigError
        If the file is missing, too large, is not YAML, or holds no ``ros__parameters``.

    """
    from .paramfile import read_params_file

    flat: Dict[str, Any] = {}
    for section in read_params_file(path):
        flat.update(section.params)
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
