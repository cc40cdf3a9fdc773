"""
A planning thread (no ROS): the planner of tests and benchmarks, in this process.

The law's planning capability (:class:`~tdectl_ros.core.controller.Planning`)
hands out its requests; a :class:`PlannerWorker` computes each plan in its own
thread and offers it back (one reference assignment).  The law installs the
plan at the request's install step if it has arrived, and otherwise keeps the
plan in force and counts the request as late, so the loop's timing never
depends on the planner's.  A real-time node uses
:class:`~tdectl_ros.core.planning.process.PlannerProcess` instead (same
interface), because a thread of the control process shares its lock::

    planning.inline = False
    worker = PlannerWorker(planning.offer)
    worker.start()
    ...                                   # after each step:
    request = planning.take_request()
    if request is not None:
        worker.submit(request)
    ...
    worker.stop()

The worker holds at most one waiting request: a newer one replaces it (the
older could only be late).  A planner that raises is counted in
:attr:`failed` (its request then turns out late) and the thread goes on.

The planner is Python and holds the GIL between numpy calls; a control loop
in another thread of the same process can then be delayed by up to the
interpreter's switch interval (``sys.getswitchinterval()``, 5 ms by default).
A node at 1 kHz should lower it (e.g. ``sys.setswitchinterval(2e-4)``) or run
the planner in another process; BLAS threads should be limited
(``OPENBLAS_NUM_THREADS=1``) so that the solver does not compete with the
loop for cores.
"""

import threading
from typing import Any, Callable, Dict, Optional

from .planner import compute_plan, Plan, PlanRequest

__all__ = ['PlannerWorker']


class PlannerWorker:
    """
    Compute plans in a background thread.

    Parameters
    ----------
    deliver:
        Called from the worker thread with each finished plan (the law's
        ``offer``).
    solve:
        The planning function (default :func:`compute_plan`); injectable for
        tests.
    name:
        Thread name.

    """

    def __init__(self, deliver: Callable[[Plan], None],
                 solve: Callable[[PlanRequest], Plan] = compute_plan, *,
                 name: str = 'tdectl-planner'):
        self._deliver = deliver
        self._solve = solve
        self._name = name
        self._cond = threading.Condition()
        self._waiting: Optional[PlanRequest] = None
        self._busy = False
        self._stopping = False
        self._thread: Optional[threading.Thread] = None
        self.completed = 0
        self.failed = 0
        self.replaced = 0
        self.last_error: Optional[BaseException] = None

    def start(self) -> None:
        """Start the thread (once)."""
        if self._thread is not None:
            raise RuntimeError('PlannerWorker.start(): already started')
        self._thread = threading.Thread(target=self._run, name=self._name, daemon=True)
        self._thread.start()

    def submit(self, request: PlanRequest) -> None:
        """Queue ``request`` (replacing a request that has not started)."""
        with self._cond:
            if self._stopping:
                raise RuntimeError('PlannerWorker.submit(): the worker is stopped')
            if self._waiting is not None:
                self.replaced += 1
            self._waiting = request
            self._cond.notify_all()

    def wait_idle(self, timeout: Optional[float] = None) -> bool:
        """Block until no request waits or runs; return False on timeout."""
        with self._cond:
            return self._cond.wait_for(lambda: self._waiting is None and not self._busy,
                                       timeout)

    @property
    def busy(self) -> bool:
        """Return True while a plan is being computed."""
        with self._cond:
            return self._busy

    def status(self) -> Dict[str, Any]:
        """Return the worker's counters for diagnostics."""
        return {'planner': 'thread', 'planner_plans': self.completed,
                'planner_failed_plans': self.failed}

    def stop(self, timeout: Optional[float] = None) -> None:
        """Ask the thread to finish after the plan in progress, and join it."""
        with self._cond:
            self._stopping = True
            self._waiting = None
            self._cond.notify_all()
        if self._thread is not None:
            self._thread.join(timeout)

    def __enter__(self) -> 'PlannerWorker':
        """Start the worker."""
        self.start()
        return self

    def __exit__(self, *exc: Any) -> None:
        """Stop the worker."""
        self.stop()

    def _run(self) -> None:
        while True:
            with self._cond:
                self._cond.wait_for(lambda: self._waiting is not None or self._stopping)
                if self._stopping:
                    return
                request, self._waiting = self._waiting, None
                assert request is not None
                self._busy = True
            try:
                plan = self._solve(request)
            except Exception as err:  # a failed plan must not end the thread
                with self._cond:
                    self.failed += 1
                    self.last_error = err
                    self._busy = False
                    self._cond.notify_all()
                continue
            self._deliver(plan)
            with self._cond:
                self.completed += 1
                self._busy = False
                self._cond.notify_all()
