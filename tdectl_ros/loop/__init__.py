"""
The ROS-free control loop between joint-state samples and published efforts.

:class:`ControlLoop` holds the law and every scheduling and safety rule (watchdog,
stamps, out-of-order and clock jumps, lock-step pairing, bumpless activation,
reset and gain changes); the controller node only converts messages and calls it.
"""

from .control_loop import (Action, ActionKind, ControlLoop, LoopSettings, LoopState, Sample,
                           SampleVerdict, Status)

__all__ = ['Action', 'ActionKind', 'ControlLoop', 'LoopSettings', 'LoopState', 'Sample',
           'SampleVerdict', 'Status']
