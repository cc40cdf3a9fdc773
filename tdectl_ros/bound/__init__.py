"""
The physical-limit bound of a configuration (``tdectl bound``).

The best tracking any controller can reach under the configured torque
limits, computed by optimal control with perfect knowledge of the plant, the
disturbance and the future reference: torques piecewise constant on a grid,
inside the limits, the plant integrated exactly as ``tdectl simulate`` does,
minimising the summed squared tracking error of all joints.  Method,
assumptions and why it is a lower bound: :mod:`tdectl_ros.bound.solver`.

CasADi (with its bundled IPOPT) is an optional dependency
(``pip install "tdectl_ros[bound]"``), imported only by the functions that
solve; importing this package, reading a summary file
(:func:`load_bound`) and comparing a run against it
(:func:`bound_ratio_table`) need numpy and PyYAML only.
"""

from ._casadi import CasadiMissingError
from .dynamics import OmniSymbolic, symbolic_model, SymbolicModel, TwoLinkSymbolic
from .result import BoundResult, SolverStatus
from .solver import bound_layout, BoundLayout, BoundSolver, compute_bound, SolverOptions
from .summary import (bound_ratio_table, BoundFileError, BoundSummary, load_bound, Window,
                      window_rmse, WINDOWS)

__all__ = [
    'BoundFileError', 'BoundLayout', 'BoundResult', 'BoundSolver', 'BoundSummary',
    'CasadiMissingError', 'OmniSymbolic', 'SolverOptions', 'SolverStatus',
    'SymbolicModel', 'TwoLinkSymbolic', 'WINDOWS', 'Window', 'bound_layout',
    'bound_ratio_table', 'compute_bound', 'load_bound', 'symbolic_model', 'window_rmse',
]
