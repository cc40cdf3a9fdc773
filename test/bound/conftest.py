"""Shared helpers of the bound tests: a double integrator and its CasADi side."""

from dataclasses import dataclass

import numpy as np
import pytest

from tdectl_ros.bound import SymbolicModel
from tdectl_ros.core import Config
from tdectl_ros.core.model import RobotModel


class DoubleIntegrator(RobotModel):
    """``diag(m) qdd = u + d``: no Coriolis, gravity or friction."""

    n_joints = 2

    def __init__(self, m):
        self.m = np.asarray(m, dtype=float)

    def mass_matrix(self, q):
        q = np.asarray(q, dtype=float)
        return np.broadcast_to(np.diag(self.m), q.shape[:-1] + (2, 2))

    def coriolis(self, q, qd):
        return np.zeros(np.shape(q)[:-1] + (2, 2))

    def gravity(self, q):
        return np.zeros_like(np.asarray(q, dtype=float))

    def friction(self, q, qd):
        return np.zeros_like(np.asarray(q, dtype=float))


@dataclass(frozen=True)
class DoubleIntegratorSymbolic(SymbolicModel):
    """CasADi side of :class:`DoubleIntegrator`; ``p = m``."""

    m: tuple

    n_joints = 2

    @property
    def structure(self):
        return ('double_integrator',)

    def parameters(self):
        return np.asarray(self.m, dtype=float)

    def forward_dynamics(self, ca, q, qd, u, d, p):
        return (u + d) / p


def make_double_integrator(m):
    """Return ``{'model': ..., 'symbolic': ...}`` of the double integrator ``diag(m) qdd = u``."""
    return {'model': DoubleIntegrator(m), 'symbolic': DoubleIntegratorSymbolic(tuple(m))}


def make_small_config(**params):
    """Return a 2-joint config at L = 10 ms, T = 1 s, from rest, no disturbance."""
    base = {'joints': ['a', 'b'], 'control_period': 0.01, 'disturbance.type': 'none',
            'simulation.duration': 1.0, 'simulation.q0': [0.0, 0.0],
            'simulation.qd0': [0.0, 0.0]}
    base.update(params)
    return Config.from_params(base)


@pytest.fixture
def double_integrator():
    """Return :func:`make_double_integrator`."""
    return make_double_integrator


@pytest.fixture
def small_config():
    """Return :func:`make_small_config`."""
    return make_small_config
