"""The spec engine: ParamSpec, dataclasses generated from specs, changes checked.

:class:`ParamSpec`, the dataclasses generated from specs, and the check of a change
parameter by parameter.

Nothing here knows a parameter of ndsmc: the specs themselves are in
:mod:`ndsmc_core.params.paper` (the paper's), :mod:`~ndsmc_core.params.graph` (the
nodes' graph-level settings) and :mod:`~ndsmc_core.params.recorder`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
import math
import numbers
import sys
from typing import Any, Callable, Dict, Iterable, Mapping, Optional, Sequence, Tuple

#: The sampling and integration step of the paper, seconds (100 Hz).
DT = 0.01


class ParameterError(ValueError):
    """A parameter value breaks its rule (message: source, parameter, value, rule)."""


# ----------------------------------------------------------------------------- specs

#: ROS parameter type names (rcl_interfaces ParameterType constants) per spec type.
ROS_TYPES = {
    'float': 'PARAMETER_DOUBLE',
    'int': 'PARAMETER_INTEGER',
    'bool': 'PARAMETER_BOOL',
    'str': 'PARAMETER_STRING',
    'float_array': 'PARAMETER_DOUBLE_ARRAY',
    'str_array': 'PARAMETER_STRING_ARRAY',
}


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: what a ROS node declares and what validation enforces.

    Parameters
    ----------
    name : str
        ROS parameter name (dotted for nested groups, e.g. ``dsmc.k``).
    type : str
        One of ``float``, ``int``, ``bool``, ``str``, ``float_array``, ``str_array``;
        :attr:`ros_type` gives the rcl_interfaces ``ParameterType`` constant name.
    default
        Paper default (a list for arrays, as ROS wants it).
    description : str
        Meaning, unit and equation number.
    rule : str
        The rule in words; it is quoted in every ParameterError.
    choices : tuple of str, optional
        Allowed values of a ``str`` parameter.
    length : int, optional
        Required length of an array.
    positive, nonnegative : bool
        Every number (every element) must be > 0, resp. >= 0.
    read_only : bool
        Nodes declare it read-only: it cannot change while the loop runs.
    reason : str
        Why it is read-only (the descriptor's description says it; required with
        ``read_only``). Every other parameter is *live*: a change is validated like at
        start-up and applied at the next step boundary (:func:`apply_changes`).
    minimum, maximum : float, optional
        Inclusive bounds of a number (of every element of an array), besides
        ``positive``/``nonnegative``; they and those flags give :meth:`ros_range`.
    check : callable, optional
        ``check(value, source)`` after the type checks (strings and string arrays), for
        rules of their own (the schedule's entries, the recorder's regular
        expressions); raises ParameterError, or a ValueError saying what is wrong
        (it becomes the usual message: source, parameter, value, rule).
    open_ended : bool
        A ``positive`` number for which a node takes 0 as "no end" (plant_sim's
        ``duration``: run until stopped). :meth:`validate` still refuses 0, which is
        right for an offline run; the node's declaration accepts it (its ROS range
        starts at 0) and the node validates the default in its place.
    periods : float, optional
        The default is this many sampling periods: ``periods * dt`` of the run
        (:meth:`default_for`), so that it follows a run at another dt; ``default`` is
        its value at the paper's dt (:data:`DT`), checked to agree.
    paper : optional
        The paper's value where the project's default differs from it (None: the
        default is the paper's); ``config/variants/paper.yaml`` sets these
        (:func:`~ndsmc_core.params.paper_overlay`).
    """

    name: str
    type: str  # noqa: A003 (field name is part of the ParamSpec API)
    default: Any
    description: str
    rule: str
    choices: Optional[Tuple[str, ...]] = None
    length: Optional[int] = None
    positive: bool = False
    nonnegative: bool = False
    read_only: bool = False
    reason: str = ''
    minimum: Optional[float] = None
    maximum: Optional[float] = None
    check: Optional[Callable[[Any, str], Any]] = None
    open_ended: bool = False
    periods: Optional[float] = None
    paper: Any = None

    def __post_init__(self):
        if self.read_only and not self.reason:
            raise AssertionError(f'spec {self.name}: a read-only parameter needs a reason')
        if self.periods is not None and self.periods * DT != self.default:
            raise AssertionError(f'spec {self.name}: default {self.default!r} is not '
                                 f'{self.periods!r} periods of dt = {DT!r}')

    def default_for(self, dt: Optional[float]) -> Any:
        """Return the default of a run at ``dt`` (``periods * dt``; else ``default``)."""
        if self.periods is None or dt is None:
            return self.default
        return self.periods * float(dt)

    @property
    def live(self) -> bool:
        """Return True if the parameter may change while the loop runs."""
        return not self.read_only

    def ros_range(self) -> Optional[Tuple[float, float]]:
        """Inclusive (from, to) for a ROS ``floating_point_range`` / ``integer_range``.

        Only scalar numbers have one (ROS ranges do not apply to arrays). ROS ranges are
        closed, so ``positive`` becomes the smallest positive normal float (ints: 1); the
        validator still says "not positive" for 0. None if the number is unbounded.
        """
        if self.type not in ('float', 'int'):
            return None
        big = sys.float_info.max if self.type == 'float' else 2 ** 62
        lo = -big
        if self.positive and not self.open_ended:
            lo = sys.float_info.min if self.type == 'float' else 1
        elif self.nonnegative or self.open_ended:
            lo = 0
        if self.minimum is not None:
            lo = max(lo, self.minimum)
        hi = big if self.maximum is None else self.maximum
        if lo == -big and hi == big:
            return None
        cast = float if self.type == 'float' else int
        return cast(lo), cast(hi)

    def describe(self) -> str:
        """Return the descriptor text: meaning, then live or read-only with the reason."""
        if self.read_only:
            return f'{self.description} Read-only: {self.reason}'
        return f'{self.description} Live: may change while the loop runs.'

    @property
    def field(self) -> str:
        """Return the dataclass field holding this parameter."""
        return self.name.replace('.', '_')

    @property
    def ros_type(self) -> str:
        return ROS_TYPES[self.type]

    def validate(self, value: Any, source: str) -> Any:
        """Return the value in canonical form (float, tuple of floats, ...) or raise.

        Raises
        ------
        ParameterError
            Naming ``source``, the parameter, the value and :attr:`rule`.
        """
        def fail(why: str) -> ParameterError:
            return ParameterError(
                f"{source}: parameter '{self.name}' = {value!r} is refused: {why} "
                f'(rule: {self.rule})')

        t = self.type
        if t == 'float':
            out = _as_float(value)
            if out is None:
                raise fail('not a number')
            self._check_number(out, fail)
            return out
        if t == 'int':
            if isinstance(value, bool) or not isinstance(value, numbers.Integral):
                raise fail('not an integer')
            out = int(value)
            self._check_number(out, fail)
            return out
        if t == 'bool':
            if not isinstance(value, bool):
                raise fail('not a boolean (true/false)')
            return value
        if t == 'str':
            if not isinstance(value, str):
                raise fail('not a string')
            if self.choices is not None and value not in self.choices:
                raise fail(f'unknown value, expected one of {", ".join(self.choices)}')
            self._run_check(value, source, fail)
            return value
        if t in ('float_array', 'str_array'):
            if isinstance(value, (str, bytes, Mapping)) or not _is_sequence(value):
                raise fail('not a list')
            items = list(value)
            if self.length is not None and len(items) != self.length:
                raise fail(f'wrong length {len(items)}, expected {self.length}')
            if t == 'str_array':
                if not all(isinstance(v, str) for v in items):
                    raise fail('not a list of strings')
                if self.choices is not None:
                    bad = [v for v in items if v and v not in self.choices]
                    if bad:
                        raise fail(f'unknown element {bad[0]!r}, expected among '
                                   f'{", ".join(self.choices)}')
                self._run_check(tuple(items), source, fail)
                return tuple(items)
            out = []
            for v in items:
                f = _as_float(v)
                if f is None:
                    raise fail(f'element {v!r} is not a number')
                self._check_number(f, fail)
                out.append(f)
            return tuple(out)
        raise AssertionError(f'spec {self.name}: unknown type {t}')

    def _run_check(self, value: Any, source: str,
                   fail: Callable[[str], ParameterError]) -> None:
        # A check raises ParameterError with its own message, or a plain ValueError
        # saying what is wrong, which gets the usual form (source, name, value, rule).
        if self.check is None:
            return
        try:
            self.check(value, source)
        except ParameterError:
            raise
        except ValueError as exc:
            raise fail(str(exc)) from None

    def _check_number(self, x: float, fail: Callable[[str], ParameterError]) -> None:
        if not math.isfinite(x):
            raise fail('not finite')
        if self.positive and not x > 0:
            raise fail('not positive')
        if self.nonnegative and not x >= 0:
            raise fail('negative')
        if self.minimum is not None and not x >= self.minimum:
            raise fail(f'below the minimum {self.minimum!r}')
        if self.maximum is not None and not x <= self.maximum:
            raise fail(f'above the maximum {self.maximum!r}')


def _as_float(value: Any) -> Optional[float]:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        return None
    return float(value)


def _is_sequence(value: Any) -> bool:
    try:
        iter(value)
        len(value)
    except TypeError:
        return False
    return True


# ----------------------------------------------------------------------- dataclasses
#
# The dataclasses are generated from the specs: a field per spec, named ``spec.field``,
# with the spec's default (arrays as tuples), validated by the spec on construction.
# Adding a parameter is adding its ParamSpec to the right tuple; nothing else.

_PY_TYPES = {'float': float, 'int': int, 'bool': bool, 'str': str,
             'float_array': Tuple[float, ...], 'str_array': Tuple[str, ...]}


def _post_init(obj, specs: Sequence[ParamSpec]) -> None:
    source = f'{type(obj).__name__}(...)'
    for spec in specs:
        value = spec.validate(getattr(obj, spec.field), source)
        object.__setattr__(obj, spec.field, value)


def _field_default(spec: ParamSpec):
    if spec.type.endswith('_array'):
        return tuple(float(v) for v in spec.default) if spec.type == 'float_array' \
            else tuple(spec.default)
    return spec.default


def spec_dataclass(name: str, specs: Sequence[ParamSpec], doc: str,
                   namespace: Optional[Mapping[str, Any]] = None,
                   module: str = 'ndsmc_core.params', extra=None):
    """Return a frozen dataclass with one field per spec (name ``spec.field``, the spec's default).

    Construction validates every field by its spec (``ParameterError`` naming it), and
    stores the canonical value (floats, tuples). ``cls.SPECS`` is the spec tuple.
    ``module`` is where the class can be imported from (pickling, as the batch engine's
    worker processes do): ``ndsmc_core.params`` for the package's own. ``extra`` is
    ``(field name, default, check)`` of one more field whose specs depend on the other
    fields (the plant's own parameters): after the specs' checks ``check(obj, value)``
    returns its canonical value or raises ParameterError.
    """
    specs = tuple(specs)
    fields = [(s.field, _PY_TYPES[s.type], dataclasses.field(default=_field_default(s)))
              for s in specs]
    lines = [f'    {s.field} : {s.type}, default {_field_default(s)!r}' for s in specs]
    ns = dict(namespace or {})
    if extra is None:
        ns['__post_init__'] = lambda self: _post_init(self, specs)
    else:
        extra_name, extra_default, extra_check = extra
        fields.append((extra_name, tuple, dataclasses.field(default=extra_default)))

        def post_init(self):
            _post_init(self, specs)
            object.__setattr__(self, extra_name, extra_check(self, getattr(self, extra_name)))
        ns['__post_init__'] = post_init
    ns['__doc__'] = doc + '\n\n    Fields (generated from the specs)\n    ------\n' + \
        '\n'.join(lines) + '\n'
    ns['SPECS'] = specs
    cls = dataclasses.make_dataclass(name, fields, frozen=True, namespace=ns)
    cls.__module__ = module
    return cls


def specs_of(p) -> Tuple[ParamSpec, ...]:
    """Return the specs of a params dataclass instance (or class)."""
    specs = getattr(p, 'SPECS', None)
    if specs is None:
        raise TypeError(f'not an ndsmc params dataclass: {type(p).__name__}')
    return specs


def check_change(specs: Iterable[ParamSpec], changes: Mapping[str, Any],
                 source: str = '<live change>') -> Dict[str, Any]:
    """Check a live change parameter by parameter, before anything else looks at it.

    Every name must be one of ``specs`` (a node's, e.g. ``SPECS['controller']``) and
    live, and every value must pass its spec (type, range, rule). Cross-field rules are
    :func:`apply_changes`'. The ROS nodes run this ahead of rclpy's descriptor checks, so
    that a value out of a descriptor's range is refused with the core's message and
    logged like every refused change.

    Returns
    -------
    dict
        Name -> canonical value.

    Raises
    ------
    ParameterError
        An unknown name, a read-only parameter (with the reason) or a value breaking its
        rule; the first one found.
    """
    by_name: Dict[str, ParamSpec] = {}
    for spec in specs:
        by_name.setdefault(spec.name, spec)
    out = {}
    for name, value in changes.items():
        spec = by_name.get(name)
        if spec is None:
            live = sorted(n for n, s in by_name.items() if s.live)
            raise ParameterError(
                f"{source}: parameter '{name}' = {value!r} is refused: unknown parameter "
                f"(rule: one of {', '.join(live)})")
        if spec.read_only:
            raise ParameterError(
                f"{source}: parameter '{name}' = {value!r} is refused: read-only, "
                f'{spec.reason}')
        out[name] = spec.validate(value, source)
    return out
