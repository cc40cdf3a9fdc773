"""
Planning of a feasible reference for law ``anticipating`` (no ROS).

* :mod:`.boxqp`: bound-constrained strictly convex QP solver;
* :mod:`.demand`: the learned torque-demand model (regression on measured
  accelerations and a Fourier series in the reference period);
* :mod:`.planner`: the plan request/plan data and the pure planning function;
* :mod:`.worker`: a thread that computes plans for a real-time loop.
"""

from .planner import compute_plan, Plan, PlannerSettings, PlanRequest
from .worker import PlannerWorker

__all__ = ['compute_plan', 'Plan', 'PlannerSettings', 'PlanRequest', 'PlannerWorker']
