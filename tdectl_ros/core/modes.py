"""
The string-valued modes of the parameter table, as Enums.

Each mode is a ``str`` Enum whose values are the strings written in parameter
files and ROS parameters, so ``Compensation('paper')`` parses a file value and
``Compensation.PAPER == 'paper'`` still holds for code that compares strings.
The parameter table takes its ``choices`` from these classes; nothing else
lists the allowed strings.
"""

from enum import Enum
from typing import Tuple, Type, TypeVar

__all__ = [
    'AuxSystem', 'Compensation', 'DeadmanMessage', 'DisturbanceType', 'FakeDriver',
    'ForceMessage', 'Friction',
    'GuardMessage',
    'Gravity', 'Integration', 'OmniParameterSet', 'OutputKind', 'PlantModel', 'ReferenceType',
    'StampSource', 'Trigger', 'UPrevSource', 'VelocitySource', 'choices', 'parse_mode',
]

E = TypeVar('E', bound='Mode')


class Mode(str, Enum):
    """Base of the mode Enums: a ``str`` whose ``str()`` is its value."""

    def __str__(self) -> str:
        """Return the value (what a parameter file holds)."""
        return str(self.value)


class Compensation(Mode):
    """Saturation-compensation term of Eq. (44)."""

    DERIVED = 'derived'   # sign and |lambda2| the Lyapunov steps need
    PAPER = 'paper'       # Eq. (44) as printed
    NONE = 'none'


class AuxSystem(Mode):
    """Auxiliary system (18) of the proposed law."""

    FULL = 'full'
    NO_NORM_TERM = 'no_norm_term'   # without |Mbar^-1|^2 |dtau|^2 (ref. [37] stand-in B1)
    OFF = 'off'


class VelocitySource(Mode):
    """Where a law takes the joint velocity from."""

    DIFFERENCE = 'difference'   # Eq. (8)
    MEASURED = 'measured'       # the JointState velocity


class Integration(Mode):
    """One-step solution of the stiff states of the TDE backstepping laws."""

    EXACT = 'exact'
    EULER = 'euler'


class UPrevSource(Mode):
    """The delayed torque u(t - L) of the TDE."""

    APPLIED = 'applied'       # the saturated command
    COMMANDED = 'commanded'   # before saturation: winds up (for demonstration)
    MEASURED = 'measured'     # the effort the robot reports


class ReferenceType(Mode):
    """Kind of desired trajectory."""

    SINUSOID = 'sinusoid'
    CONSTANT = 'constant'
    STEP = 'step'


class DisturbanceType(Mode):
    """External disturbance of the simulated plant."""

    PAPER_SIMULATION = 'paper_simulation'
    PAPER_SIMULATION_AS_PRINTED = 'paper_simulation_as_printed'
    PAPER_EXPERIMENT = 'paper_experiment'
    NONE = 'none'


class PlantModel(Mode):
    """Robot model of the simulated plant."""

    TWO_LINK = 'two_link'
    OMNI = 'omni'


class Gravity(Mode):
    """Gravity of Eq. (45)."""

    CORRECTED = 'corrected'
    AS_PRINTED = 'as_printed'


class Friction(Mode):
    """Friction of the two-link arm."""

    POSITION = 'position'   # 0.02 sin(q), as printed
    VELOCITY = 'velocity'   # 0.02 sin(qd)
    NONE = 'none'


class OmniParameterSet(Mode):
    """Inertial parameter set of the simulated Omni (core/omni.py)."""

    OMNI_SCALED = 'omni_scaled'
    PREMIUM_1_5 = 'premium_1_5'


class StampSource(Mode):
    """Time of a joint-state sample for the law."""

    AUTO = 'auto'         # the header stamp, unless the first sample is unstamped
    HEADER = 'header'
    RECEIVE = 'receive'   # the (steady-clock) receive time


class Trigger(Mode):
    """What starts a real-time control step."""

    TIMER = 'timer'     # a fixed-rate steady-clock timer at the control period
    SAMPLE = 'sample'   # each new joint state, rate-limited to the control period


class OutputKind(Mode):
    """Command message of the controller."""

    FLOAT64_ARRAY = 'float64_array'
    JOINT_STATE_EFFORT = 'joint_state_effort'
    CARTESIAN_FORCE = 'cartesian_force'


class ForceMessage(Mode):
    """Message type of the Cartesian force adapter."""

    WRENCH_STAMPED = 'wrench_stamped'
    VECTOR3 = 'vector3'


class GuardMessage(Mode):
    """Message the command guard forwards."""

    FLOAT64_ARRAY = 'float64_array'     # efforts (ros2_control), forwarded as they come
    VECTOR3 = 'vector3'                 # a Cartesian force, forwarded as it comes
    WRENCH_STAMPED = 'wrench_stamped'
    OMNI_FEEDBACK = 'omni_feedback'     # a Vector3 in, relayed into omni_msgs/OmniFeedback


class DeadmanMessage(Mode):
    """Message type of the command guard's deadman topic."""

    BOOL = 'bool'                       # std_msgs/Bool: data
    JOY = 'joy'                         # sensor_msgs/Joy: buttons[guard.deadman_button]
    OMNI_BUTTON = 'omni_button'         # omni_msgs/OmniButtonEvent: grey (0) / white (1)


class FakeDriver(Mode):
    """Driver the simulated robot imitates."""

    NONE = 'none'
    OMNI_COMMON = 'omni_common'


def choices(mode: Type[Mode]) -> Tuple[str, ...]:
    """Return the allowed strings of ``mode``, in declaration order."""
    return tuple(m.value for m in mode)


def parse_mode(mode: Type[E], value: object, name: str) -> E:
    """
    Return ``value`` as a member of ``mode``.

    Raises
    ------
    ConfigError
        Naming ``name`` and the allowed strings.

    """
    from .errors import ConfigError

    if isinstance(value, mode):
        return value
    try:
        return mode(value)
    except ValueError:
        raise ConfigError(f'{name}: expected one of {list(choices(mode))}, '
                          f'got {value!r}') from None
