"""
The sections of the parameter table that only the nodes read, and their rules.

``io`` (the closed loop's topics), ``diagnostics``, ``sim`` (``sim_robot``),
``recorder``, ``player`` and ``guard`` (``command_guard``) configure the ROS
nodes and nothing in the core, so they live here, beside the nodes, and
register themselves with :func:`tdectl_ros.core.config.register_section`
when the package is imported: the core's one table, one loader and one set of
named rules then include them (``tdectl params`` lists every row).  This
module imports no ROS.  Typed access from node code: :func:`io_of`,
:func:`guard_of`, ...; ``cfg.guard`` works too.
"""

from dataclasses import dataclass
from typing import cast, Optional, Tuple

from tdectl_ros import wire
from tdectl_ros.core.config import Config, register_section
from tdectl_ros.core.modes import DeadmanMessage, FakeDriver, GuardMessage, PlantModel
from tdectl_ros.core.table import CONTROLLER, GUARD, param, PLAYER, RECORDER, SIM_ROBOT

__all__ = ['IoConfig', 'DiagnosticsConfig', 'SimConfig', 'RecorderConfig', 'PlayerConfig',
           'GuardConfig', 'io_of', 'diagnostics_of', 'sim_of', 'recorder_of', 'player_of',
           'guard_of']

_CTRL = (CONTROLLER,)
_SIM = (SIM_ROBOT,)
_p = param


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
class DiagnosticsConfig:
    """The /diagnostics output."""

    period: float = _p(1.0, 'period of the /diagnostics message', 's', lo=0.01, hi=60.0,
                       read_only=True, nodes=_CTRL + (GUARD,))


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
    allow_multiple_publishers: bool = _p(False, 'forward commands while more than one node '
                                         'publishes on guard.input_topic (else: the safe '
                                         'command and an error, as the controller does for '
                                         'joint states)', nodes=(GUARD,))
    deadman_topic: str = _p('', "deadman: force only while this topic's button is pressed and "
                            "fresh ('' = off; e.g. the stylus button of an Omni driver)",
                            nodes=(GUARD,))
    deadman_message: DeadmanMessage = _p(DeadmanMessage.BOOL, 'deadman: message type: '
                                         'std_msgs/Bool, sensor_msgs/Joy, or '
                                         'omni_msgs/OmniButtonEvent (omni_common drivers)',
                                         mode=DeadmanMessage, nodes=(GUARD,))
    deadman_button: int = _p(0, 'deadman: joy: index in buttons; omni_button: 0 grey, 1 white',
                             lo=0, hi=63, nodes=(GUARD,))
    deadman_timeout: float = _p(0.1, 'deadman: a press older than this (steady clock) is '
                                'released; 0 = no age limit, for drivers that publish buttons '
                                'only when they change (the deadman publisher must still be '
                                'there)', 's', lo=0.0, hi=10.0, nodes=(GUARD,))


# --------------------------------------------------------------------------- typed access

def io_of(cfg: Config) -> IoConfig:
    """Return the ``io`` section of ``cfg``."""
    return cast(IoConfig, cfg.section('io'))


def diagnostics_of(cfg: Config) -> DiagnosticsConfig:
    """Return the ``diagnostics`` section of ``cfg``."""
    return cast(DiagnosticsConfig, cfg.section('diagnostics'))


def sim_of(cfg: Config) -> SimConfig:
    """Return the ``sim`` section of ``cfg``."""
    return cast(SimConfig, cfg.section('sim'))


def recorder_of(cfg: Config) -> RecorderConfig:
    """Return the ``recorder`` section of ``cfg``."""
    return cast(RecorderConfig, cfg.section('recorder'))


def player_of(cfg: Config) -> PlayerConfig:
    """Return the ``player`` section of ``cfg``."""
    return cast(PlayerConfig, cfg.section('player'))


def guard_of(cfg: Config) -> GuardConfig:
    """Return the ``guard`` section of ``cfg``."""
    return cast(GuardConfig, cfg.section('guard'))


# --------------------------------------------------------------------------- rules

def fake_driver_needs_omni(cfg: Config) -> Optional[str]:
    """Check that the fake Omni driver simulates the Omni."""
    if sim_of(cfg).fake_driver is not FakeDriver.NONE and cfg.plant.model is not PlantModel.OMNI:
        return (f'sim.fake_driver: {sim_of(cfg).fake_driver} needs plant.model: omni, got '
                f'{cfg.plant.model.value!r}')
    if len(sim_of(cfg).fake_gimbal) != 3:
        return (f'sim.fake_gimbal: expected 3 angles (yaw, pitch, roll), got '
                f'{list(sim_of(cfg).fake_gimbal)}')
    return None


def guard_bounds_ordered(cfg: Config) -> Optional[str]:
    """Check that the guard's bounds hold ``effort_min < effort_max`` per joint."""
    for i, (lo, hi) in enumerate(zip(guard_of(cfg).effort_min, guard_of(cfg).effort_max)):
        if not lo < hi:
            return (f'guard.effort_min/effort_max: expected effort_min < effort_max for every '
                    f'joint, got [{lo}, {hi}] for joint {i}')
    return None


register_section('io', IoConfig, after='simulation')
register_section('diagnostics', DiagnosticsConfig, after='safety')
register_section('sim', SimConfig, rules=(fake_driver_needs_omni,))
register_section('recorder', RecorderConfig)
register_section('player', PlayerConfig)
register_section('guard', GuardConfig, rules=(guard_bounds_ordered,))
