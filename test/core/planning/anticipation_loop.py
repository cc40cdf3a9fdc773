"""A step-by-step closed loop of law ``anticipating`` whose plan requests a test handles."""

from pathlib import Path

import numpy as np

from tdectl_ros.core.build import build_controller, build_disturbance, build_model, build_reference
from tdectl_ros.core.simulate import Plant

CONFIG = Path(__file__).resolve().parents[3] / 'config' / 'anticipating.yaml'


class Loop:
    """
    The loop of ``core.simulate`` (same reset, plant, reported effort), one step per call.

    With ``inline=False`` the law queues its plan requests; :meth:`step` returns the
    request made at that step (if any) for the test to compute, delay or drop.
    """

    def __init__(self, cfg, *, inline=True):
        self.cfg = cfg
        self.L = cfg.control_period
        self.plant = Plant(build_model(cfg), cfg.torque_limits, build_disturbance(cfg), self.L,
                           cfg.simulation.substeps)
        self.ref = build_reference(cfg)
        self.law = build_controller(cfg)
        self.law.planning.inline = inline
        self.q = np.array(cfg.simulation.q0, dtype=float)
        self.qd = np.array(cfg.simulation.qd0, dtype=float)
        self.law.reset(0.0, self.q)
        self.applied = np.zeros(cfg.n_joints)
        self.k = 0
        self.results = []

    def step(self):
        """Advance one period; return the plan request the law made (or None)."""
        t = self.k * self.L
        yd, yd_dot, yd_ddot = self.ref.evaluate(t)
        res = self.law.step_arrays(t, self.q, None, yd, yd_dot, yd_ddot, self.applied)
        self.results.append(res)
        self.q, self.qd = self.plant.step(t, self.q, self.qd, res.u)
        self.applied = self.plant.limits.clip(res.u)
        self.k += 1
        return self.law.planning.take_request()

    @property
    def torques(self):
        """Return the applied torques so far, ``(K, n)``."""
        return np.array([r.u for r in self.results])
