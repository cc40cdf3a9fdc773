"""
Why the paper's claims fail: evidence computed from the model and the runs.

* :func:`torque_demand`: the inverse-dynamics torque along the reference,
  with the disturbance; where it exceeds the limits no controller can track;
* :func:`lemma1_evidence`: the spectral radius of ``I - M(q)^-1 Mbar`` along
  the reference and over the workspace, for the paper's Mbar and an
  alternative (through :mod:`tdectl_ros.core.stability`);
* :func:`chatter_split`: how much of a run's torque variation happens where
  Lemma 1 fails;
* :func:`config_facts`: the numbers of the configurations the document
  quotes (stiffness of the auxiliary system, reference period and zeros, ...).

Every function is pure: configurations and arrays in, frozen results out.
"""

from dataclasses import dataclass
import math
from typing import Mapping, Sequence, Tuple

import numpy as np

from .paper import Case
from ..core import build_disturbance, build_model, build_reference, Config
from ..core.stability import check_lemma1, Lemma1Report, spectral_radius, workspace_grid

__all__ = ['TorqueDemand', 'torque_demand', 'Lemma1Case', 'Lemma1Evidence', 'lemma1_evidence',
           'ChatterSplit', 'chatter_split', 'ConfigFacts', 'config_facts', 'reference_period',
           'reference_zeros', 'theta_spans']


def reference_period(cfg: Config) -> float:
    """
    Return the period of a sinusoidal reference, s (the slowest joint's ``2 pi / omega``).

    Raises
    ------
    ValueError
        If the reference is not a sinusoid with positive frequencies.

    """
    omega = np.asarray(cfg.reference.omega, dtype=float)
    if cfg.reference.type != 'sinusoid' or not np.all(omega > 0.0):
        raise ValueError('reference: expected a sinusoid with omega > 0, got '
                         f'{cfg.reference.type} with omega {omega.tolist()}')
    return float(2.0 * math.pi / np.min(omega))


def reference_zeros(cfg: Config, period: float, *, tol: float = 1e-9) -> Tuple[float, ...]:
    """
    Return the sample times in one reference period where some ``yd_i`` is zero.

    The samples are those of a loop with control period ``period``
    (``t = k period``); "zero" is ``|yd_i| <= tol`` rad.  These are the
    samples at which the printed MAPE divides by zero.
    """
    span = reference_period(cfg)
    t = np.arange(int(round(span / period))) * period
    yd = build_reference(cfg).evaluate(t)[0]
    hit = np.any(np.abs(yd) <= tol, axis=-1)
    return tuple(float(v) for v in np.round(t[hit] / period) * period)


@dataclass(frozen=True)
class TorqueDemand:
    """
    The torque that makes the arm follow the reference exactly, over one reference period.

    ``u_id = M(yd) yd_ddot + C(yd, yd_dot) yd_dot + G(yd) + F(yd, yd_dot) - d(t)``.
    Per joint: the fraction of time above the upper / below the lower limit, the
    extremes, and the chattering index (total variation per second) of the
    clipped ideal torque, the smooth baseline of the torque classes.
    """

    t: np.ndarray                  # (K,), s
    u_id: np.ndarray               # (K, n), N m
    above: np.ndarray              # (n,), fraction of the time
    below: np.ndarray              # (n,)
    highest: np.ndarray            # (n,), N m
    lowest: np.ndarray             # (n,), N m
    chattering_ref: np.ndarray     # (n,), N m/s
    lower: np.ndarray              # (n,), N m
    upper: np.ndarray              # (n,), N m
    gravity: str


def torque_demand(cfg: Config, period: float) -> TorqueDemand:
    """Compute :class:`TorqueDemand` of ``cfg`` on the grid ``t = k period``."""
    model = build_model(cfg)
    dist = build_disturbance(cfg)
    t = np.arange(int(round(reference_period(cfg) / period))) * period
    yd, yd_dot, yd_ddot = build_reference(cfg).evaluate(t)
    u_id = model.inverse_dynamics(yd, yd_dot, yd_ddot, dist(t))
    lim = cfg.torque_limits
    lo, hi = np.asarray(lim.lower, dtype=float), np.asarray(lim.upper, dtype=float)
    clipped = np.clip(u_id, lo, hi)
    chat = np.abs(np.diff(clipped, axis=0)).sum(axis=0) / (t[-1] - t[0])
    return TorqueDemand(t, u_id, np.mean(u_id > hi, axis=0), np.mean(u_id < lo, axis=0),
                        u_id.max(axis=0), u_id.min(axis=0), chat, lo, hi,
                        str(cfg.plant.gravity))


@dataclass(frozen=True)
class Lemma1Case:
    """Lemma 1 for one Mbar: worst values along the reference and over the workspace."""

    mbar: Tuple[float, ...]
    trajectory: Lemma1Report
    workspace: Lemma1Report
    rho_t: np.ndarray              # (K,), spectral radius along the reference at t


@dataclass(frozen=True)
class Lemma1Evidence:
    """Lemma 1 for the paper's Mbar and for an alternative one."""

    t: np.ndarray                  # (K,), s: one period of the reference
    paper: Lemma1Case
    alternative: Lemma1Case


def lemma1_evidence(cfg: Config, mbar_alternative: Sequence[float], *, step: float,
                    grid_points: int) -> Lemma1Evidence:
    """
    Check Lemma 1 for ``cfg.gains.mbar`` and ``mbar_alternative``.

    Along the reference (one period sampled every ``step`` s, plus ``q(0)``)
    and over the workspace ``[-pi, pi]^n`` (``grid_points`` per joint).
    """
    model = build_model(cfg)
    t = np.arange(int(round(reference_period(cfg) / step))) * step
    yd = build_reference(cfg).evaluate(t)[0]
    q_traj = np.vstack([yd, np.asarray(cfg.simulation.q0, dtype=float)[None]])
    n = cfg.n_joints
    grid = workspace_grid([-math.pi] * n, [math.pi] * n, grid_points)

    def one(mbar: Sequence[float]) -> Lemma1Case:
        return Lemma1Case(tuple(float(m) for m in mbar), check_lemma1(model, mbar, q_traj),
                          check_lemma1(model, mbar, grid), spectral_radius(model, mbar, yd))
    return Lemma1Evidence(t, one(cfg.gains.mbar), one(mbar_alternative))


@dataclass(frozen=True)
class ChatterSplit:
    """
    A run's torque variation split by whether Lemma 1 holds at the reference.

    ``fraction`` is the fraction of samples with ``rho(I - M(yd)^-1 Mbar)``
    above the threshold; ``inside`` and ``outside`` are the per-joint total
    variation of the applied torque per second over consecutive samples that
    are both inside, or both outside, those samples, N m/s (NaN when none).
    """

    fraction: float
    inside: np.ndarray
    outside: np.ndarray


def chatter_split(t: np.ndarray, u: np.ndarray, rho: np.ndarray, threshold: float = 1.0
                  ) -> ChatterSplit:
    """Compute :class:`ChatterSplit` of the applied torque ``u`` ``(K, n)`` at times ``t``."""
    step = float(t[1] - t[0])
    bad = rho > threshold
    du = np.abs(np.diff(u, axis=0))

    def rate(mask: np.ndarray) -> np.ndarray:
        count = int(mask.sum())
        if not count:
            return np.full(u.shape[1], np.nan)
        return du[mask].sum(axis=0) / (count * step)
    return ChatterSplit(float(bad.mean()), rate(bad[:-1] & bad[1:]), rate(~bad[:-1] & ~bad[1:]))


def rho_along(cfg: Config, yd: np.ndarray) -> np.ndarray:
    """Return the spectral radius of ``I - M(yd)^-1 Mbar`` of ``cfg`` along ``yd`` ``(K, n)``."""
    return spectral_radius(build_model(cfg), cfg.gains.mbar, yd)


def theta_spans(theta: np.ndarray, cfg: Config) -> Tuple[np.ndarray, np.ndarray]:
    """
    Return the span of ``theta_hat`` ``(K, n)`` and its largest departure from pure leakage.

    Pure leakage is ``theta(0) (1 - L mu beta)^k``, what Eq. (37) gives when its
    saturation term is zero; both are per joint (NaN when ``theta`` has none).
    """
    if not np.any(np.isfinite(theta)):
        nan = np.full(theta.shape[-1], np.nan)
        return nan, nan
    span = np.nanmax(theta, axis=0) - np.nanmin(theta, axis=0)
    k = np.arange(theta.shape[0])[:, None]
    leak = 1.0 - cfg.control_period * cfg.gains.mu * cfg.gains.beta
    pure = np.asarray(cfg.gains.theta0, dtype=float)[None, :] * leak ** k
    return span, np.nanmax(np.abs(theta - pure), axis=0)


@dataclass(frozen=True)
class ConfigFacts:
    """
    The numbers of the shipped configurations that the document quotes.

    Attributes
    ----------
    paper_mbar, paper_j : tuple of float
        Mbar and J of the paper (case 1).
    k2 : mapping
        ``Case -> K2`` of each case (per joint).
    aux_rates : tuple of float
        ``p2 / Mbar_ii`` per joint, 1/s: the decay rate of lambda2 in Eq. (18)
        without its saturation term (which only adds to it).
    euler_limit : float
        ``2 / max(aux_rates)``, s: explicit Euler on lambda2 is stable only
        for a control period below it.
    reference_period : float
        s.
    reference_zeros : tuple of float
        Sample times in one reference period where ``yd`` is zero, on the grid
        of the main runs, s.
    zeros_on_coarse_grid : bool
        The same times are samples of the coarse grid too.
    friction, friction_coeff, gravity : str, float, str
        The plant's friction mode and coefficient, and its gravity mode.
    paper_compensation, integration : str
        The compensation and integration options of the paper configurations.
    q0, theta0 : tuple of float
        Initial position (rad) and initial adaptive bound.
    recommended_mbar, recommended_j : tuple of float
        Of ``recommended.yaml``.
    recommended_compensation, recommended_u_prev : str
        Of ``recommended.yaml``.
    recommended_period : float
        The control period ``recommended.yaml`` sets, s.

    """

    paper_mbar: Tuple[float, ...]
    paper_j: Tuple[float, ...]
    k2: Mapping[Case, Tuple[float, ...]]
    aux_rates: Tuple[float, ...]
    euler_limit: float
    reference_period: float
    reference_zeros: Tuple[float, ...]
    zeros_on_coarse_grid: bool
    friction: str
    friction_coeff: float
    gravity: str
    paper_compensation: str
    integration: str
    q0: Tuple[float, ...]
    theta0: Tuple[float, ...]
    recommended_mbar: Tuple[float, ...]
    recommended_j: Tuple[float, ...]
    recommended_compensation: str
    recommended_u_prev: str
    recommended_period: float


def _floats(values: Sequence[float]) -> Tuple[float, ...]:
    return tuple(float(v) for v in values)


def config_facts(cases: Mapping[Case, Config], recommended: Config, *, period: float,
                 coarse_period: float) -> ConfigFacts:
    """Collect :class:`ConfigFacts` from the case configurations and ``recommended.yaml``."""
    c1 = cases[Case.LARGER_GAIN]
    g = c1.gains
    rates = np.asarray(g.p2, dtype=float) / np.asarray(g.mbar, dtype=float)
    zeros = reference_zeros(c1, period)
    coarse = set(reference_zeros(c1, coarse_period))
    on_coarse = all(any(abs(z - c) <= 0.5 * period for c in coarse) for z in zeros)
    r = recommended
    return ConfigFacts(
        paper_mbar=_floats(g.mbar), paper_j=_floats(g.j),
        k2={case: _floats(cfg.gains.k2) for case, cfg in cases.items()},
        aux_rates=_floats(rates), euler_limit=float(2.0 / np.max(rates)),
        reference_period=reference_period(c1), reference_zeros=zeros,
        zeros_on_coarse_grid=bool(zeros) and on_coarse,
        friction=str(c1.plant.friction), friction_coeff=float(c1.plant.friction_coeff),
        gravity=str(c1.plant.gravity), paper_compensation=str(c1.options.compensation),
        integration=str(c1.options.integration), q0=_floats(c1.simulation.q0),
        theta0=_floats(g.theta0),
        recommended_mbar=_floats(r.gains.mbar), recommended_j=_floats(r.gains.j),
        recommended_compensation=str(r.options.compensation),
        recommended_u_prev=str(r.options.u_prev), recommended_period=float(r.control_period))
