"""
The planner of a real-time loop in a process of its own: plans never hold the loop's GIL.

A plan takes milliseconds of Python and numpy (8.5 ms on average, 29 ms at
worst on the paper case, measured in ``docs/benchmarks.md``); computed by a
thread of the control process it holds that process's interpreter lock, and
a 1 kHz loop then misses its periods.  :class:`PlannerProcess` runs
:func:`~.planner.compute_plan` in a child process (``python -m
tdectl_ros.core.planning.process``) instead:

* the control thread only hands a request over (:meth:`PlannerProcess.submit`:
  one assignment and a notify, microseconds); a sender thread pickles it and
  writes it to a pipe; a receiver thread reads each plan back and offers it
  to the law (one reference assignment).  Neither holds the lock for more
  than the unpickling of a few tens of kilobytes;
* the child is the same pure function on the same request (requests travel
  without their :class:`~.planner.PlannerConstants`, which the child rebuilds
  from the settings, bit for bit), so a plan from the child equals the
  inline one, and the law's rules stay: a plan is installed at its
  request's install step if it has arrived, else dropped and counted late;
* at most one request waits: a newer one replaces it (the older could only
  be late);
* the child runs at a lower priority (``nice`` +5) with one BLAS thread, so
  on a machine with as many cores as busy processes the control loop keeps
  the CPU and a plan is late rather than a period; with ``cpu`` it runs on
  that CPU alone (``loop.planner_cpu``: off the control thread's core);
* if the child dies (EOF on its pipe) or hangs (no answer to a request for
  ``hang_timeout`` seconds: it is then killed), the planner is *lost*: the
  ``on_lost`` callback runs once (the loop tells the law, which returns
  bumplessly to its reactive tracker, and the node logs it and shows it in
  ``/diagnostics``) and the loss is counted; the child is started again after
  ``restart_delay`` seconds, up to ``max_restarts`` times, and ``on_restored``
  runs once it is ready.

Protocol on the pipes: frames of an 8-byte little-endian length and a
pickle (protocol 5).  The child first sends the frame ``b'ready'``, then for
each request the pickle of ``(answer, wall seconds, CPU seconds)``: the plan
(or the text of its error) and what computing it cost the child.  A request
travels as ``(request, previous id, learned id)``: when its ``previous`` plan
is one this child made (the same object, delivered from it), the request goes
without it and the child takes it from the plans it keeps (:data:`KEPT_PLANS`;
the plan in force can be several late plans old); the pickling in the control
process, which holds its interpreter lock, is then the cells alone (measured:
194 us of which the previous plan 121, 85 kB).  Its ``learned`` plan (the
newest, when it came too late to be installed) goes only by id, and is left
out when the child lacks it (it only saves the child a fit).

Timing (:meth:`PlannerProcess.timing`): for each answered request, the
seconds from :meth:`~PlannerProcess.submit` to the answer's arrival, of which
the child computed ``wall`` (using ``cpu`` of CPU time: a ``wall`` well above
``cpu`` is a child waiting for a core) -- what tells a late plan's cause.
"""

from collections import deque
from dataclasses import replace
import os
import pickle
import struct
import subprocess
import sys
import threading
import time
from typing import Any, Callable, Deque, Dict, List, Optional, Tuple

import numpy as np

__all__ = ['PlannerProcess', 'main']

_HEADER = struct.Struct('<Q')
_READY = b'ready'
#: Priority of the planner child relative to the control process (``nice`` increment).
NICE = 5
#: The child's last plans it keeps, for requests that name their previous plan by id.
KEPT_PLANS = 16


def _write_frame(fd: int, payload: bytes) -> None:
    data = _HEADER.pack(len(payload)) + payload
    view = memoryview(data)
    while view:
        n = os.write(fd, view)
        view = view[n:]


def _read_exact(fd: int, size: int) -> Optional[bytes]:
    chunks = []
    left = size
    while left:
        chunk = os.read(fd, left)
        if not chunk:
            return None                       # EOF: the other end is gone
        chunks.append(chunk)
        left -= len(chunk)
    return b''.join(chunks)


def _read_frame(fd: int) -> Optional[bytes]:
    head = _read_exact(fd, _HEADER.size)
    if head is None:
        return None
    return _read_exact(fd, _HEADER.unpack(head)[0])


class PlannerProcess:
    """
    Compute plans in a child process and hand them back to the law.

    Parameters
    ----------
    deliver:
        Called (from the receiver thread) with each plan: the law's ``offer``.
    on_lost, on_restored:
        Called once when the child dies or hangs, and once when a restarted
        child is ready (the law's ``planner_lost`` / ``planner_restored``).
    hang_timeout:
        Seconds without an answer to a request after which the child counts as
        hung (it is killed).
    restart_delay, max_restarts:
        Seconds before a lost child is started again, and how often.
    python:
        Interpreter of the child (default: this one).

    Attributes
    ----------
    completed, failed, losses, restarts : int
        Plans received; plans that raised in the child (their requests turn
        out late); children lost (died or hung); children restarted.
    previous_by_id : int
        Requests sent with their previous plan named by id (the child had it).
    last_error : str
        Why the last child was lost ('' if none was).

    """

    def __init__(self, deliver: Callable[[Any], None], *,
                 on_lost: Optional[Callable[[], None]] = None,
                 on_restored: Optional[Callable[[], None]] = None,
                 hang_timeout: float = 2.0, restart_delay: float = 1.0, max_restarts: int = 3,
                 python: Optional[str] = None, cpu: Optional[int] = None):
        self._deliver = deliver
        self.cpu = cpu
        #: Where the child runs: ``'CPU n'``, or why the CPU ``cpu`` was refused (None: not set).
        self.placement: Optional[str] = None
        self._on_lost = on_lost
        self._on_restored = on_restored
        self.hang_timeout = float(hang_timeout)
        self.restart_delay = float(restart_delay)
        self.max_restarts = int(max_restarts)
        self._python = python or sys.executable
        self._cond = threading.Condition()
        self._waiting: Any = None
        self._waiting_since = 0.0
        self._in_flight_since: Optional[float] = None
        self._submitted: Deque[float] = deque()      # submit times of the requests sent
        self._delivered: Dict[int, Any] = {}          # the current child's last plans, by id
        self._timing: Deque[Tuple[float, float, float]] = deque(maxlen=10000)
        self._stopping = False
        self._proc: Optional[subprocess.Popen[bytes]] = None
        self._to_child: Optional[int] = None
        self._from_child: Optional[int] = None
        self._ready = False
        self._hung = False
        self._threads: List[threading.Thread] = []
        self.completed = 0
        self.previous_by_id = 0
        self.failed = 0
        self.losses = 0
        self.restarts = 0
        self.last_error = ''

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> None:
        """Start the child and the sender, receiver and watchdog threads (once)."""
        if self._threads:
            raise RuntimeError('PlannerProcess.start(): already started')
        self._spawn()
        for target, name in ((self._send_loop, 'tdectl-plan-send'),
                             (self._watch_loop, 'tdectl-plan-watch')):
            thread = threading.Thread(target=target, name=name, daemon=True)
            thread.start()
            self._threads.append(thread)

    def _spawn(self) -> None:
        req_r, req_w = os.pipe()
        plan_r, plan_w = os.pipe()
        env = dict(os.environ)
        for var in ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', 'MKL_NUM_THREADS'):
            env[var] = '1'
        env.setdefault('TDECTL_NUMBA', '0')     # the planner is numpy; skip numba's import
        from ..backend import child_cwd     # not in the child: it needs none of backend's imports
        cmd = [self._python, '-m', 'tdectl_ros.core.planning.process', str(req_r), str(plan_w)]
        proc = subprocess.Popen(cmd, pass_fds=(req_r, plan_w), env=env, cwd=child_cwd(),
                                stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                close_fds=True)
        os.close(req_r)
        os.close(plan_w)
        if self.cpu is not None:      # before the child's imports: microseconds after the fork
            try:
                os.sched_setaffinity(proc.pid, {self.cpu})
                self.placement = f'CPU {self.cpu}'
            except (OSError, ValueError, OverflowError) as err:
                self.placement = f'CPU {self.cpu} refused ({err})'
        with self._cond:
            self._proc = proc
            self._to_child = req_w
            self._from_child = plan_r
            self._ready = False
            self._in_flight_since = None
            self._submitted.clear()
            self._delivered = {}
        receiver = threading.Thread(target=self._receive_loop, args=(proc, plan_r),
                                    name='tdectl-plan-receive', daemon=True)
        receiver.start()

    def stop(self, timeout: float = 2.0) -> None:
        """Stop the threads and the child (its plans in progress are dropped)."""
        with self._cond:
            self._stopping = True
            self._waiting = None
            self._cond.notify_all()
            proc, fd = self._proc, self._to_child
            self._to_child = None
        if fd is not None:
            _close(fd)
        if proc is not None:
            try:
                proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=timeout)
        for thread in self._threads:
            thread.join(timeout)

    def __enter__(self) -> 'PlannerProcess':
        """Start the planner."""
        self.start()
        return self

    def __exit__(self, *exc: Any) -> None:
        """Stop the planner."""
        self.stop()

    @property
    def pid(self) -> Optional[int]:
        """Return the child's process id (``None`` when there is none)."""
        proc = self._proc
        return None if proc is None or proc.poll() is not None else proc.pid

    @property
    def ready(self) -> bool:
        """Whether a child is running and has said it is ready."""
        return self._ready

    def wait_idle(self, timeout: Optional[float] = None) -> bool:
        """Block until no request waits or is being planned; return False on timeout."""
        with self._cond:
            return self._cond.wait_for(
                lambda: self._waiting is None and self._in_flight_since is None, timeout)

    def wait_ready(self, timeout: Optional[float] = None) -> bool:
        """Block until a child is ready; return False on timeout."""
        with self._cond:
            return self._cond.wait_for(lambda: self._ready, timeout)

    def timing(self) -> np.ndarray:
        """
        Return ``(round trip, child wall, child CPU)`` seconds of the last answered requests.

        One row per answer (the last 10 000): from :meth:`submit` to the
        answer's arrival in this process, the child's wall time on the
        request and its CPU time.
        """
        with self._cond:
            rows = list(self._timing)
        return np.array(rows, dtype=float).reshape(-1, 3)

    def status(self) -> Dict[str, Any]:
        """Return the planner's state for diagnostics."""
        state = 'ready' if self._ready else ('starting' if self.pid is not None else 'lost')
        return {'planner': f'process ({state})', 'planner_plans': self.completed,
                'planner_failed_plans': self.failed, 'planner_losses': self.losses,
                'planner_restarts': self.restarts, 'planner_error': self.last_error}

    # ------------------------------------------------------------------ requests
    def submit(self, request: Any) -> None:
        """Queue ``request`` (replacing one not sent yet); returns at once."""
        with self._cond:
            if self._stopping:
                return
            self._waiting = request
            self._waiting_since = time.monotonic()
            self._cond.notify_all()

    def _send_loop(self) -> None:
        while True:
            with self._cond:
                self._cond.wait_for(lambda: self._stopping or (
                    self._waiting is not None and self._ready and self._to_child is not None))
                if self._stopping:
                    return
                request, self._waiting = self._waiting, None
                fd = self._to_child
                self._in_flight_since = time.monotonic()
                self._submitted.append(self._waiting_since)
                prev = request.previous
                known = prev is not None and self._delivered.get(prev.request_id) is prev
                learned_id = getattr(request.learned, 'request_id', None)
                if learned_id is not None and \
                        self._delivered.get(learned_id) is not request.learned:
                    learned_id = None
            # a plan the child has is named by id; a learned plan it lacks is left out
            # (it only saves the child a fit)
            if known:
                self.previous_by_id += 1
                message = (replace(request, constants=None, previous=None, learned=None),
                           prev.request_id, learned_id)
            else:
                message = (replace(request, constants=None, learned=None), None, learned_id)
            payload = pickle.dumps(message, protocol=5)
            try:
                assert fd is not None
                _write_frame(fd, payload)
            except OSError:       # the child is gone: the receiver reports it
                with self._cond:
                    self._in_flight_since = None
                    self._cond.notify_all()

    def _receive_loop(self, proc: Any, fd: int) -> None:
        try:
            first = _read_frame(fd)
            if first == _READY:
                with self._cond:
                    self._ready = True
                    self._cond.notify_all()
                if self.losses and self._on_restored is not None:
                    self._on_restored()
                while True:
                    data = _read_frame(fd)
                    if data is None:
                        break
                    answer, wall, cpu = pickle.loads(data)
                    failed = isinstance(answer, str)      # the plan failed: its text
                    if not failed:
                        with self._cond:
                            if proc is self._proc:
                                self._delivered[answer.request_id] = answer
                                while len(self._delivered) > KEPT_PLANS:
                                    del self._delivered[next(iter(self._delivered))]
                        self._deliver(answer)
                    arrived = time.monotonic()
                    with self._cond:
                        if self._submitted:
                            self._timing.append((arrived - self._submitted.popleft(), wall, cpu))
                        self._in_flight_since = None
                        if failed:
                            self.failed += 1
                            self.last_error = f'a plan failed: {answer}'
                        else:
                            self.completed += 1
                        self._cond.notify_all()
        finally:
            _close(fd)
        try:
            code = proc.wait(timeout=1.0)
        except subprocess.TimeoutExpired:
            proc.kill()
            code = proc.wait()
        why = (f'the planner process was killed by signal {-code}' if code < 0 else
               f'the planner process exited (code {code})')
        self._lost(proc, why)

    def _watch_loop(self) -> None:
        """Kill a hung child (alive, but no answer for ``hang_timeout``)."""
        period = min(0.1, self.hang_timeout / 4.0)
        while True:
            with self._cond:
                if self._cond.wait_for(lambda: self._stopping, timeout=period):
                    return
                since = self._in_flight_since
                proc = self._proc
            if since is not None and proc is not None and proc.poll() is None \
                    and time.monotonic() - since > self.hang_timeout:
                with self._cond:
                    self._hung = True
                proc.kill()

    def _lost(self, proc: Any, why: str) -> None:
        with self._cond:
            if self._stopping or proc is not self._proc:
                return
            self._ready = False
            self._in_flight_since = None
            fd, self._to_child = self._to_child, None
            self.losses += 1
            self.last_error = (f'the planner process answered no request for '
                               f'{self.hang_timeout:g} s: killed') if self._hung else why
            self._hung = False
        if fd is not None:
            _close(fd)
        if self._on_lost is not None:
            self._on_lost()
        if self.restarts >= self.max_restarts:
            return
        deadline = time.monotonic() + self.restart_delay
        with self._cond:
            if self._cond.wait_for(lambda: self._stopping,
                                   timeout=max(0.0, deadline - time.monotonic())):
                return
            self.restarts += 1
        self.last_error = self.last_error + ' (restarted)'
        self._spawn()


def _close(fd: int) -> None:
    try:
        os.close(fd)
    except OSError:
        pass


def main(argv: Optional[List[str]] = None) -> int:      # pragma: no cover - runs in the child
    """Serve plan requests on the pipes named by ``argv`` (the planner child)."""
    from .planner import compute_plan, PlannerConstants
    args = sys.argv[1:] if argv is None else argv
    req_fd, plan_fd = int(args[0]), int(args[1])
    try:
        os.nice(NICE)      # the control loop comes first
    except OSError:
        pass
    constants: Dict[Any, PlannerConstants] = {}
    plans: Dict[int, Any] = {}          # the last KEPT_PLANS plans made here, by id
    _write_frame(plan_fd, _READY)
    while True:
        data = _read_frame(req_fd)
        if data is None:
            return 0
        request, previous_id, learned_id = pickle.loads(data)
        wall, cpu = time.perf_counter(), time.process_time()
        try:
            c = constants.get(request.settings)
            if c is None:
                c = constants[request.settings] = PlannerConstants(request.settings)
            if previous_id is not None:
                request = replace(request, previous=plans[previous_id])
            if learned_id is not None:
                request = replace(request, learned=plans[learned_id])
            answer: Any = compute_plan(replace(request, constants=c))
            plans[answer.request_id] = answer
            while len(plans) > KEPT_PLANS:
                del plans[next(iter(plans))]
        except Exception as err:  # noqa: B902 - a failed plan is reported, the child goes on
            answer = f'{type(err).__name__}: {err}'
        cost = (time.perf_counter() - wall, time.process_time() - cpu)
        _write_frame(plan_fd, pickle.dumps((answer, *cost), protocol=5))


if __name__ == '__main__':      # pragma: no cover
    raise SystemExit(main())
