"""
Seeded variations of one configuration: perturbed plants, disturbances, references, limits.

``tdectl tune --perturb SPEC`` scores each candidate on plants drawn this way,
``tdectl study --vary SPEC`` draws its Monte-Carlo configurations this way.

Spec syntax
-----------
A comma-separated list of items ``NAME[=SCALE[:LEVELS]]``; each named quantity
is multiplied, per draw, by a factor ``1 + SCALE * u`` with ``u ~ U(-1, 1)``
(so ``masses=0.2`` is +-20 %):

==============  =============================================  ==============
name            what is multiplied                             default SCALE
==============  =============================================  ==============
``masses``      ``plant.masses`` (one factor per link)          0.2
``lengths``     ``plant.lengths`` (one factor per link)         0.2
``disturbance`` ``disturbance.scale``                           0.5
``amplitude``   ``reference.sin_amplitude``, ``cos_amplitude``  0.2
                and ``step_height`` (one factor, all joints)
``frequency``   ``reference.omega`` (one factor, all joints)     0.2
``limits``      ``limits.effort_min`` and ``effort_max``        0.1, 3 levels
                (one factor, all joints)
==============  =============================================  ==============

``plant`` stands for ``masses,lengths``, ``reference`` for
``amplitude,frequency``, ``all`` for every name, ``none`` for no variation.
A later item overrides an earlier one (``all,limits=0`` varies everything
but the limits).  The limits factor takes only ``LEVELS`` evenly spaced values
in ``[1 - SCALE, 1 + SCALE]`` (default 3: 0.9, 1.0, 1.1): the batch simulator
runs members of one batch with equal limits, so continuous limit factors would
make every draw a batch of its own.

Every draw takes the same uniform numbers from the generator whatever the spec
(masses, lengths, disturbance, amplitude, frequency, limits, in that order),
so two specs with the same seed share the draws of the quantities both vary.
"""

from dataclasses import dataclass
import math
from typing import Any, Dict, List, Mapping, Sequence, Tuple

import numpy as np

from ..core.config import Config
from ..core.errors import ConfigError
from ..core.modes import PlantModel

__all__ = ['NAMES', 'DEFAULT_SCALES', 'Variation', 'VarySpec', 'Draw', 'parse_vary',
           'draw_variations', 'apply_factors']

#: The quantities a spec can vary, in the order their numbers are drawn.
NAMES = ('masses', 'lengths', 'disturbance', 'amplitude', 'frequency', 'limits')

#: Scale of each quantity when the spec names it without one.
DEFAULT_SCALES: Mapping[str, float] = {'masses': 0.2, 'lengths': 0.2, 'disturbance': 0.5,
                                       'amplitude': 0.2, 'frequency': 0.2, 'limits': 0.1}
#: Default number of limit levels.
DEFAULT_LIMIT_LEVELS = 3

_GROUPS: Mapping[str, Tuple[str, ...]] = {'plant': ('masses', 'lengths'),
                                          'reference': ('amplitude', 'frequency'),
                                          'all': NAMES, 'none': ()}


@dataclass(frozen=True)
class Variation:
    """One varied quantity: factor ``1 + scale * u``, ``u ~ U(-1, 1)`` (``levels``: limits)."""

    name: str
    scale: float
    levels: int = 0

    def text(self) -> str:
        """Return the range of the factor, e.g. ``masses x U(0.8, 1.2)``."""
        lo, hi = 1.0 - self.scale, 1.0 + self.scale
        if self.name == 'limits' and self.levels:
            values = ', '.join(f'{v:g}' for v in self.factors_of_levels())
            return f'limits x one of ({values})'
        return f'{self.name} x U({lo:g}, {hi:g})'

    def factors_of_levels(self) -> Tuple[float, ...]:
        """Return the factors the ``limits`` levels take."""
        if self.levels <= 1:
            return (1.0,)
        return tuple(1.0 + self.scale * (-1.0 + 2.0 * i / (self.levels - 1))
                     for i in range(self.levels))


@dataclass(frozen=True)
class VarySpec:
    """A parsed spec: the varied quantities, by name (the others stay nominal)."""

    items: Tuple[Variation, ...]

    def get(self, name: str) -> Variation:
        """Return the variation of ``name`` (scale 0 when the spec does not vary it)."""
        for item in self.items:
            if item.name == name:
                return item
        return Variation(name, 0.0)

    def text(self) -> str:
        """Return the spec in words (``masses x U(0.8, 1.2), ...``), or ``no variation``."""
        active = [v.text() for v in self.items if v.scale > 0.0]
        return ', '.join(active) if active else 'no variation'

    def canonical(self) -> str:
        """Return the spec in its own syntax, every scale explicit."""
        parts = []
        for v in self.items:
            if v.scale > 0.0:
                parts.append(f'{v.name}={v.scale:g}' + (f':{v.levels}' if v.levels else ''))
        return ','.join(parts) or 'none'


def parse_vary(spec: str) -> VarySpec:
    """
    Parse a spec (module docstring).

    Raises
    ------
    ConfigError
        For an unknown name, a scale outside ``[0, 1)`` (a factor must stay
        positive), levels on another quantity than ``limits``, or levels < 1.

    """
    scales: Dict[str, Variation] = {}
    for raw in spec.split(','):
        item = raw.strip()
        if not item:
            continue
        name, _, value = item.partition('=')
        name = name.strip()
        if name not in NAMES and name not in _GROUPS:
            raise ConfigError(f'vary: expected names among {list(NAMES) + list(_GROUPS)}, '
                              f'got {name!r} in {spec!r}')
        scale_text, _, levels_text = value.partition(':')
        members = _GROUPS.get(name, (name,))
        for member in members:
            scale = DEFAULT_SCALES[member] if not scale_text.strip() else \
                _number(scale_text, f'vary: {name}')
            if not 0.0 <= scale < 1.0:
                raise ConfigError(f'vary: {name}: expected a scale in [0, 1) (the factor '
                                  f'1 + scale * U(-1, 1) must stay positive), got {scale:g}')
            levels = 0
            if member == 'limits':
                levels = DEFAULT_LIMIT_LEVELS if not levels_text.strip() else \
                    int(_number(levels_text, 'vary: limits levels'))
                if levels < 1:
                    raise ConfigError(f'vary: limits: expected at least 1 level, got {levels}')
            elif levels_text.strip():
                raise ConfigError(f'vary: {name}: levels (":N") apply to limits only, got '
                                  f'{item!r}')
            scales[member] = Variation(member, scale, levels)
    return VarySpec(tuple(scales[n] for n in NAMES if n in scales))


def _number(text: str, where: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise ConfigError(f'{where}: expected a number, got {text!r}') from None
    if not math.isfinite(value):
        raise ConfigError(f'{where}: expected a finite number, got {text!r}')
    return value


@dataclass(frozen=True)
class Draw:
    """
    The factors of one draw and the flat parameter overrides they give.

    ``factors`` maps a name of :data:`NAMES` to its factors (one per link for
    masses and lengths, else one); ``overrides`` are the parameters to change
    in the base configuration (empty when nothing varies).
    """

    factors: Mapping[str, Tuple[float, ...]]
    overrides: Mapping[str, Any]


def _limit_level(u: float, variation: Variation) -> float:
    levels = variation.factors_of_levels()
    index = min(len(levels) - 1, int((u + 1.0) / 2.0 * len(levels)))
    return levels[index]


def draw_variations(base: Config, spec: VarySpec, count: int, seed: Any) -> List[Draw]:
    """
    Draw ``count`` variations of ``base`` with ``numpy.random.default_rng(seed)``.

    ``seed`` is anything ``default_rng`` takes (an int, a list of ints).

    Raises
    ------
    ConfigError
        When masses or lengths are to vary on a plant that is not ``two_link``
        (the batch simulator varies the plant of the two-link arm only).

    """
    for name in ('masses', 'lengths'):
        if spec.get(name).scale > 0.0 and base.plant.model is not PlantModel.TWO_LINK:
            raise ConfigError(f'vary: {name} varies plant.{name} of the two_link model, but '
                              f'plant.model is {base.plant.model.value}')
    rng = np.random.default_rng(seed)
    n_m, n_l = len(base.plant.masses), len(base.plant.lengths)
    draws = []
    for _ in range(int(count)):
        u = rng.uniform(-1.0, 1.0, size=n_m + n_l + 4)
        um, ul = u[:n_m], u[n_m:n_m + n_l]
        ud, ua, uw, ulim = (float(v) for v in u[n_m + n_l:])
        factors: Dict[str, Tuple[float, ...]] = {
            'masses': tuple(1.0 + spec.get('masses').scale * um),
            'lengths': tuple(1.0 + spec.get('lengths').scale * ul),
            'disturbance': (1.0 + spec.get('disturbance').scale * ud,),
            'amplitude': (1.0 + spec.get('amplitude').scale * ua,),
            'frequency': (1.0 + spec.get('frequency').scale * uw,),
            'limits': (_limit_level(ulim, spec.get('limits')) if spec.get('limits').scale
                       else 1.0,),
        }
        factors = {k: tuple(float(x) for x in v) for k, v in factors.items()}
        draws.append(Draw(factors, apply_factors(base, spec, factors)))
    return draws


def _scaled(values: Sequence[float], factors: Sequence[float]) -> List[float]:
    if len(factors) == 1:
        return [float(v) * factors[0] for v in values]
    return [float(v) * f for v, f in zip(values, factors)]


def apply_factors(base: Config, spec: VarySpec, factors: Mapping[str, Tuple[float, ...]]
                  ) -> Dict[str, Any]:
    """
    Return the flat overrides that apply a draw's ``factors`` to ``base`` (its nominal values).

    The same factors give another configuration its own perturbed plant (``tdectl
    tune --compare`` scores other files on the plants the tuning used).
    """
    out: Dict[str, Any] = {}
    r, p = base.reference, base.plant
    if spec.get('masses').scale > 0.0:
        out['plant.masses'] = _scaled(p.masses, factors['masses'])
    if spec.get('lengths').scale > 0.0:
        out['plant.lengths'] = _scaled(p.lengths, factors['lengths'])
    if spec.get('disturbance').scale > 0.0:
        out['disturbance.scale'] = float(base.disturbance.scale) * factors['disturbance'][0]
    if spec.get('amplitude').scale > 0.0:
        for name in ('sin_amplitude', 'cos_amplitude', 'step_height'):
            out[f'reference.{name}'] = _scaled(getattr(r, name), factors['amplitude'])
    if spec.get('frequency').scale > 0.0:
        out['reference.omega'] = _scaled(r.omega, factors['frequency'])
    if spec.get('limits').scale > 0.0:
        lim = base.limits
        out['limits.effort_min'] = _scaled(lim.effort_min, factors['limits'])
        out['limits.effort_max'] = _scaled(lim.effort_max, factors['limits'])
    return out
