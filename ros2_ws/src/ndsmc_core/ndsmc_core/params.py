"""Parameters: typed structures, paper defaults, ROS-style YAML loading and validation.

One frozen dataclass per component holds the paper's values (Section 7) as defaults;
they are the single source of truth, ``config/*.yaml`` repeat them with units and
equation numbers (a test checks that they agree). Every parameter also has a
:class:`ParamSpec` in :data:`SPECS`, keyed by ROS node name, which is what the ROS nodes
declare. Dataclass field names are the ROS names with ``.`` replaced by ``_``
(``smc.k`` -> ``smc_k``).

A bad value is refused before anything runs: :class:`ParameterError` (a ``ValueError``)
names the source (file), the parameter, the value and the rule broken. Values are never
clamped or fixed silently.

YAML files use the ROS 2 layout::

    /**:                       # every node: merged first
      ros__parameters: {dt: 0.01, a1: 5.0, a2: 2.0}
    controller:
      ros__parameters:
        mode: dsmc
        dsmc: {k: [10.0, 1.0, 0.1]}   # nested keys flatten to dotted names: dsmc.k
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
import math
import numbers
import pathlib
import sys
from typing import Any, Callable, Dict, Iterable, Mapping, Optional, Sequence, Tuple, Union

import yaml

__all__ = [
    'DT', 'ParameterError', 'ParamSpec', 'CommonParams', 'PlantParams', 'ObserverParams',
    'ControllerParams', 'SPECS', 'COMMON_SECTION', 'NODE_NAMES', 'ParamValues', 'load',
    'common_params', 'plant_params', 'observer_params', 'controller_params', 'defaults',
    'MODES', 'LAWS', 'MODELS', 'TIMINGS', 'SWITCHINGS', 'STARTS', 'apply_changes',
    'check_cross', 'specs_of', 'spec_dataclass', 'owner_of', 'RECORDER', 'RECORDER_SPECS',
    'ALL_NODES', 'qos_overrides_refusal', 'check_change',
]

#: The sampling and integration step of the paper, seconds (100 Hz).
DT = 0.01

COMMON_SECTION = '/**'
MODES = ('smc', 'dsmc', 'dsmc_ltro')
LAWS = ('lyapunov', 'paper')
#: Observer start-up: xhat(0) = xhat0 (the paper) or the first measured state.
STARTS = ('fixed', 'measured')
MODELS = ('improved', 'original')
TIMINGS = ('real_time', 'lockstep')
SWITCHINGS = ('sign', 'sat', 'tanh')

#: Parameters ROS itself gives every node; accepted and ignored by the validators.
ROS_BUILTIN = ('use_sim_time', 'start_type_description_service')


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


# Why a parameter is read-only (quoted in its descriptor and in every refusal).
_WHY_DT = ('the step of the plant, the timers and every integrator is fixed for a run; '
           'restart the nodes to change it')
_WHY_A = ('a1, a2 enter the plant input of the controller and the model of the observer '
          '(A, P); they must change in every node at once, so only at start-up')
_WHY_PLANT = 'the simulated plant is fixed for a run (restart plant_sim)'
_WHY_X0 = 'an initial state only matters at the start of a run'
_WHY_DURATION = 'the run length is fixed at start (the recorder and analysis count on it)'
_WHY_TIMING = 'the stepping of the graph (timer or lockstep) is chosen at start-up'
_LTRO_RULE = ('the LTRO error dynamics E - L G stepped by forward Euler at dt must be '
              'stable (spectral radius of I + dt (E - L G) < 1, Eq. 63-67)')


def _parse_schedule(entries, source):
    from .schedule import parse
    return parse(entries, source)


_HURWITZ_A = 'finite and > 0 (A = [[0, 1], [-a1, -a2]] is Hurwitz iff a1 > 0 and a2 > 0; Eq. 4)'

COMMON_SPECS: Tuple[ParamSpec, ...] = (
    ParamSpec('dt', 'float', DT,
              'Sampling and integration step [s]; the paper runs at 100 Hz (Section 7).',
              'finite and > 0', positive=True, read_only=True, reason=_WHY_DT),
    ParamSpec('a1', 'float', 5.0,
              'State feedback gain a1 of v = -a1 x1 - a2 x2 + u [1/s^2] (Eq. 4, Section 7).',
              _HURWITZ_A, positive=True, read_only=True, reason=_WHY_A),
    ParamSpec('a2', 'float', 2.0,
              'State feedback gain a2 of v = -a1 x1 - a2 x2 + u [1/s] (Eq. 4, Section 7).',
              _HURWITZ_A, positive=True, read_only=True, reason=_WHY_A),
    ParamSpec('schedule', 'str_array', [],
              "Timed live changes of the run, each 'T: name=value[, name=value ...]', "
              "e.g. '5.0: mode=dsmc_ltro' or '12.0: h1=3.0, dsmc.k=[10.0, 2.0, 0.1]'; "
              'applied at the first step whose stamp reaches T (ndsmc_core.schedule).',
              'entries in non-decreasing T >= 0, each naming live parameters of the '
              'controller or the neural observer with values valid at that point of the run',
              read_only=True,
              reason='the plan of the run is fixed at start-up, so that a run is '
                     'reproducible; change parameters live instead',
              check=lambda v, source: _parse_schedule(v, source)),
)

PLANT_SPECS: Tuple[ParamSpec, ...] = (
    ParamSpec('model', 'str', 'improved',
              "Plant: 'improved' Duffing-Holmes with mismatched g1 = x1 sin x2 (Eq. 79) or "
              "'original' (Eq. 78, read as Eq. 79 without g1).",
              'one of improved, original', choices=MODELS, read_only=True,
              reason=_WHY_PLANT),
    ParamSpec('x0', 'float_array', [-1.0, 3.0],
              'Initial state [x1, x2] (Section 7).',
              'two finite numbers', length=2, read_only=True, reason=_WHY_X0),
    ParamSpec('mismatched', 'bool', True,
              'Include the mismatched uncertainty g1 = x1 sin x2 (Eq. 79).',
              'true or false', read_only=True, reason=_WHY_PLANT),
    ParamSpec('matched', 'bool', True,
              'Include the matched uncertainty g2 = x1 - x1^3 - 0.5 x2 + 1.3 cos t (Eq. 79).',
              'true or false', read_only=True, reason=_WHY_PLANT),
    ParamSpec('mismatched_scale', 'float', 1.0,
              'Amplitude a1 of the mismatched uncertainty g1 = a1 x1 sin x2 (Eq. 79: 1; for '
              'robustness studies).', 'finite and >= 0', nonnegative=True, read_only=True,
              reason=_WHY_PLANT),
    ParamSpec('matched_scale', 'float', 1.0,
              'Amplitude a2 of the matched uncertainty g2 = a2 (x1 - x1^3 - 0.5 x2 + 1.3 cos t) '
              '(Eq. 79: 1; for robustness studies).', 'finite and >= 0', nonnegative=True,
              read_only=True, reason=_WHY_PLANT),
    ParamSpec('duration', 'float', 10.0,
              'Run length T [s] (Section 7: 10 s). 0 on the graph: plant_sim runs until '
              'stopped (Ctrl-C, SIGTERM).', 'finite and > 0, or 0 on the graph',
              positive=True, open_ended=True, read_only=True, reason=_WHY_DURATION),
    ParamSpec('timing', 'str', 'real_time',
              "Graph stepping of plant_sim: 'real_time' (wall-clock timer at 1/dt) or "
              "'lockstep' (next step once the command of this one is in).",
              'one of real_time, lockstep', choices=TIMINGS, read_only=True,
              reason=_WHY_TIMING),
)

OBSERVER_SPECS: Tuple[ParamSpec, ...] = (
    ParamSpec('law', 'str', 'lyapunov',
              "Weight update law: 'lyapunov' W' = eta P xtil sigma^T - rho |xtil| W, or "
              "'paper' W' = -eta A^-T xtil sigma^T - rho |xtil| W (Eq. 17, sign resolved).",
              'one of lyapunov, paper', choices=LAWS),
    ParamSpec('eta', 'float', 2.0,
              'Learning rate eta of the update law (Eq. 17; not given in the paper).',
              'finite and > 0', positive=True),
    ParamSpec('rho', 'float', 3.0,
              'Leakage (e-modification) gain rho of the update law (Eq. 17; not given in the '
              'paper).', 'finite and >= 0', nonnegative=True),
    ParamSpec('Q', 'float_array', [20.0, 30.0],
              'Diagonal of Q in A^T P + P A = -Q (Eq. 7, Eq. 80); P enters the lyapunov law.',
              'two finite numbers > 0 (Q positive definite)', length=2, positive=True),
    ParamSpec('xhat0', 'float_array', [0.0, 0.0],
              'Initial state estimate xhat(0) (W(0) = 0).', 'two finite numbers', length=2,
              read_only=True, reason=_WHY_X0),
    # Beyond the paper (docs/method.md, "A neural observer that converges everywhere").
    ParamSpec('start', 'str', 'fixed',
              "Start-up of the estimate: 'fixed' xhat(0) = xhat0 (the paper) or 'measured' "
              'xhat(0) = the first measured x, so the weight law starts without the '
              'initial error x(0) - xhat0.', 'one of fixed, measured', choices=STARTS,
              read_only=True, reason=_WHY_X0),
    ParamSpec('injection', 'float', 0.0,
              "Output injection l of xhat' = A xhat + B u + W sigma + l (x - xhat); 0 = off "
              '(the paper). With it the lyapunov law uses P of A - l I.',
              'finite and >= 0', nonnegative=True, read_only=True,
              reason='the injection shapes P (A - l I) and the start-up of the estimate; '
                     'fixed for a run'),
    ParamSpec('w_max', 'float', 0.0,
              'Projection of W onto the ball ||W||_F <= w_max after each update; 0 = off '
              '(the paper).', 'finite and >= 0', nonnegative=True),
    ParamSpec('ghat_dot_max', 'float', 0.0,
              "Bound |ghat_i'| <= ghat_dot_max on the derivatives given to the controller; "
              '0 = off (the paper).', 'finite and >= 0', nonnegative=True),
    ParamSpec('ghat_ddot_max', 'float', 15000.0,
              "Bound |ghat_i''| <= ghat_ddot_max (DSMC divides it by k3, Eq. 49); 0 = off. "
              'The default is above every paper run (peak 14472, dsmc), so their results are '
              'unchanged bit for bit; it cuts the spikes that sample-time jitter makes of '
              "the one-step difference W'' (offline, +-3 ms jitter, 2-8 ms command latency: "
              'dsmc lost in 65 of 300 runs without it, none with it; docs/method.md).',
              'finite and >= 0', nonnegative=True),
)

_K_RULE = '{n} finite numbers > 0 ({poly} is Hurwitz)'
CONTROLLER_SPECS: Tuple[ParamSpec, ...] = (
    ParamSpec('mode', 'str', 'dsmc',
              "Control law: 'smc' (Eq. 31-39), 'dsmc' (Eq. 45-55) or 'dsmc_ltro' "
              "(Eq. 61-77, the controller's own LTR observer).",
              'one of smc, dsmc, dsmc_ltro', choices=MODES),
    ParamSpec('h1', 'float', 2.0,
              "Reaching law gain h1 of s' = -h1 s - h2 sign(s) (Eq. 33, 39, 49, 55).",
              'finite and > 0', positive=True),
    ParamSpec('h2', 'float', 0.5,
              "Reaching law gain h2 of s' = -h1 s - h2 sign(s) (Eq. 33, 39, 49, 55).",
              'finite and > 0', positive=True),
    ParamSpec('smc.k', 'float_array', [1.0, 0.1],
              'SMC surface s1 = k1 xhat1 + k2 (x_d2 + ghat1): [k1, k2] (Eq. 31).',
              _K_RULE.format(n='two', poly='k2 s + k1'), length=2, positive=True),
    ParamSpec('smc.lam', 'float_array', [1.0],
              'SMC surface s2 = lam1 (xhat2 - x_d2): [lam1] (Eq. 35).',
              'one finite number > 0', length=1, positive=True),
    ParamSpec('dsmc.k', 'float_array', [10.0, 1.0, 0.1],
              "DSMC surface s1 = k1 xhat1 + k2 xhat1' + k3 xhat1'': [k1, k2, k3] "
              '(Eq. 45; also used by dsmc_ltro, Eq. 70).',
              _K_RULE.format(n='three', poly='k3 s^2 + k2 s + k1'), length=3, positive=True),
    ParamSpec('dsmc.lam', 'float_array', [10.0, 1.0],
              "DSMC surface s2 = lam1 e + lam2 e', e = xhat2 - x_d2: [lam1, lam2] "
              '(Eq. 51; also used by dsmc_ltro, Eq. 73).',
              _K_RULE.format(n='two', poly='lam2 s + lam1'), length=2, positive=True),
    ParamSpec('ltro.phi', 'float', 10000.0,
              'LTRO Riccati weight phi (Eq. 66, Section 7).', 'finite and > 0; with mu and dt: '
              + _LTRO_RULE, positive=True),
    ParamSpec('ltro.mu', 'float', 1.0,
              'LTRO Riccati weight mu; L = P G^T / mu (Eq. 66-67, Section 7).',
              'finite and > 0; with phi and dt: ' + _LTRO_RULE, positive=True),
    ParamSpec('switching', 'str', 'sign',
              "Discontinuity in the reaching laws: 'sign' (the paper), 'sat' = "
              "sat(s / boundary_layer) or 'tanh' = tanh(s / boundary_layer).",
              'one of sign, sat, tanh', choices=SWITCHINGS),
    ParamSpec('boundary_layer', 'float', 0.05,
              'Boundary layer width of sat and tanh switching [unit of s]; unused by sign.',
              'finite and > 0', positive=True),
    ParamSpec('v_max', 'float', 1000.0,
              'Saturation of the plant input |v| <= v_max, with anti-windup of the '
              'integrated u of dsmc and dsmc_ltro; 0 switches it off. The default is far '
              'above every paper run (peak |v| 126 smc, 97 dsmc, 37 dsmc_ltro), so the '
              "paper's results are unchanged bit for bit.",
              'finite and >= 0', nonnegative=True),
)

#: Specs per ROS node name; a node's list includes the common ('/**') parameters.
SPECS: Dict[str, Tuple[ParamSpec, ...]] = {
    COMMON_SECTION: COMMON_SPECS,
    'plant_sim': COMMON_SPECS + PLANT_SPECS,
    'neural_observer': COMMON_SPECS + OBSERVER_SPECS,
    'controller': COMMON_SPECS + CONTROLLER_SPECS,
}
NODE_NAMES = ('plant_sim', 'neural_observer', 'controller')


def owner_of(name: str) -> Optional[str]:
    """Return the node whose own (non-common) parameter ``name`` is, or None."""
    for node in NODE_NAMES:
        if any(s.name == name for s in SPECS[node] if s not in COMMON_SPECS):
            return node
    if any(s.name == name for s in COMMON_SPECS):
        return COMMON_SECTION
    return None


# ----------------------------------------------------------------------- dataclasses
#
# The dataclasses are generated from the specs: a field per spec, named ``spec.field``,
# with the spec's default (arrays as tuples), validated by the spec on construction.
# Adding a parameter is adding its ParamSpec to the right tuple above; nothing else.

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
                   namespace: Optional[Mapping[str, Any]] = None):
    """Return a frozen dataclass with one field per spec (name ``spec.field``, the spec's default).

    Construction validates every field by its spec (``ParameterError`` naming it), and
    stores the canonical value (floats, tuples). ``cls.SPECS`` is the spec tuple.
    """
    specs = tuple(specs)
    fields = [(s.field, _PY_TYPES[s.type], dataclasses.field(default=_field_default(s)))
              for s in specs]
    lines = [f'    {s.field} : {s.type}, default {_field_default(s)!r}' for s in specs]
    ns = dict(namespace or {})
    ns['__post_init__'] = lambda self: _post_init(self, specs)
    ns['__doc__'] = doc + '\n\n    Fields (generated from the specs)\n    ------\n' + \
        '\n'.join(lines) + '\n'
    ns['SPECS'] = specs
    cls = dataclasses.make_dataclass(name, fields, frozen=True, namespace=ns)
    cls.__module__ = __name__
    return cls


def _A(self) -> Tuple[Tuple[float, float], Tuple[float, float]]:
    """Return A = [[0, 1], [-a1, -a2]] of x' = A x + B u + g (Eq. 5)."""
    return ((0.0, 1.0), (-self.a1, -self.a2))


CommonParams = spec_dataclass(
    'CommonParams', COMMON_SPECS,
    'Parameters every node shares (the ``/**`` section): dt, the state feedback and the '
    'schedule.', {'A': property(_A)})
PlantParams = spec_dataclass(
    'PlantParams', PLANT_SPECS,
    'Duffing-Holmes plant (Eq. 78/79), its initial state and the run length.')
ObserverParams = spec_dataclass('ObserverParams', OBSERVER_SPECS, 'Neural observer (Eq. 8-17).')
ControllerParams = spec_dataclass(
    'ControllerParams', CONTROLLER_SPECS,
    'Controller: mode, reaching law, surface gains per mode, LTRO weights, limits.')


_CLASSES = {
    COMMON_SECTION: (CommonParams, COMMON_SPECS),
    'plant_sim': (PlantParams, PLANT_SPECS),
    'neural_observer': (ObserverParams, OBSERVER_SPECS),
    'controller': (ControllerParams, CONTROLLER_SPECS),
}


def specs_of(p) -> Tuple[ParamSpec, ...]:
    """Return the specs of a params dataclass instance (or class)."""
    specs = getattr(p, 'SPECS', None)
    if specs is None:
        raise TypeError(f'not an ndsmc params dataclass: {type(p).__name__}')
    return specs


def defaults(node_name: str) -> Dict[str, Any]:
    """Return the paper defaults of a node (including the common ones), by ROS name."""
    return {s.name: s.default for s in SPECS[node_name]}


# --------------------------------------------------------------------------- loading

class ParamValues(dict):
    """A dict of ROS parameter name -> value that remembers which file set each one."""

    def __init__(self, *args, origin: Optional[Mapping[str, str]] = None, **kwargs):
        super().__init__(*args, **kwargs)
        self.origin: Dict[str, str] = dict(origin or {})


def _flatten(section: Mapping, prefix: str, out: Dict[str, Any]) -> None:
    for key, value in section.items():
        name = f'{prefix}{key}'
        if isinstance(value, Mapping):
            _flatten(value, name + '.', out)
        else:
            out[name] = value


def _node_keys(node_name: str) -> Tuple[str, ...]:
    bare = node_name.strip('/')
    return (bare, '/' + bare)


def load(files: Union[str, pathlib.Path, Iterable[Union[str, pathlib.Path]]],
         node_name: str) -> ParamValues:
    """Read ROS 2 parameter files and merge what applies to one node.

    Files are applied in order, later values win (as ``--params-file`` does in ROS).
    In each file the ``/**`` section is merged first, then the node's own section
    (``node_name`` or ``/node_name``). Nested mappings flatten to dotted names.

    Parameters
    ----------
    files : path or iterable of paths
    node_name : str
        ``plant_sim``, ``neural_observer``, ``controller`` or ``/**`` (common only).

    Returns
    -------
    ParamValues
        Name -> raw value, with ``.origin`` name -> file it came from. Validate with
        :func:`plant_params` and friends.

    Raises
    ------
    ParameterError
        If a file cannot be read or does not have the ``ros__parameters`` layout.
    """
    if isinstance(files, (str, pathlib.Path)):
        files = [files]
    sections = (COMMON_SECTION,) if node_name == COMMON_SECTION else (
        COMMON_SECTION,) + _node_keys(node_name)
    values = ParamValues()
    for path in files:
        path = str(path)
        try:
            with open(path, encoding='utf-8') as fh:
                doc = yaml.safe_load(fh)
        except OSError as exc:
            raise ParameterError(f'{path}: cannot read parameter file: {exc.strerror}') from None
        except yaml.YAMLError as exc:
            raise ParameterError(f'{path}: not valid YAML: {exc}') from None
        if doc is None:
            continue
        if not isinstance(doc, Mapping):
            raise ParameterError(f'{path}: expected a mapping of node names at the top level')
        for key in sections:
            if key not in doc:
                continue
            node = doc[key]
            if not isinstance(node, Mapping) or not isinstance(
                    node.get('ros__parameters', None), Mapping):
                raise ParameterError(
                    f"{path}: section '{key}' must contain a 'ros__parameters' mapping")
            flat: Dict[str, Any] = {}
            _flatten(node['ros__parameters'], '', flat)
            for name, value in flat.items():
                values[name] = value
                values.origin[name] = path
    return values


# ------------------------------------------------------------------------ validation

def _build(node_name: str, values: Mapping[str, Any], source: str, strict: bool):
    cls, specs = _CLASSES[node_name]
    values = {} if values is None else values
    origin = getattr(values, 'origin', {})
    own = {s.name for s in specs}
    if strict:
        known = own | {s.name for s in SPECS.get(node_name, ())} | {
            s.name for s in COMMON_SPECS} | set(ROS_BUILTIN)
        for name in values:
            if name not in known and not name.startswith('qos_overrides.'):
                where = origin.get(name, source)
                raise ParameterError(
                    f"{where}: parameter '{name}' = {values[name]!r} is refused: unknown "
                    f"parameter (rule: one of {', '.join(sorted(own))})")
    kwargs = {}
    for spec in specs:
        if spec.name in values:
            kwargs[spec.field] = spec.validate(values[spec.name],
                                               origin.get(spec.name, source))
    out = cls(**kwargs)
    if node_name != COMMON_SECTION and _CROSS.get(node_name):
        check_cross(out, common_params(values, source), source)
    return out


# ----------------------------------------------------------------- cross-field rules

def _check_ltro(p, common, source: str) -> None:
    """phi, mu (controller) and dt (common): the Euler-stepped LTRO must be stable."""
    from . import linalg
    from .controllers import LTRO_MATRICES, ltro_gains
    try:
        gains = ltro_gains(p.ltro_phi, p.ltro_mu)
    except ValueError as exc:  # no stabilising Riccati solution
        raise ParameterError(
            f"{source}: parameters 'ltro.phi' = {p.ltro_phi!r}, 'ltro.mu' = {p.ltro_mu!r} "
            f'are refused: the LTRO Riccati equation (Eq. 66) has no solution ({exc})'
        ) from None
    for i, (E, _H, G) in LTRO_MATRICES.items():
        n = E.shape[0]
        L = gains[f'L{i}']
        # I + dt (E - L G), decided in plain floats (the same verdict on every machine)
        lg = [[float(L[r]) * float(G[0, c]) for c in range(n)] for r in range(n)]
        M = [[(1.0 if r == c else 0.0) + common.dt * (float(E[r, c]) - lg[r][c])
              for c in range(n)] for r in range(n)]
        if not linalg.is_schur(M):
            import numpy as np   # the radius only for the message
            rad = float(max(abs(np.linalg.eigvals(np.array(M)))))
            raise ParameterError(
                f"{source}: parameters 'ltro.phi' = {p.ltro_phi!r}, 'ltro.mu' = "
                f"{p.ltro_mu!r} with 'dt' = {common.dt!r} are refused: the LTRO of X{i} "
                f'stepped at dt is unstable (spectral radius {rad:.4g}; rule: {_LTRO_RULE})')


#: Rules that involve several parameters, per node: f(params, common, source) raises.
#: The same rules run at start-up (:func:`controller_params` ...), for every live change
#: (:func:`apply_changes`) and for every point of a schedule.
_CROSS: Dict[str, Tuple[Callable, ...]] = {
    'controller': (_check_ltro,),
    'neural_observer': (),
    'plant_sim': (),
}


def check_cross(p, common: Optional['CommonParams'] = None, source: str = '<parameters>'):
    """Apply the cross-field rules of ``p``'s node; raise ParameterError on the first."""
    common = CommonParams() if common is None else common
    for node, (cls, _specs) in _CLASSES.items():
        if isinstance(p, cls):
            for rule in _CROSS.get(node, ()):
                rule(p, common, source)
            return
    raise TypeError(f'not an ndsmc params dataclass: {type(p).__name__}')


def apply_changes(p, changes: Mapping[str, Any], source: str = '<live change>',
                  common: Optional['CommonParams'] = None):
    """Return a live change: the params ``p`` with ``changes`` (ROS name -> value) applied.

    Validated with the start-up rules, cross-field ones included; nothing is applied
    unless everything is valid (the caller keeps ``p`` on an error).

    Raises
    ------
    ParameterError
        An unknown name, a read-only parameter (with the reason), a value breaking its
        rule, or a cross-field rule broken by the combination.
    """
    own = specs_of(p)
    checked = check_change(tuple(own) + COMMON_SPECS, changes, source)
    fields = {s.name: s.field for s in own}
    new = dataclasses.replace(p, **{fields[n]: v for n, v in checked.items()})
    check_cross(new, common, source)
    return new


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


def common_params(values: Optional[Mapping[str, Any]] = None, source: str = '<parameters>', *,
                  strict: bool = False) -> CommonParams:
    """Validate the common parameters (dt, a1, a2) out of ``values``.

    Other keys are ignored unless ``strict`` (the common section is merged into every
    node, so its values usually arrive together with a node's own).

    Raises
    ------
    ParameterError
    """
    return _build(COMMON_SECTION, values, source, strict)


def plant_params(values: Optional[Mapping[str, Any]] = None, source: str = '<parameters>', *,
                 strict: bool = True) -> PlantParams:
    """Validate the plant_sim parameters; missing ones take the paper defaults.

    With ``strict`` (default) a name that is neither a plant_sim, a common nor a ROS
    built-in parameter is refused (a typo must not silently fall back to a default).

    Raises
    ------
    ParameterError
    """
    return _build('plant_sim', values, source, strict)


def observer_params(values: Optional[Mapping[str, Any]] = None, source: str = '<parameters>', *,
                    strict: bool = True) -> ObserverParams:
    """Validate the neural_observer parameters (see :func:`plant_params`)."""
    return _build('neural_observer', values, source, strict)


def controller_params(values: Optional[Mapping[str, Any]] = None, source: str = '<parameters>', *,
                      strict: bool = True) -> ControllerParams:
    """Validate the controller parameters (see :func:`plant_params`)."""
    return _build('controller', values, source, strict)


def as_ros_values(p) -> Dict[str, Any]:
    """ROS parameter name -> value (lists for arrays) of a params dataclass."""
    for cls, specs in _CLASSES.values():
        if isinstance(p, cls):
            return {s.name: (list(getattr(p, s.field)) if s.type.endswith('_array')
                             else getattr(p, s.field)) for s in specs}
    raise TypeError(f'not an ndsmc params dataclass: {type(p).__name__}')


# ------------------------------------------------------ graph-level (node) settings
#
# What a node needs beyond the math: the input gates of ndsmc_core.inputs, the
# controller watchdog, the plant's start gate and schedulers, diagnostics. Declared by
# the nodes from SPECS like the rest, validated by the same ParamSpec rules (so a
# pre-flight check of a node's values covers them) and returned by node_settings() as
# a NodeSettings. Defaults: the limits are far above what any paper run reaches
# (ndsmc-sim, the three modes, both models, 10 s: |x1| <= 1.13, |x2| <= 7.7,
# |xhat| <= 6.8, |ghat| <= 4.9, |ghat'| <= 140, |ghat''| <= 14,500, |v| <= 126).

from . import topics as _topics  # noqa: E402  (the layouts name the topics; no cycle)

_LIMIT_RULE = '{n} finite numbers > 0 (|field| above its limit drops the message)'
_WHY_GRAPH = ('a graph-level setting of the node (input gates, watchdog, start-up, '
              'diagnostics): fixed when the node is configured; reconfigure the node '
              '(deactivate, cleanup, configure) to change it')
_GATE_SPECS: Tuple[ParamSpec, ...] = (
    ParamSpec('max_stamp_gap', 'float', 0.05,
              'Stamp gate: a stamp may advance by at most this plus the steady time elapsed '
              'since the last accepted message [s] (default 5 periods of dt); a bigger '
              'forward jump (e.g. a stamp of 1e12) is dropped and never becomes the '
              'reference.',
              'finite and > 0', positive=True, read_only=True, reason=_WHY_GRAPH, periods=5),
    ParamSpec('max_stamp_skip', 'float', 1.0,
              'Lost messages look like a forward jump: a jump of at most this [s] is taken '
              'once 3 consistent messages continue it and nothing else was accepted '
              'meanwhile (the 2 dropped before count as skip, not jump). A stray stream '
              'beside a live one never qualifies. 0: never.',
              'finite and >= 0', nonnegative=True, read_only=True, reason=_WHY_GRAPH),
    ParamSpec('resync_after_s', 'float', 0.5,
              'Re-synchronisation: when nothing was accepted for this long and the rejected '
              'stamps form one consistent stream (a driver restarted its clock, a bag '
              'loops), take it as the new reference and reset the integrators [s]; a '
              'persistent change is followed within this plus one period. 0: never.',
              'finite and >= 0', nonnegative=True, read_only=True, reason=_WHY_GRAPH),
    ParamSpec('max_interval_s', 'float', 0.05,
              'Never integrate over an interval longer than this [s] (default 5 periods of '
              'dt): a longer '
              'gap between two steps (a stalled driver, states lost) restarts the '
              'integrators cleanly at the measurement, keeping the learnt W, instead of '
              'one long Euler step (scripts/recovery_study.py, stalls in the first 2 s of '
              'a paper dsmc run: one step over 0.5 s lost the loop in 6 of 17 runs, the '
              "restart in none; without the ghat'' bound one over 0.2 s lost it in 8). The "
              "observer's first state counts from t = 0: a first stamp later than this "
              'joins a running loop (a respawn, a driver started earlier), and the '
              'estimate starts at the measured state, not at xhat0.',
              'finite and > 0', positive=True, read_only=True, reason=_WHY_GRAPH, periods=5),
    ParamSpec('state_limit', 'float_array', [1000.0, 1000.0],
              'Magnitude gate of /plant/state [x1, x2]: a state beyond it is dropped '
              '(paper runs: |x1| <= 1.13, |x2| <= 7.7).',
              _LIMIT_RULE.format(n='two'), length=2, positive=True,
              read_only=True, reason=_WHY_GRAPH),
)
_DIAG_SPEC = ParamSpec('diagnostics_period_s', 'float', 1.0,
                       'Period of /diagnostics [s].', 'finite and > 0', positive=True,
                       read_only=True, reason=_WHY_GRAPH)
_COMMAND_LIMIT = ParamSpec(
    'command_limit', 'float', 10000.0,
    'Magnitude gate of /controller/command: a command with |v| beyond it is dropped '
    '(paper runs: |v| <= 126; the controller saturates at v_max).',
    'finite and > 0', positive=True, read_only=True, reason=_WHY_GRAPH)

_ESTIMATE_LIMIT = ParamSpec(
    'estimate_limit', 'float_array', [1000.0, 1000.0, 1e4, 1e4, 1e8, 1e8, 1e12, 1e12],
    'Magnitude limit of /observer/estimate [x1hat, x2hat, g1hat, g2hat, g1hat_dot, '
    'g2hat_dot, g1hat_ddot, g2hat_ddot] (paper runs: 6.8, 6.8, 4.9, 4.9, 140, 140, '
    "14,500, 14,500; a jittered driver's short intervals make the derivatives, one-step "
    'differences, reach 1e7 in a normal run). controller: an estimate beyond it is '
    'dropped; neural_observer: an own estimate beyond it is not published and the '
    'observer restarts (diverged).',
    _LIMIT_RULE.format(n='eight'), length=8, positive=True, read_only=True, reason=_WHY_GRAPH)

_QOS_SPECS: Tuple[ParamSpec, ...] = (
    ParamSpec('qos_depth', 'int', 100,
              'History depth (keep last N) of the data topic subscriptions (1 s at 100 Hz: '
              'a node descheduled for 0.1-0.3 s on a loaded machine works off the backlog '
              'instead of losing the oldest states).',
              'an integer > 0', positive=True, read_only=True, reason=_WHY_GRAPH),
    ParamSpec('qos_publisher_depth', 'int', 1000,
              'History depth (keep last N) of the data topic publishers: how many '
              'unacknowledged messages a reliable writer keeps for a slow reader.',
              'an integer > 0', positive=True, read_only=True, reason=_WHY_GRAPH),
    ParamSpec('qos_reliability', 'str', 'reliable',
              'Reliability of the data topics (best_effort for a driver that offers only '
              'that).', 'one of reliable, best_effort', choices=('reliable', 'best_effort'),
              read_only=True, reason=_WHY_GRAPH),
)

GRAPH_SPECS: Dict[str, Tuple[ParamSpec, ...]] = {
    'plant_sim': (
        ParamSpec('wait_for', 'str_array', ['neural_observer', 'controller'],
                  'Nodes that must subscribe /plant/state before step 0 (each creates its '
                  'publishers first). An entry "" is ignored: [""] waits for nobody.',
                  'a list of node names', read_only=True, reason=_WHY_GRAPH),
        ParamSpec('wait_for_recorder', 'str', '',
                  'Name of a record-everything node (e.g. recorder): before step 0 it must '
                  'subscribe every topic that has a publisher. Empty: no recorder.',
                  'a node name or empty', read_only=True, reason=_WHY_GRAPH),
        ParamSpec('wait_timeout_s', 'float', 60.0,
                  'Give up (exit 1) if the graph is not ready after this long [s].',
                  'finite and >= 0', nonnegative=True, read_only=True, reason=_WHY_GRAPH),
        ParamSpec('settle_s', 'float', 1.5,
                  'The graph must stay unchanged this long before step 0 [s].',
                  'finite and >= 0', nonnegative=True, read_only=True, reason=_WHY_GRAPH),
        ParamSpec('command_timeout_s', 'float', 0.05,
                  'Real time: a held command older than this is stale [s] (default 5 '
                  'periods of dt).',
                  'finite and > 0', positive=True, read_only=True, reason=_WHY_GRAPH,
                  periods=5),
        ParamSpec('stale_command', 'str', 'hold',
                  'Real time, stale command: hold the last one or apply zero.',
                  'one of hold, zero', choices=('hold', 'zero'),
                  read_only=True, reason=_WHY_GRAPH),
        ParamSpec('lockstep_sync', 'str_array', [_topics.COMMAND.topic],
                  'Lockstep: topics whose message stamped t_k must have arrived before step '
                  'k+1 (the command always; add /observer/estimate in dsmc_ltro mode, where '
                  'the controller does not wait for the observer, so that it keeps pace).',
                  'ndsmc topics', choices=tuple(sorted(_topics.LAYOUTS)),
                  read_only=True, reason=_WHY_GRAPH),
        ParamSpec('lockstep_timeout_s', 'float', 10.0,
                  'Lockstep: abort (exit 1) when a command has not come for this long [s].',
                  'finite and > 0', positive=True, read_only=True, reason=_WHY_GRAPH),
        _COMMAND_LIMIT,
        _DIAG_SPEC,
    ) + _QOS_SPECS,
    'neural_observer': (
        ParamSpec('sync', 'str', 'auto',
                  "lockstep: always wait for the previous step's command; real_time: or "
                  'step with the latest command when the next state arrives first; auto: '
                  'lockstep when use_sim_time is true (the lockstep plant is the sim-time '
                  'source).', 'one of auto, real_time, lockstep',
                  choices=('auto', 'real_time', 'lockstep'), read_only=True, reason=_WHY_GRAPH),
    ) + _GATE_SPECS + (_ESTIMATE_LIMIT, _COMMAND_LIMIT, _DIAG_SPEC) + _QOS_SPECS,
    'controller': _GATE_SPECS + (
        _ESTIMATE_LIMIT,
        ParamSpec('input_timeout_s', 'float', 0.5,
                  'Watchdog (real time only): when no state/estimate pair was usable for '
                  'this long, publish safe_command on a steady timer and freeze the '
                  'controller states; on return re-initialise bumplessly [s] (0.5 s like '
                  "ros2_controllers' cmd_vel_timeout; a loaded machine stalls a process for "
                  '0.1-0.3 s now and then). 0: off.',
                  'finite and >= 0', nonnegative=True, read_only=True, reason=_WHY_GRAPH),
        ParamSpec('safe_command', 'float', 0.0,
                  'The command v the watchdog publishes while inputs are stale.',
                  'a finite number', read_only=True, reason=_WHY_GRAPH),
        _DIAG_SPEC,
    ) + _QOS_SPECS,
}
#: Managed-node setting of the loop nodes (lifecycle nodes; docs/nodes.md "Lifecycle").
AUTOSTART = ParamSpec(
    'autostart', 'bool', True,
    'Managed node: configure and activate at start (true), or stay unconfigured for an '
    'operator or a lifecycle manager (false; run_loop.sh --manual-lifecycle).',
    'true or false', read_only=True, reason='it acts at start-up')
for _node in ('plant_sim', 'neural_observer', 'controller'):
    GRAPH_SPECS[_node] = GRAPH_SPECS[_node] + (AUTOSTART,)
for _node, _extra in GRAPH_SPECS.items():
    SPECS[_node] = SPECS[_node] + _extra


class NodeSettings(Mapping):
    """Validated graph-level settings of one node.

    A read-only mapping with attribute access by field name (``s.max_stamp_gap``,
    ``s['max_stamp_gap']``).
    """

    def __init__(self, node_name: str, values: Mapping[str, Any]):
        self.node_name = node_name
        self._values = dict(values)

    def __getitem__(self, key):
        return self._values[key]

    def __iter__(self):
        return iter(self._values)

    def __len__(self):
        return len(self._values)

    def __getattr__(self, name):
        try:
            return self.__dict__['_values'][name]
        except KeyError:
            raise AttributeError(name) from None

    def __repr__(self):
        return f'NodeSettings({self.node_name!r}, {self._values!r})'


def node_settings(node_name: str, values: Optional[Mapping[str, Any]] = None,
                  source: str = '<parameters>') -> NodeSettings:
    """Validate the graph-level settings (:data:`GRAPH_SPECS`) of a node.

    Missing values take the defaults, those counted in periods at the ``dt`` of
    ``values`` (:meth:`ParamSpec.default_for`); other keys are ignored (the math
    parameters are validated by :func:`plant_params` and friends).

    Raises
    ------
    ParameterError
        Naming the source (file), parameter, value and rule.
    """
    values = {} if values is None else values
    origin = getattr(values, 'origin', {})
    out = {}
    dt = values.get('dt')
    for spec in GRAPH_SPECS[node_name]:
        raw = values[spec.name] if spec.name in values else spec.default_for(dt)
        out[spec.name] = spec.validate(raw, origin.get(spec.name, source))
    return NodeSettings(node_name, out)


# ---------------------------------------------------------------- recorder settings
#
# The recorder (ndsmc.recorder_node, docs/bags.md) is a node of the graph like the
# others: its settings are specs, declared with descriptors from them, validated by
# node_settings('recorder', ...) and listed in the docs/nodes.md table. It has no math
# parameters and no common ('/**') ones.

RECORDER = 'recorder'
_WHY_RECORDER = ('the recorder takes its settings at start-up, like ros2 bag record; '
                 'restart it to change them')


def _check_regex(value, _source):
    import re
    if value:
        try:
            re.compile(value)
        except re.error as exc:
            raise ValueError(f'not a regular expression ({exc})') from None


def _check_key_values(items, _source):
    for item in items:
        key, sep, _value = item.partition('=')
        if not sep or not key.strip():
            raise ValueError(f"entry {item!r} is not 'key=value'")


def _check_files(items, _source):
    for item in items:
        if not pathlib.Path(item).is_file():
            raise ValueError(f'entry {item!r} is not a readable file')


RECORDER_SPECS: Tuple[ParamSpec, ...] = (
    ParamSpec('output', 'str', '',
              'Bag directory to create (e.g. bags/<run name>); empty: '
              'bags/rosbag2_<UTC date_time>.',
              'a path that does not exist yet, or empty', read_only=True,
              reason=_WHY_RECORDER),
    ParamSpec('topics', 'str_array', [],
              'Record exactly these topics (plus the regex matches); with an empty regex '
              'and no topics: every topic (ros2 bag record -a).',
              'a list of topic names', read_only=True, reason=_WHY_RECORDER),
    ParamSpec('regex', 'str', '',
              'Record the topics matching this regular expression (re.search).',
              'a Python regular expression, or empty', read_only=True,
              reason=_WHY_RECORDER, check=_check_regex),
    ParamSpec('exclude', 'str', '',
              'Leave out the topics matching this regular expression (re.search).',
              'a Python regular expression, or empty', read_only=True,
              reason=_WHY_RECORDER, check=_check_regex),
    ParamSpec('include_hidden', 'bool', False,
              'Also record hidden topics (a name part starting with _).',
              'true or false', read_only=True, reason=_WHY_RECORDER),
    ParamSpec('custom_data', 'str_array', [],
              "'key=value' strings stored in the bag's custom_data (e.g. mode=dsmc).",
              "a list of 'key=value' strings with a non-empty key", read_only=True,
              reason=_WHY_RECORDER, check=_check_key_values),
    ParamSpec('params_files', 'str_array', [],
              "The run's parameter files; each file's text goes into custom_data as "
              "'params:<path>'.", 'a list of readable files', read_only=True,
              reason=_WHY_RECORDER, check=_check_files),
    ParamSpec('rotate_s', 'float', 5.0,
              'Finish the open part and start the next one every rotate_s wall seconds '
              '[s]; 0: one part only.', 'finite and >= 0', nonnegative=True,
              read_only=True, reason=_WHY_RECORDER),
    ParamSpec('discovery_s', 'float', 0.5,
              'Period of topic discovery [s, wall clock].', 'finite and > 0', positive=True,
              read_only=True, reason=_WHY_RECORDER),
    ParamSpec('period_s', 'float', 0.01,
              "Nominal period of the periodic topics for the gap report [s] (the run's dt: "
              'run_loop.sh passes it; the recorder has no dt of its own).',
              'finite and > 0', positive=True, read_only=True, reason=_WHY_RECORDER,
              periods=1),
    ParamSpec('depth', 'int', 1000,
              'Subscription history depth (keep last N).', 'an integer > 0', positive=True,
              read_only=True, reason=_WHY_RECORDER),
    ParamSpec('start_paused', 'bool', False,
              'Start without writing until ~/resume is called.', 'true or false',
              read_only=True, reason=_WHY_RECORDER),
)
SPECS[RECORDER] = RECORDER_SPECS
GRAPH_SPECS[RECORDER] = RECORDER_SPECS
#: Every node with specs: the loop nodes, then the recorder.
ALL_NODES = NODE_NAMES + (RECORDER,)


def qos_overrides_refusal(origin: str, name: str, node_name: str) -> str:
    """Return the refusal of a ``qos_overrides.*`` parameter (rclpy's QosOverridingOptions).

    The nodes do not take them: their QoS is set by their own specs. The same text for
    the node and the pre-flight check.
    """
    if node_name == RECORDER:
        instead = ("its subscriptions take the publishers' QoS (as rosbag2's recorder) with "
                   'the history depth of depth')
    else:
        instead = 'set qos_depth, qos_publisher_depth or qos_reliability instead'
    return (f"{origin}: parameter '{name}' is refused: qos_overrides (QosOverridingOptions) "
            f'are not supported by the ndsmc nodes; {instead} (docs/nodes.md)')


_BUILDERS = {'plant_sim': plant_params, 'neural_observer': observer_params,
             'controller': controller_params}


def validate_node(node_name: str, values: Optional[Mapping[str, Any]] = None,
                  source: str = '<parameters>') -> Dict[str, Any]:
    """Every rule a node applies to its parameters, without starting it (pre-flight).

    Runs :func:`common_params`, the node's builder (strict: unknown names refused) and
    :func:`node_settings`. plant_sim's ``duration`` 0 (run until stopped) is accepted
    as the node accepts it.

    Returns
    -------
    dict
        ``common``, ``params`` (the node's dataclass) and ``settings`` (for the
        recorder only ``settings``; the others are None).

    Raises
    ------
    ParameterError
        The first broken rule, with the message the node gives.
    """
    values = ParamValues({} if values is None else values,
                         origin=getattr(values, 'origin', {}))
    if node_name == RECORDER:       # settings only: no math, no common parameters
        return {'common': None, 'params': None,
                'settings': node_settings(node_name, values, source)}
    if node_name == 'plant_sim' and values.get('duration') == 0:
        values['duration'] = defaults('plant_sim')['duration']
    return {'common': common_params(values, source),
            'params': _BUILDERS[node_name](values, source),
            'settings': node_settings(node_name, values, source)}
