"""
The numpy reference law of a configuration (the oracle of the kernel tests).

Mirrors :func:`tdectl_ros.core.build_controller` for the laws that run a kernel of
their own, with the numpy class of :mod:`tdectl_ros.core.oracle` in place of the
kernel.
"""

from tdectl_ros.core import build_model, build_reference, get_law
from tdectl_ros.core.oracle import BacksteppingTDE, ClassicTDC, ModelBackstepping, PDController

#: The numpy reference of every kernel law of the package.
ORACLES = {'proposed': BacksteppingTDE, 'tde_backstepping': BacksteppingTDE,
           'aux_backstepping': BacksteppingTDE, 'tdc': ClassicTDC, 'pd': PDController,
           'model_backstepping': ModelBackstepping}


def build_oracle(cfg, *, reference=None, model=None):
    """Return the numpy reference controller of ``cfg`` (not yet reset)."""
    spec = get_law(cfg.law)
    kwargs = {}
    if spec.needs_model(cfg):
        kwargs['model'] = build_model(cfg) if model is None else model
    ref = build_reference(cfg) if reference is None else reference
    return ORACLES[cfg.law](spec.params(cfg), ref, cfg.torque_limits, cfg.control_period,
                            **kwargs)
