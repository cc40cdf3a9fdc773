"""
The numpy reference implementations of the laws: the oracle of the kernel tests.

Each class here is the array code of one law (``(n,)`` for one robot, ``(B, n)``
for a batch), written from the paper's equations as directly as numpy allows.
The product runs every law as its scalar kernel (:mod:`tdectl_ros.core.laws`);
these classes are not a second product path: ``test/core/test_kernels.py``
checks that every kernel agrees with them to 1e-12 per step, and
``bench/bench_core.py`` times them beside the kernels.  They implement the
same :class:`~tdectl_ros.core.controller.Controller` interface, so
``simulate(cfg, controller=...)`` runs one of them too.
"""

from abc import abstractmethod
import copy
from typing import Any, cast, Dict, Optional

import numpy as np

from ..controller import Controller, StepResult
from ..errors import ConfigError
from ..reference import Reference
from ..saturation import TorqueLimits
from ...wire import DIAGNOSTIC_SIGNALS

__all__ = ['OracleController', 'tansig']


def tansig(x: np.ndarray) -> np.ndarray:
    """Eq. (43): ``2 / (1 + exp(-2x)) - 1``, which equals ``tanh(x)``."""
    return cast(np.ndarray, np.tanh(x))


class OracleController(Controller):
    """
    Base class of the numpy reference laws (arrays ``(n,)`` or ``(B, n)``).

    The state is a dataclass of the law (:attr:`state`, the live object);
    :meth:`snapshot` returns a deep copy.
    """

    backend = 'numpy'

    def __init__(self, params: Any, reference: Optional[Reference], limits: TorqueLimits,
                 period: float, *, batch: Optional[int] = None):
        super().__init__(params, reference, limits, period, batch=batch)
        self.state: Any = None
        self._check_params(params)

    def _check_params(self, params: Any) -> None:
        """Check the parameters against the state shape (a law may derive constants too)."""
        self._check_shapes(params)

    def set_params(self, params: Any) -> None:
        """Swap in new parameters of the same law, keeping the state."""
        if type(params) is not type(self.params):
            raise ConfigError(f'expected {type(self.params).__name__}, '
                              f'got {type(params).__name__}')
        self._check_params(params)
        self.params = params

    def reset(self, t: float, q: Any, qd: Any = None, u_prev: Any = None) -> None:
        """Re-initialise the state from a measurement (see :meth:`Controller.reset`)."""
        q, qd, u_prev = self._vectors(q, qd, u_prev)
        self.state = self._initial_state(float(t), q, qd, u_prev)

    @abstractmethod
    def _initial_state(self, t: float, q: np.ndarray, qd: np.ndarray,
                       u_prev: np.ndarray) -> Any:
        """Build the law's state dataclass."""

    @property
    def ready(self) -> bool:
        """Whether the law has been reset."""
        return self.state is not None

    @property
    def measured_velocity(self) -> bool:
        """Whether the law takes the measured velocity."""
        return str(self.params.velocity_source) == 'measured'

    def snapshot(self) -> Any:
        """Deep copy of the current state (for inspection and tests)."""
        return copy.deepcopy(self.state)

    def _result(self, tau: np.ndarray, u: np.ndarray,
                diag: Dict[str, np.ndarray]) -> StepResult:
        if len(diag) < len(DIAGNOSTIC_SIGNALS):
            nan = np.full(u.shape, np.nan)
            diag = {k: diag.get(k, nan) for k in DIAGNOSTIC_SIGNALS}
        return StepResult(tau, u, self.limits.saturated(tau), diag)
