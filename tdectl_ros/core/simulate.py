"""
Fixed-step closed-loop simulation (no ROS).

The controller runs every ``L`` seconds on the sampled position ``q_k`` and
holds its applied torque ``u_k`` over ``[kL, (k+1)L)`` (zero-order hold).  The
plant ``M qdd + C qd + G + F = sat(u) + d(t)`` is integrated with the classic
4th-order Runge-Kutta method, ``S`` substeps of ``h = L / S`` per period, the
disturbance evaluated at the stage times.  Everything depends only on the
configuration: no wall clock, no random state.

:func:`simulate_batch` runs ``B`` configurations of one law at once, with all
arrays of shape ``(B, n)`` (vectorised over the batch, one Python loop over
time), for gain sweeps and Monte Carlo studies.

Backends (:mod:`tdectl_ros.core.backend`): with ``'numba'`` the whole closed
loop (law, plant, disturbance; the reference evaluated on the time grid by
numpy) runs as one compiled kernel, single or batch; with ``'python'`` the
same kernel runs in CPython for a single run, and a batch steps the law's
kernels per member around the numpy plant (vectorised over the batch).  A
composed law (``anticipating``), a controller given by the caller (e.g. a
numpy reference law of :mod:`.oracle`) or a model or disturbance without a
kernel runs as a Python loop over time around the controller and the plant.
"""

import array
from dataclasses import dataclass, field, replace
import math
from typing import Any, Callable, cast, Dict, List, Optional, Sequence, Tuple, TYPE_CHECKING

import numpy as np

from . import kernels as K
from .backend import numba_kernels, python_kernels
from .build import build_controller, build_disturbance, build_model, build_reference
from .config import Config
from .controller import Controller, KernelController
from .engine import limits_vector, make_plant_engine
from .errors import ConfigError
from .model import RobotModel, TwoLinkArm
from .reference import Disturbance
from .saturation import TorqueLimits
from ..wire import DIAGNOSTIC_SIGNALS, KERNEL_SIGNALS

if TYPE_CHECKING:  # pragma: no cover
    from .metrics import Metrics

__all__ = ['Plant', 'SimResult', 'simulate', 'simulate_batch', 'substeps_for']

#: Largest RK4 step chosen automatically, s.  The plant's fastest motion has
#: time constants of tens of ms, so RK4 at 1 ms is accurate to ~1e-10 rad per
#: step (a test shows the energy error shrinking as h^4).
MAX_AUTO_STEP = 1e-3

#: What a run returns: ``q``, ``qd``, ``tau_cmd``, ``u``, ``saturated`` and the diagnostics.
_Outputs = Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                 Dict[str, np.ndarray]]


def substeps_for(period: float, requested: int = 0) -> int:
    """RK4 substeps per control period: ``requested`` or enough for ``h <= 1 ms``."""
    if requested > 0:
        return int(requested)
    return max(1, int(math.ceil(period / MAX_AUTO_STEP - 1e-9)))


class Plant:
    """
    A simulated robot: model, actuator saturation, disturbance and RK4.

    Used by :func:`simulate` and by the ``sim_robot`` node, so both integrate
    identically.  ``backend`` selects the implementation of :meth:`step` for
    a single robot (:mod:`tdectl_ros.core.backend`; :attr:`backend` tells
    which one runs); arrays ``(B, n)`` always take the numpy path.
    """

    def __init__(self, model: RobotModel, limits: TorqueLimits, disturbance: Disturbance,
                 period: float, substeps: int = 0, *, backend: str = 'auto'):
        self.model = model
        self.limits = limits
        self.disturbance = disturbance
        self.period = float(period)
        self.substeps = substeps_for(period, substeps)
        self._frac = np.arange(2 * self.substeps + 1) / (2 * self.substeps)
        #: The backend of :meth:`step` for one robot: ``'numba'``, ``'python'`` or ``'numpy'``.
        self.backend: str
        self.backend, self.engine = make_plant_engine(self, backend)

    def switch_backend(self, backend: str) -> None:
        """
        Integrate the following steps on ``backend`` (``'python'`` or ``'numba'``).

        Both run the same kernel (the same numbers); nothing changes for a plant
        whose model or disturbance has no kernel (it stays on numpy).
        """
        if self.engine is None or backend == self.backend:
            return
        self.backend, self.engine = make_plant_engine(self, backend)

    def stage_times(self, t: float) -> np.ndarray:
        """Return the times at which the disturbance is needed over ``[t, t + L]``."""
        return t + self.period * self._frac

    def step(self, t: float, q: np.ndarray, qd: np.ndarray, u: np.ndarray,
             d_stages: Optional[np.ndarray] = None) -> Tuple[np.ndarray, np.ndarray]:
        """
        Advance ``(q, qd)`` from ``t`` to ``t + L`` under the held torque ``u``.

        ``d_stages`` (shape ``(2S + 1, ..., n)``) are the disturbance values at
        :meth:`stage_times`; computed here when not given.  Returns new arrays.
        """
        if self.engine is not None and d_stages is None and np.ndim(q) == 1:
            return self.engine.step(t, q, qd, u)
        u = self.limits.clip(u)
        if d_stages is None:
            d_stages = self.disturbance(self.stage_times(t))
        h = self.period / self.substeps
        fd = self.model.forward_dynamics
        for s in range(self.substeps):
            d0, dm, d1 = d_stages[2 * s], d_stages[2 * s + 1], d_stages[2 * s + 2]
            k1q, k1v = qd, fd(q, qd, u, d0)
            k2q = qd + 0.5 * h * k1v
            k2v = fd(q + 0.5 * h * k1q, k2q, u, dm)
            k3q = qd + 0.5 * h * k2v
            k3v = fd(q + 0.5 * h * k2q, k3q, u, dm)
            k4q = qd + h * k3v
            k4v = fd(q + h * k3q, k4q, u, d1)
            q = q + (h / 6.0) * (k1q + 2.0 * k2q + 2.0 * k3q + k4q)
            qd = qd + (h / 6.0) * (k1v + 2.0 * k2v + 2.0 * k3v + k4v)
        return q, qd


@dataclass
class SimResult:
    """
    Time series of one closed loop (arrays ``(K, n)``) or a batch (``(K, B, n)``).

    Row ``k`` holds the sample at ``t_k = k L``: the position the controller
    measured, the true velocity, the reference, the commanded and the applied
    torque that was then held for one period.
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    tau_cmd: np.ndarray
    u: np.ndarray
    saturated: np.ndarray
    diagnostics: Dict[str, np.ndarray]
    joints: Tuple[str, ...]
    period: float
    law: str
    limits: TorqueLimits
    configs: List[Config] = field(default_factory=list)

    @property
    def yd(self) -> np.ndarray:
        """Desired position, rad."""
        return self.diagnostics['yd']

    @property
    def error(self) -> np.ndarray:
        """Tracking error ``q - yd``, rad."""
        return cast(np.ndarray, self.q - self.diagnostics['yd'])

    def member(self, b: int) -> 'SimResult':
        """Member ``b`` of a batch result as a single-run result."""
        if self.q.ndim != 3:
            raise ValueError('member() applies to batch results only')
        return replace(self, q=self.q[:, b], qd=self.qd[:, b], tau_cmd=self.tau_cmd[:, b],
                       u=self.u[:, b], saturated=self.saturated[:, b],
                       diagnostics={k: v[:, b] for k, v in self.diagnostics.items()},
                       configs=[self.configs[b]] if self.configs else [])

    def metrics(self, **kwargs: Any) -> 'Metrics':
        """Compute the per-joint metrics of this run (see ``core.metrics``)."""
        from .metrics import compute_metrics
        return compute_metrics(self.t, self.q, self.yd, self.u, self.tau_cmd,
                               limits=self.limits, **kwargs)


def _run(ctrl: Controller, plant: Plant, q0: np.ndarray, qd0: np.ndarray, steps: int,
         yd_grid: Tuple[np.ndarray, np.ndarray, np.ndarray],
         disturb: Callable[[int, float], Optional[np.ndarray]],
         progress: Optional[Callable[[int, int], None]]) -> _Outputs:
    L = ctrl.period
    shape = q0.shape
    out_q = np.empty((steps,) + shape)
    out_qd = np.empty_like(out_q)
    out_tau = np.empty_like(out_q)
    out_u = np.empty_like(out_q)
    out_sat = np.empty(out_q.shape, dtype=bool)
    diag = {k: np.empty_like(out_q) for k in DIAGNOSTIC_SIGNALS}
    yd_all, ydd_all, yddd_all = yd_grid
    q, qd = q0.copy(), qd0.copy()
    measured = ctrl.measured_velocity
    ctrl.reset(0.0, q, qd if measured else None)      # as the controller node does
    applied = np.zeros(shape)     # torque held over the last period, as a robot reports it
    every = max(1, steps // 100)
    for k in range(steps):
        t = k * L
        res = ctrl.step_arrays(t, q, qd if measured else None, yd_all[k], ydd_all[k],
                               yddd_all[k], applied)
        out_q[k], out_qd[k], out_tau[k], out_u[k], out_sat[k] = q, qd, res.tau_cmd, res.u, \
            res.saturated
        for name, value in res.diagnostics.items():
            diag[name][k] = value
        q, qd = plant.step(t, q, qd, res.u, disturb(k, t))
        applied = plant.limits.clip(res.u)
        if not np.any(np.isfinite(q)):
            # Every loop blew up (e.g. an unstable law): NaN from here on.  In a
            # batch, a member that diverges alone stays NaN; the others go on.
            for arr in (out_q, out_qd, out_tau, out_u, *diag.values()):
                arr[k + 1:] = np.nan
            out_sat[k + 1:] = False
            break
        if progress is not None and (k % every == 0 or k == steps - 1):
            progress(k + 1, steps)
    return out_q, out_qd, out_tau, out_u, out_sat, diag


def _chunks(steps: int, progress: Optional[Callable[[int, int], None]]) -> List[int]:
    """Step counts after which :func:`_run` reports progress (or just ``[steps]``)."""
    if progress is None:
        return [steps]
    every = max(1, steps // 100)
    return sorted({k + 1 for k in range(0, steps, every)} | {steps})


def _kernel_outputs(out_q: K.Vec, out_qd: K.Vec, out_o: K.Vec, out_sat: K.Vec,
                    lead: Tuple[int, ...], n: int) -> _Outputs:
    """Shape the flat outputs of a kernel loop as :func:`_run` returns them."""
    rows = np.asarray(out_o, dtype=float).reshape(lead + (K.NROWS, n))
    diag = {name: rows[..., K.ROW[name], :] for name in KERNEL_SIGNALS}
    nan = np.broadcast_to(np.float64(np.nan), lead + (n,))        # read-only, no memory
    diag.update({name: nan for name in DIAGNOSTIC_SIGNALS if name not in diag})
    return (np.asarray(out_q, dtype=float).reshape(lead + (n,)),
            np.asarray(out_qd, dtype=float).reshape(lead + (n,)),
            rows[..., K.R_TAU, :], rows[..., K.R_U, :],
            np.asarray(out_sat, dtype=bool).reshape(lead + (n,)), diag)


def _run_kernels(ctrl: KernelController, plant: Plant, q0: np.ndarray, qd0: np.ndarray,
                 steps: int, yd_grid: Tuple[np.ndarray, np.ndarray, np.ndarray],
                 progress: Optional[Callable[[int, int], None]]) -> _Outputs:
    """:func:`_run` of one robot as one kernel loop (``closed_loop``), same results."""
    eng, peng = ctrl.engine, plant.engine
    assert peng is not None
    n = q0.shape[-1]
    k: Any
    out_q: Any
    out_qd: Any
    out_o: Any
    out_sat: Any
    work: Any
    qs: Any
    vs: Any
    applied: Any
    measured = ctrl.measured_velocity
    ctrl.reset(0.0, q0, qd0 if measured else None)      # as the controller node does
    grids = [np.ascontiguousarray(g, dtype=float).ravel() for g in yd_grid]
    if ctrl.backend == 'numba':
        k = numba_kernels('simulate')
        out_q, out_qd = np.empty(steps * n), np.empty(steps * n)
        out_o = np.empty(steps * K.NROWS * n)
        out_sat = np.empty(steps * n, dtype=np.bool_)
        work = np.zeros(K.wsize(n))
        qs, vs, applied = q0.astype(float), qd0.astype(float), np.zeros(n)
    else:
        k = python_kernels()
        grids = [g.tolist() for g in grids]
        out_q = array.array('d', bytes(8 * steps * n))
        out_qd = array.array('d', bytes(8 * steps * n))
        out_o = array.array('d', bytes(8 * steps * K.NROWS * n))
        out_sat = array.array('b', bytes(steps * n))
        work = [0.0] * K.wsize(n)
        qs, vs, applied = q0.tolist(), qd0.tolist(), [0.0] * n
    start = 0
    for end in _chunks(steps, progress):
        done = k.closed_loop(eng.law, eng.P, eng.MP, eng.S, grids[0], grids[1], grids[2],
                             peng.MP, peng.LIM, peng.D, ctrl.period, plant.substeps,
                             int(measured), n, start, end, steps, out_q, out_qd, out_o, out_sat,
                             work, qs, vs, applied)
        if done < 0:                      # every loop blew up: NaN from there on
            break
        if progress is not None:
            progress(end, steps)
        start = end
    return _kernel_outputs(out_q, out_qd, out_o, out_sat, (steps,), n)


def _steps(cfg: Config, duration: Optional[float], lanes: int = 1) -> int:
    from .budget import check_memory, run_steps, SIM_BYTES_PER_JOINT_STEP
    T = cfg.simulation.duration if duration is None else float(duration)
    steps = run_steps(T, cfg.control_period, 'simulation.duration')
    # Every step of every lane is kept: refuse what cannot fit before allocating it.
    check_memory(steps * lanes * (cfg.n_joints * SIM_BYTES_PER_JOINT_STEP + 8),
                 f'simulating {T:g} s at L = {cfg.control_period:g} s ({steps:.3g} steps'
                 f'{f" x {lanes} runs" if lanes > 1 else ""})',
                 'shorten the duration or lengthen the control period')
    if steps < 3:
        raise ConfigError(f'simulation.duration: expected at least 3 control periods, got '
                          f'{T} s at L = {cfg.control_period} s')
    return steps


def simulate(cfg: Config, *, duration: Optional[float] = None,
             controller: Optional[Controller] = None, model: Optional[RobotModel] = None,
             progress: Optional[Callable[[int, int], None]] = None,
             backend: str = 'auto') -> SimResult:
    """
    Run one closed loop of ``cfg`` offline.

    Parameters
    ----------
    cfg:
        The configuration (plant, law, gains, reference, disturbance, initial state).
    duration:
        Overrides ``simulation.duration`` (s).
    controller:
        A ready controller to use instead of the one ``cfg`` describes.
    model:
        A plant model to use instead of the one ``cfg.plant`` describes (it is
        also the nominal model of the model-based laws).
    progress:
        Called as ``progress(done, total)`` about 100 times.
    backend:
        ``'auto'``, ``'numba'`` or ``'python'`` for the controller built here
        (module docstring); a given ``controller`` keeps its own.  The plant
        runs on the controller's backend when its model and disturbance have
        kernels (and numpy for a numpy reference controller), else on numpy.

    """
    steps = _steps(cfg, duration)
    model = build_model(cfg) if model is None else model
    ref = build_reference(cfg)
    ctrl = build_controller(cfg, reference=ref, model=model, backend=backend) \
        if controller is None else controller
    dist = build_disturbance(cfg)
    plant = Plant(model, cfg.torque_limits, dist, cfg.control_period, cfg.simulation.substeps,
                  backend=ctrl.backend if ctrl.backend in ('numba', 'python') else 'numpy')
    t = np.arange(steps) * cfg.control_period
    yd_grid = ref.evaluate(t)

    def disturb(k: int, tk: float) -> Optional[np.ndarray]:
        return None

    q0 = np.asarray(cfg.simulation.q0, dtype=float)
    qd0 = np.asarray(cfg.simulation.qd0, dtype=float)
    if isinstance(ctrl, KernelController) and ctrl.batch is None and plant.engine is not None \
            and ctrl.backend == plant.backend:
        q, qd, tau, u, sat, diag = _run_kernels(ctrl, plant, q0, qd0, steps, yd_grid, progress)
    else:
        q, qd, tau, u, sat, diag = _run(ctrl, plant, q0, qd0, steps, yd_grid, disturb,
                                        progress)
    return SimResult(t, q, qd, tau, u, sat, diag, tuple(cfg.joints), cfg.control_period,
                     cfg.law, cfg.torque_limits, [cfg])


def _batched_model(configs: Sequence[Config]) -> RobotModel:
    models = [build_model(c) for c in configs]
    first = models[0]
    if not all(type(m) is type(first) for m in models):
        raise ConfigError('plant.model: every member of a batch must use the same model')
    if all(m == first for m in models):
        return first
    if not isinstance(first, TwoLinkArm):
        raise ConfigError('plant: per-member plant parameters are supported for two_link only')
    modes = {(m.gravity_mode, m.friction_mode) for m in models}  # type: ignore[attr-defined]
    if len(modes) != 1:
        raise ConfigError('plant.gravity/plant.friction: must be equal across a batch')
    arrays = {name: np.array([getattr(m, name) for m in models])
              for name in ('m1', 'm2', 'r1', 'r2', 'g', 'friction_coeff')}
    return replace(first, **arrays)  # type: ignore[arg-type]


def _run_batch_kernels(ctrl: KernelController, model_p: np.ndarray, limits: TorqueLimits,
                       dists: List[np.ndarray], substeps: int, q0: np.ndarray,
                       qd0: np.ndarray, steps: int,
                       yd_grid: Tuple[np.ndarray, np.ndarray, np.ndarray],
                       progress: Optional[Callable[[int, int], None]]) -> _Outputs:
    """:func:`_run` of a batch as one compiled loop (``batch_loop``), same results."""
    eng = ctrl.engine
    nb, n = q0.shape
    measured = ctrl.measured_velocity
    ctrl.reset(0.0, q0, qd0 if measured else None)
    grids = [np.ascontiguousarray(g, dtype=float).ravel() for g in yd_grid]
    dist = np.zeros((nb, max(len(d) for d in dists)))
    for b, d in enumerate(dists):
        dist[b, :len(d)] = d
    out_q, out_qd = np.empty(steps * nb * n), np.empty(steps * nb * n)
    out_o = np.empty(steps * nb * K.NROWS * n)
    out_sat = np.empty(steps * nb * n, dtype=np.bool_)
    work = np.zeros((nb, K.wsize(n)))
    qs, vs, applied = q0.copy(), qd0.copy(), np.zeros((nb, n))
    k = numba_kernels('batch')
    start = 0
    for end in _chunks(steps, progress):
        done = k.batch_loop(eng.law, eng.P, eng.MP, eng.S, grids[0], grids[1], grids[2],
                            np.ascontiguousarray(model_p), limits_vector(limits), dist,
                            ctrl.period, substeps, int(measured), n, nb, start, end, steps,
                            out_q, out_qd, out_o, out_sat, work, qs, vs, applied)
        if done < 0:
            break
        if progress is not None:
            progress(end, steps)
        start = end
    return _kernel_outputs(out_q, out_qd, out_o, out_sat, (steps, nb), n)


def simulate_batch(configs: Sequence[Config], *, duration: Optional[float] = None,
                   progress: Optional[Callable[[int, int], None]] = None,
                   backend: str = 'auto') -> SimResult:
    """
    Run ``B = len(configs)`` closed loops at once (arrays ``(K, B, n)``).

    The members must share the law, the joints, the control period, the
    duration, the limits, the string/boolean options and the plant's gravity
    and friction modes; gains, plant masses and lengths, references,
    disturbances and initial states may differ.  ``backend``: ``'auto'``
    (numba when installed, else python), ``'numba'`` or ``'python'``.
    """
    if not configs:
        raise ConfigError('simulate_batch: expected at least one configuration')
    cfg = configs[0]
    for c in configs[1:]:
        for name in ('law', 'joints', 'control_period', 'limits'):
            if getattr(c, name) != getattr(cfg, name):
                raise ConfigError(f'{name}: must be equal across a batch, got '
                                  f'{getattr(c, name)!r} and {getattr(cfg, name)!r}')
        if c.simulation.substeps != cfg.simulation.substeps:
            raise ConfigError('simulation.substeps: must be equal across a batch')
    if duration is None and len({c.simulation.duration for c in configs}) != 1:
        raise ConfigError('simulation.duration: must be equal across a batch')
    steps = _steps(cfg, duration, len(configs))
    model = _batched_model(configs)
    t = np.arange(steps) * cfg.control_period
    refs = [build_reference(c) for c in configs]
    uniq_refs = list(dict.fromkeys(refs))
    ref_grids = [r.evaluate(t) for r in uniq_refs]
    idx = np.array([uniq_refs.index(r) for r in refs])
    yd_grid = tuple(np.stack([g[i] for g in ref_grids], axis=0)[idx].transpose(1, 0, 2)
                    for i in range(3))
    dists = [build_disturbance(c) for c in configs]
    q0 = np.array([c.simulation.q0 for c in configs], dtype=float)
    qd0 = np.array([c.simulation.qd0 for c in configs], dtype=float)
    model_p = model.kernel_vector(len(configs))
    dist_p = [d.kernel_vector() for d in dists]
    ctrl = build_controller(cfg, reference=None, model=model, batch=configs, backend=backend)
    if isinstance(ctrl, KernelController) and ctrl.backend == 'numba' and model_p is not None \
            and all(d is not None for d in dist_p):
        q, qd, tau, u, sat, diag = _run_batch_kernels(
            ctrl, model_p, cfg.torque_limits, [d for d in dist_p if d is not None],
            substeps_for(cfg.control_period, cfg.simulation.substeps), q0, qd0, steps, yd_grid,
            progress)
        return SimResult(t, q, qd, tau, u, sat, diag, tuple(cfg.joints), cfg.control_period,
                         cfg.law, cfg.torque_limits, list(configs))
    uniq_d = list(dict.fromkeys(dists))
    d_idx = np.array([uniq_d.index(d) for d in dists])
    plant = Plant(model, cfg.torque_limits, uniq_d[0], cfg.control_period,
                  cfg.simulation.substeps, backend='numpy')

    def disturb(k: int, tk: float) -> Optional[np.ndarray]:
        times = plant.stage_times(tk)
        vals = np.stack([d(times) for d in uniq_d], axis=0)   # (U, 2S+1, n)
        return cast(np.ndarray, vals[d_idx].transpose(1, 0, 2))   # (2S+1, B, n)

    q, qd, tau, u, sat, diag = _run(ctrl, plant, q0, qd0, steps, yd_grid, disturb, progress)
    return SimResult(t, q, qd, tau, u, sat, diag, tuple(cfg.joints), cfg.control_period,
                     cfg.law, cfg.torque_limits, list(configs))
