"""
The ROS-free control core of tdectl_ros (numpy only).

Robot models, references and disturbances, saturation, the proposed
controller and its baselines behind one interface, the fixed-step
closed-loop simulator (single and batched), metrics, the Lemma 1 checker and
the validated configuration.  Nothing here imports ROS.

Every law is one module of :mod:`tdectl_ros.core.laws` (its parameters, its
scalar kernel, its rules), run by a :class:`KernelController` on a backend
(``backend='auto'``, ``'numba'``, ``'python'``; see
:mod:`tdectl_ros.core.backend`); :func:`warm_up` prepares the compiled one
before a loop starts.  The numpy reference implementations the kernels are
tested against are in :mod:`tdectl_ros.core.oracle`.
"""

from .backend import BACKENDS, warm_up
from .build import build_controller, build_disturbance, build_model, build_reference
from .config import Config, load_config, load_params_file, node_params, param_table
from .controller import Controller, KernelController, Planning, StepResult
from .errors import ConfigError, CoreError, ShapeError
from .laws import all_laws, get_law, law_names, law_params, LawSpec
from .metrics import compute_metrics, format_table, Metrics
from .model import RobotModel, TwoLinkArm
from .saturation import TorqueLimits
from .simulate import Plant, SimResult, simulate, simulate_batch
from .stability import check_lemma1, Lemma1Report, workspace_grid
from ..wire import DIAGNOSTIC_SIGNALS

__all__ = [
    'BACKENDS', 'Config', 'ConfigError', 'Controller', 'CoreError', 'DIAGNOSTIC_SIGNALS',
    'KernelController', 'LawSpec', 'Lemma1Report', 'Planning', 'all_laws', 'law_names',
    'Metrics', 'Plant', 'RobotModel', 'ShapeError', 'SimResult', 'StepResult', 'TorqueLimits',
    'TwoLinkArm', 'build_controller', 'build_disturbance', 'build_model', 'build_reference',
    'check_lemma1', 'compute_metrics', 'format_table', 'get_law', 'law_params', 'load_config',
    'load_params_file', 'node_params', 'param_table', 'simulate', 'simulate_batch', 'warm_up',
    'workspace_grid',
]
