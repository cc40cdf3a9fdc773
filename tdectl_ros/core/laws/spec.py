"""
The interface of a control law, and the pieces a law module declares itself with.

A law is one module.  It declares, once:

* its parameters: a frozen dataclass built from a
  :class:`~tdectl_ros.core.config.Config` (``LawSpec.params``), typed with the
  :mod:`~tdectl_ros.core.modes` Enums, validated in its ``__post_init__``,
  and how two of them compare and ramp (:class:`RampFields`);
* its step: a scalar kernel (:data:`STEP_SIGNATURE`), plain Python that
  CPython runs as it is and numba compiles (:mod:`tdectl_ros.core.backend`);
  the same kernel serves the node, ``tdectl simulate`` and the batch
  simulator;
* the flat layouts of the kernel's parameter and state vectors
  (:class:`Layout`: named slots, so no offset is typed twice), how the
  parameter vector is packed and how a reset initialises the state
  (:class:`Kernel`), and the diagnostic signals the step writes;
* its own configuration rules (functions ``Config -> reason or None``), its
  rate gains (the generic ``K L < 1`` rule and the tuning ranges read them),
  the gains ``tdectl tune`` searches by default, the options it reads, and
  what it needs (the robot model, a planner).

The registry (:mod:`tdectl_ros.core.laws`) lists the law modules and nothing
else; every other part of the package asks the :class:`LawSpec`.

The kernel calling convention (every law's ``step``)::

    status = step(P, MP, S, t, q, qd, has_qd, yd, ydd, yddd, r0,
                  um, has_um, n, OUT, o0, SAT, s0, W)

``P`` the packed parameters (:attr:`Kernel.params` layout), ``MP`` the robot
model vector (:mod:`tdectl_ros.core.kernels`; zeros when the law has no
model), ``S`` the state (:attr:`Kernel.state` layout; its header starts with
``t``, the time of the last sample), ``t`` the sample time, ``q`` the
position, ``qd`` the measured velocity (valid when ``has_qd``), ``yd``,
``ydd``, ``yddd`` the reference, its velocity and acceleration at offset
``r0``, ``um`` the torque the robot reports (valid when ``has_um``), ``n``
the joints, ``OUT`` the output rows at ``o0`` (``R_TAU``, ``R_U``, then the
diagnostic signals: :data:`tdectl_ros.core.kernels.KERNEL_SIGNALS`, NaN
where the law lacks one), ``SAT`` the saturation flags at ``s0``, ``W``
scratch (``kernels.wsize(n)``).  It returns ``kernels.OK`` or
``kernels.ERR_INTERVAL`` (the sample is not newer than the last one; nothing
was changed).
"""

from dataclasses import dataclass, field, fields, replace
from enum import Enum
from typing import (Any, Callable, cast, ClassVar, Dict, FrozenSet, Generic, Mapping,
                    Optional, Sequence, Tuple, TYPE_CHECKING, TypeVar)

import numpy as np

from ..errors import ConfigError
from ..saturation import TorqueLimits

if TYPE_CHECKING:  # pragma: no cover
    from ..config import Config
    from ..controller import Controller

__all__ = ['BASE_PARAMS', 'BASE_STATE', 'ChangeKind', 'H_L', 'J_HI', 'J_LO', 'J_SAFE',
           'Layout', 'Kernel', 'KernelContext', 'LawSpec', 'RampFields', 'RateGain', 'Rule',
           'S_T', 'always', 'choice', 'gain_arrays', 'never', 'pack_base', 'stack_flat']

P = TypeVar('P')

#: A configuration rule: ``None`` when the configuration passes, else the reason.
Rule = Callable[['Config'], Optional[str]]


class ChangeKind(Enum):
    """How a law goes from one parameter set to another at run time."""

    SAME = 'same'        # nothing to do
    RAMP = 'ramp'        # numbers changed: interpolated over ``safety.gain_ramp_time``
    SWITCH = 'switch'    # a discrete option changed: at once, with a bumpless restart


# --------------------------------------------------------------------------- layouts

@dataclass(frozen=True)
class Layout:
    """
    Named slots of a flat kernel vector: a header, then one block per joint.

    Slot ``name`` of the header is ``vector[h(name)]``; slot ``name`` of
    joint ``i`` is ``vector[hdr + pw * i + j(name)]``.  A kernel reads its
    offsets from module constants set with :meth:`h` and :meth:`j` (numba
    freezes them into the compiled code), the packing and the state view use
    the names: the order is typed once, here.
    """

    header: Tuple[str, ...]
    joint: Tuple[str, ...]

    def __post_init__(self) -> None:
        names = self.header + self.joint
        if len(set(names)) != len(names):
            raise ValueError(f'layout: every slot name must be unique, got {names}')

    @property
    def hdr(self) -> int:
        """Return the header length."""
        return len(self.header)

    @property
    def pw(self) -> int:
        """Return the length of one joint's block."""
        return len(self.joint)

    def h(self, name: str) -> int:
        """Return the offset of header slot ``name``."""
        return self.header.index(name)

    def j(self, name: str) -> int:
        """Return the offset of slot ``name`` inside a joint's block."""
        return self.joint.index(name)

    def h_of(self, *names: str) -> Tuple[int, ...]:
        """Return the offsets of header slots ``names``, in order (to unpack into constants)."""
        return tuple(self.h(name) for name in names)

    def j_of(self, *names: str) -> Tuple[int, ...]:
        """Return the offsets of joint slots ``names``, in order (to unpack into constants)."""
        return tuple(self.j(name) for name in names)

    def size(self, n: int) -> int:
        """Return the vector length for ``n`` joints."""
        return self.hdr + self.pw * n

    def extend(self, header: Sequence[str] = (), joint: Sequence[str] = ()) -> 'Layout':
        """Return this layout with more slots after the existing ones."""
        return Layout(self.header + tuple(header), self.joint + tuple(joint))

    def blank(self, pre: Tuple[int, ...], n: int) -> np.ndarray:
        """Return a zero vector ``pre + (size(n),)``."""
        return np.zeros(pre + (self.size(n),))

    def put(self, vec: np.ndarray, n: int, name: str, value: Any) -> None:
        """Write slot ``name`` (header: a scalar or one per member; joint: ``(..., n)``)."""
        v = np.asarray(value, dtype=float)
        if name in self.header:
            if v.ndim and v.shape[-1] == 1 and v.ndim == vec.ndim:
                v = v[..., 0]
            vec[..., self.h(name)] = np.broadcast_to(v, vec.shape[:-1])
            return
        k = self.j(name)
        v = np.broadcast_to(v, vec.shape[:-1] + (n,))
        for i in range(n):
            vec[..., self.hdr + self.pw * i + k] = v[..., i]

    def get(self, vec: np.ndarray, n: int, name: str) -> np.ndarray:
        """Read slot ``name``: header ``(...)``, joint ``(..., n)`` (a copy)."""
        vec = np.asarray(vec, dtype=float)
        if name in self.header:
            return cast(np.ndarray, vec[..., self.h(name)].copy())
        k = self.j(name)
        return np.stack([vec[..., self.hdr + self.pw * i + k] for i in range(n)], -1)

    def view(self, vec: np.ndarray, n: int) -> Dict[str, np.ndarray]:
        """Return every slot by name (copies)."""
        return {name: self.get(vec, n, name) for name in self.header + self.joint}


#: The slots every law's parameter vector starts with: the control period; per joint the
#: effort limits and the torque closest to zero inside them (:func:`pack_base`).  A law
#: extends it with :meth:`Layout.extend`; its kernel reads these offsets as ``H_L``,
#: ``J_LO``, ``J_HI``, ``J_SAFE``.
BASE_PARAMS = Layout(header=('L',), joint=('lo', 'hi', 'safe'))
#: Every law's state starts with ``t``, the time of the last sample (``S_T``).
BASE_STATE = Layout(header=('t',), joint=())
H_L = BASE_PARAMS.h('L')
J_LO, J_HI, J_SAFE = BASE_PARAMS.j_of('lo', 'hi', 'safe')
# kernels.put_torque reads a joint's limits from the first three slots of its block
assert (J_LO, J_HI, J_SAFE) == (0, 1, 2)
S_T = BASE_STATE.h('t')


@dataclass(frozen=True)
class KernelContext:
    """
    What packing and a reset may read besides the parameters.

    ``shape`` is ``(n,)`` for one robot or ``(B, n)`` for a batch; ``model``
    the robot model when the law needs one (else ``None``).
    """

    period: float
    limits: TorqueLimits
    shape: Tuple[int, ...]
    model: Any = None

    @property
    def n(self) -> int:
        """Return the number of joints."""
        return self.shape[-1]

    @property
    def pre(self) -> Tuple[int, ...]:
        """Return the leading (batch) shape: ``()`` or ``(B,)``."""
        return self.shape[:-1]

    def model_vector(self, what: str) -> Optional[np.ndarray]:
        """
        Return the robot model's kernel vector for this shape (``None``: it has none).

        Raises :class:`ConfigError` ``'<what>: needs a robot model (plant.*)'``
        without a model.
        """
        if self.model is None:
            raise ConfigError(f'{what}: needs a robot model (plant.*)')
        return self.model.kernel_vector(self.pre[0] if self.pre else None)  # type: ignore


@dataclass(frozen=True)
class Kernel:
    """
    The scalar step of a law and its flat data.

    Attributes
    ----------
    step : callable
        The kernel (calling convention in the module docstring).
    params, state : Layout
        Layouts of ``P`` and ``S``; ``state.header[0]`` must be ``'t'``.
    pack : callable
        ``pack(params, ctx) -> (P, MP)``: the parameter vector(s) and the
        model vector(s) (``None`` for ``MP`` when the law has no model), or
        ``None`` when this combination cannot run on the kernel (e.g. a
        robot model without a kernel vector).
    initial_state : callable
        ``initial_state(params, ctx, t, q, qd, u_prev) -> S``: the state a
        reset at time ``t`` starts from (``q``, ``qd``, ``u_prev`` shaped
        ``ctx.shape``).
    signals : tuple of str
        The diagnostic signals the step writes (the others are NaN).
    retune : callable, optional
        ``retune(old, new, ctx, S) -> None``: adjust the state in place when
        the parameters change (e.g. keep an estimate continuous); ``S`` is the
        flat state, ``(..., size)``.

    """

    step: Callable[..., int]
    params: Layout
    state: Layout
    pack: Callable[[Any, KernelContext], Optional[Tuple[np.ndarray, Optional[np.ndarray]]]]
    initial_state: Callable[..., np.ndarray]
    signals: Tuple[str, ...]
    retune: Optional[Callable[[Any, Any, KernelContext, np.ndarray], None]] = None

    def __post_init__(self) -> None:
        if not self.state.header or self.state.header[0] != 't':
            raise ValueError("kernel state layout: the header must start with 't'")


def pack_base(layout: Layout, ctx: 'KernelContext') -> np.ndarray:
    """Return a parameter vector of ``layout`` with the period and the limits written."""
    P = layout.blank(ctx.pre, ctx.n)
    layout.put(P, ctx.n, 'L', ctx.period)
    layout.put(P, ctx.n, 'lo', ctx.limits.lower_array)
    layout.put(P, ctx.n, 'hi', ctx.limits.upper_array)
    layout.put(P, ctx.n, 'safe', ctx.limits.safe_torque())
    return P


# --------------------------------------------------------------------------- parameters

def gain_arrays(params: Any, names: Sequence[str], *, strict: Optional[bool] = True,
                section: str = 'gains') -> None:
    """
    Convert fields of a frozen parameter dataclass to float arrays, validated.

    ``strict=True``: finite and > 0; ``False``: finite and >= 0; ``None``:
    finite only.  Raises :class:`ConfigError` naming ``section.name``.
    """
    for name in names:
        arr = np.asarray(getattr(params, name), dtype=float)
        if strict is None:
            bad, rel = np.zeros(arr.shape, bool), ''
        else:
            bad, rel = ((arr <= 0), ' > 0') if strict else ((arr < 0), ' >= 0')
        if not np.all(np.isfinite(arr)) or np.any(bad):
            raise ConfigError(f'{section}.{name}: expected finite values{rel}, '
                              f'got {arr.tolist()}')
        object.__setattr__(params, name, arr)


E = TypeVar('E', bound=Enum)


def choice(params: Any, name: str, mode: type, section: str = 'options') -> None:
    """Parse field ``name`` of a frozen dataclass into the Enum ``mode`` (or raise)."""
    from ..modes import parse_mode
    object.__setattr__(params, name, parse_mode(mode, getattr(params, name),
                                                f'{section}.{name}'))


class RampFields(Generic[P]):
    """
    How a flat parameter dataclass compares and ramps: declared, not reflected.

    A parameter class lists its numeric fields in ``RAMPED`` (arrays, linearly
    interpolated during a ramp) and its discrete ones in ``DISCRETE`` (Enums,
    booleans: a change is a :attr:`ChangeKind.SWITCH`); every field must be
    in exactly one of them (checked when the class is used).  ``FIXED``
    fields (read at a reset only, e.g. an initial value) may change without a
    ramp or a restart.
    """

    RAMPED: ClassVar[Tuple[str, ...]] = ()
    DISCRETE: ClassVar[Tuple[str, ...]] = ()
    FIXED: ClassVar[Tuple[str, ...]] = ()

    @classmethod
    def _check_declared(cls) -> None:
        declared = cls.RAMPED + cls.DISCRETE + cls.FIXED
        names = tuple(f.name for f in fields(cls))  # type: ignore[arg-type]
        if sorted(declared) != sorted(names):
            raise TypeError(f'{cls.__name__}: RAMPED + DISCRETE + FIXED must list every field '
                            f'once; fields {names}, declared {declared}')

    def change_to(self, other: Any) -> ChangeKind:
        """Return how to go from these parameters to ``other`` (same class)."""
        cls = type(self)
        cls._check_declared()
        if type(other) is not cls:
            return ChangeKind.SWITCH
        if any(getattr(self, f) != getattr(other, f) for f in cls.DISCRETE):
            return ChangeKind.SWITCH
        for f in cls.RAMPED + cls.FIXED:
            a, b = np.asarray(getattr(self, f)), np.asarray(getattr(other, f))
            if a.shape != b.shape:
                return ChangeKind.SWITCH
            if not np.array_equal(a, b):
                return ChangeKind.RAMP
        return ChangeKind.SAME

    def interpolate(self: P, other: P, w: float) -> P:
        """Return ``(1 - w) self + w other`` for the ramped fields, ``other``'s for the rest."""
        cls = type(self)
        values = {f: getattr(self, f) + w * (getattr(other, f) - getattr(self, f))
                  for f in cls.RAMPED}  # type: ignore[attr-defined]
        values.update({f: getattr(other, f) for f in cls.FIXED})  # type: ignore[attr-defined]
        return replace(self, **values)  # type: ignore[type-var]


@dataclass(frozen=True)
class RateGain:
    """
    A gain that sets a rate of the discrete error dynamics.

    ``order`` 1: a rate ``K`` (1/s): the law needs ``K L < 1``; order 2: a
    square rate (1/s^2): ``K L^2 < 1``.  ``per_mbar``: the gain is a torque
    gain that acts through the inertia ``Mbar`` (``K / Mbar`` is the rate).
    """

    gain: str
    order: int = 1
    per_mbar: bool = False


def never(cfg: 'Config') -> bool:
    """Return False (a law that needs no robot model)."""
    return False


def always(cfg: 'Config') -> bool:
    """Return True (a law that needs the robot model)."""
    return True


@dataclass(frozen=True)
class LawSpec:
    """
    One control law: everything the package needs to know about it.

    Attributes
    ----------
    name : str
        The value of the ``law`` parameter.
    description : str
        One line for tables and ``--help``.
    label : str
        Short label used in reports.
    params : callable
        ``params(cfg) -> parameter dataclass`` (per-joint values ``(n,)``).
    kernel : Kernel
        The scalar step, its layouts and packing.
    needs_model : callable
        ``needs_model(cfg) -> bool``: the law uses the robot model.
    rules : tuple of callables
        The law's own configuration rules (checked after the table's).
    rate_gains : tuple of RateGain
        Gains bounded by the sampling rate (the table's ``K L < 1`` rule,
        the tuning ranges).
    tunable : tuple of str
        The gains ``tdectl tune`` searches by default.
    uses_mbar : bool
        The law uses the TDE inertia ``gains.mbar`` (Lemma 1 applies).
    options : frozenset of str
        The ``options.*`` fields the law reads (a value set for another law
        is refused where it would silently do nothing, e.g. Euler integration).
    controller : callable, optional
        Builds a controller of its own (a composed law); by default the
        package's kernel controller runs :attr:`kernel`.
    plans : bool
        The law plans ahead in a separate step (its controller offers the
        :class:`~tdectl_ros.core.controller.Planning` capability).
    member_references : bool
        In a batch the law takes each member's reference (it looks ahead along it).
    stack : callable, optional
        ``stack(list of params) -> params`` for a batch (default: stack every
        array field, require the other fields equal).
    measured_velocity : callable
        ``measured_velocity(params) -> bool``: the law takes the measured joint
        velocity (then a reset uses it too, as the node and the simulator do).
    reported_effort : callable
        ``reported_effort(params) -> bool``: the law takes ``u(t - L)`` from the
        effort the robot reports (a sample without one then uses its fallback,
        which the control loop announces).
    kernel_groups : tuple of str
        Groups of compiled entry points the law's controller uses beside
        ``step`` (keys of :data:`tdectl_ros.core.backend.GROUPS`): a node has
        them compiled or loaded with the law's step before its loop runs.

    """

    name: str
    description: str
    label: str
    params: Callable[['Config'], Any]
    kernel: Kernel
    needs_model: Callable[['Config'], bool] = never
    rules: Tuple[Rule, ...] = ()
    rate_gains: Tuple[RateGain, ...] = ()
    tunable: Tuple[str, ...] = ()
    uses_mbar: bool = False
    options: FrozenSet[str] = frozenset()
    controller: Optional[Callable[..., 'Controller']] = None
    plans: bool = False
    member_references: bool = False
    stack: Optional[Callable[[Sequence[Any]], Any]] = None
    measured_velocity: Callable[[Any], bool] = field(default=lambda params: False)
    reported_effort: Callable[[Any], bool] = field(default=lambda params: False)
    kernel_groups: Tuple[str, ...] = ()
    module: str = field(default='', compare=False)

    def change(self, old: Any, new: Any) -> ChangeKind:
        """Return how a running controller goes from ``old`` to ``new`` parameters."""
        if type(old) is not type(new):
            return ChangeKind.SWITCH
        return old.change_to(new)  # type: ignore[no-any-return]

    def interpolate(self, a: Any, b: Any, w: float) -> Any:
        """Return the parameters a fraction ``w`` of the way from ``a`` to ``b``."""
        return a.interpolate(b, w)


def stack_flat(params: Sequence[Any]) -> Any:
    """Stack flat parameter dataclasses of one law into ``(B, n)`` / ``(B, 1)`` arrays."""
    first = params[0]
    out: Dict[str, Any] = {}
    for f in fields(first):
        value = getattr(first, f.name)
        if isinstance(value, np.ndarray):
            vals = [np.asarray(getattr(p, f.name), dtype=float) for p in params]
            out[f.name] = np.array(vals)[:, None] if value.ndim == 0 else np.stack(vals)
        else:
            others = {getattr(p, f.name) for p in params}
            if len(others) != 1:
                raise ConfigError(f'{f.name}: a batch must share this option, got {others}')
            out[f.name] = value
    return type(first)(**out)


def as_mapping(obj: Any) -> Mapping[str, Any]:
    """Return the fields of a dataclass instance by name (for messages and tests)."""
    return {f.name: getattr(obj, f.name) for f in fields(obj)}
