"""Construct core objects (model, reference, disturbance, controller) from a :class:`Config`."""

from typing import Any, Dict, Optional, Sequence

from .config import Config
from .controller import Controller, KernelController
from .errors import ConfigError
from .laws import get_law
from .laws.spec import stack_flat
from .model import RobotModel, TwoLinkArm
from .modes import DisturbanceType, PlantModel, ReferenceType
from .reference import (ConstantReference, Disturbance, NoDisturbance,
                        paper_experiment_disturbance, paper_simulation_disturbance, Reference,
                        SinusoidReference, StepReference)

__all__ = ['build_model', 'build_reference', 'build_disturbance', 'build_controller']


def build_model(cfg: Config) -> RobotModel:
    """Build the plant model named by ``plant.model``."""
    p = cfg.plant
    if p.model is PlantModel.TWO_LINK:
        return TwoLinkArm(m1=p.masses[0], m2=p.masses[1], r1=p.lengths[0], r2=p.lengths[1],
                          g=p.g, gravity_mode=p.gravity, friction_mode=p.friction,
                          friction_coeff=p.friction_coeff, joint_names=tuple(cfg.joints))
    if p.model is PlantModel.OMNI:
        try:
            from .omni import omni_model_from_config
        except ImportError as err:  # pragma: no cover
            raise ConfigError('plant.model: omni is not available in this build') from err
        return omni_model_from_config(cfg, {
            'omni.parameter_set': p.omni_parameter_set,
            'omni.inertia_scale': p.omni_inertia_scale,
            'omni.locked_angles': list(p.omni_locked_angles)})
    raise ConfigError(f'plant.model: unknown model {p.model!r}')  # pragma: no cover


def build_reference(cfg: Config) -> Reference:
    """Build the desired trajectory named by ``reference.type``."""
    r = cfg.reference
    if r.type is ReferenceType.SINUSOID:
        return SinusoidReference(r.offset, r.sin_amplitude, r.cos_amplitude, r.omega)
    if r.type is ReferenceType.CONSTANT:
        return ConstantReference(r.offset)
    return StepReference(r.offset, r.step_height, r.step_time)


def build_disturbance(cfg: Config) -> Disturbance:
    """Build the plant disturbance named by ``disturbance.type``."""
    d = cfg.disturbance
    n = cfg.n_joints
    if d.type is DisturbanceType.NONE:
        return NoDisturbance(n)
    if d.type is DisturbanceType.PAPER_EXPERIMENT:
        return paper_experiment_disturbance(n, scale=d.scale)
    if n != 2:
        raise ConfigError(f'disturbance.type: {d.type} is defined for 2 joints, got {n}')
    return paper_simulation_disturbance(
        as_printed=d.type is DisturbanceType.PAPER_SIMULATION_AS_PRINTED, scale=d.scale)


def build_controller(cfg: Config, *, reference: Optional[Reference] = None,
                     model: Optional[RobotModel] = None, batch: Optional[Sequence[Config]] = None,
                     backend: str = 'auto') -> Controller:
    """
    Build the controller of ``cfg.law``, not yet reset.

    With ``batch`` (a list of configs of the same law), the controller runs
    ``len(batch)`` closed loops at once with per-member gains; ``cfg`` is then
    only used for the law, limits and period.  ``backend`` selects the
    implementation (:mod:`tdectl_ros.core.backend`; ``controller.backend``
    tells which one runs).
    """
    spec = get_law(cfg.law)
    ref: Optional[Reference] = build_reference(cfg) if reference is None else reference
    limits = cfg.torque_limits
    if batch is None:
        params = spec.params(cfg)
        b = None
    else:
        if any(c.law != cfg.law for c in batch):
            raise ConfigError('law: every member of a batch must use the same law')
        params = (spec.stack or stack_flat)([spec.params(c) for c in batch])
        b = len(batch)
    kwargs: Dict[str, Any] = {}
    if spec.needs_model(cfg):
        kwargs['model'] = build_model(cfg) if model is None else model
    if spec.member_references and batch is not None:
        # a law that looks ahead along the reference needs each member's own
        kwargs['member_references'] = [build_reference(c) for c in batch]
        ref = None
    if spec.controller is not None:
        return spec.controller(spec, params, ref, limits, cfg.control_period, batch=b,
                               backend=backend, **kwargs)
    return KernelController(spec, params, ref, limits, cfg.control_period, batch=b,
                            backend=backend, model=kwargs.get('model'))
