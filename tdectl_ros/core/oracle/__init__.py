"""
The numpy reference implementations of the laws: the oracle the kernels are tested against.

No product path runs them (:mod:`.base` says why they are here).
"""

from .backstepping import BacksteppingTDE
from .base import OracleController
from .baselines import ClassicTDC, ModelBackstepping, PDController

__all__ = ['BacksteppingTDE', 'ClassicTDC', 'ModelBackstepping', 'OracleController',
           'PDController']
