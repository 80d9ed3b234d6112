"""The parameters of the paper (Section 7) as specs, and every node's specs, complete.

One frozen dataclass per component holds the defaults, the paper's values except for
the observer design of :func:`paper_overlay` (whose specs carry the paper's value as
``paper``); they are the single source of truth, ``config/*.yaml`` repeat them with
units and equation numbers and ``config/variants/paper.yaml`` the paper's values (a
test checks that they agree). Every parameter has a :class:`ParamSpec` in
:data:`SPECS`, keyed by node name, which is what the ROS nodes declare: the math ones
here, the graph-level ones of :mod:`~ndsmc_core.params.graph` and the recorder's of
:mod:`~ndsmc_core.params.recorder`. Dataclass field names are the ROS names with ``.``
replaced by ``_`` (``smc.k`` -> ``smc_k``).
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable, Dict, Optional, Tuple

from . import graph, recorder, schedule_entries, viewer
from .engine import DT, ParameterError, ParamSpec, spec_dataclass
from ..plants import BUILTIN, check_model, Plant, PlantError, resolve

COMMON_SECTION = '/**'
MODES = ('smc', 'dsmc', 'dsmc_ltro')
LAWS = ('lyapunov', 'paper')
#: Observer start-up: xhat(0) = xhat0 (the paper) or the first measured state.
STARTS = ('fixed', 'measured')
#: How the observer differentiates W' for ghat'': one-step difference (the paper's
#: configuration) or Levant's robust exact differentiator (docs/method.md).
DERIVATIVES = ('difference', 'levant')
#: The built-in plant models (ndsmc_core.plants; plug-ins add more, docs/plants.md).
MODELS = tuple(BUILTIN)
#: The paper's plants (Eq. 79 and Eq. 78), which its gains are tuned for.
PAPER_MODELS = ('improved', 'original')
TIMINGS = ('real_time', 'lockstep')
SWITCHINGS = ('sign', 'sat', 'tanh')
#: The controllers' latency predictor: none (the paper) or the observer's model.
PREDICTS = ('none', 'observer')

#: Parameters ROS itself gives every node; accepted and ignored by the validators.
ROS_BUILTIN = ('use_sim_time', 'start_type_description_service')

# Why a parameter is read-only (quoted in its descriptor and in every refusal).
_WHY_DT = ('the step of the plant, the timers and every integrator is fixed for a run; '
           'restart the nodes to change it')
_WHY_A = ('a1, a2 enter the plant input of the controller and the model of the observer '
          '(A, P); they must change in every node at once, so only at start-up')
_WHY_PLANT = 'the simulated plant is fixed for a run (restart plant_sim)'
_WHY_X0 = 'an initial state only matters at the start of a run'
_WHY_DURATION = 'the run length is fixed at start (the recorder and analysis count on it)'
_WHY_TIMING = 'the stepping of the graph (timer or lockstep) is chosen at start-up'
LTRO_RULE = ('the LTRO error dynamics E - L G stepped by forward Euler at dt must be '
             'stable (spectral radius of I + dt (E - L G) < 1, Eq. 63-67)')


def parse_schedule(entries, source: str = '<schedule>'):
    """Parse and check the entries of a ``schedule`` parameter, each on its own.

    :func:`ndsmc_core.params.schedule_entries.parse` with the specs of every node.
    """
    return schedule_entries.parse(entries, source, SPECS, COMMON_SPECS)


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
              check=lambda v, source: parse_schedule(v, source)),
)

PLANT_SPECS: Tuple[ParamSpec, ...] = (
    ParamSpec('model', 'str', 'improved',
              "Plant (docs/plants.md): 'improved' Duffing-Holmes with mismatched "
              "g1 = x1 sin x2 (Eq. 79), 'original' (Eq. 78, read as Eq. 79 without g1), "
              "'pendulum', 'van_der_pol', a name registered under the entry-point group "
              "ndsmc.plants, or 'package.module:ClassName' of a plant on the Python path.",
              'a built-in plant (' + ', '.join(MODELS) + '), a registered name or '
              'package.module:ClassName of an ndsmc_core.plants.Plant whose g gives two '
              'finite numbers', read_only=True, reason=_WHY_PLANT, check=check_model),
    ParamSpec('x0', 'float_array', [-1.0, 3.0],
              'Initial state [x1, x2] (Section 7).',
              'two finite numbers', length=2, read_only=True, reason=_WHY_X0),
    ParamSpec('mismatched', 'bool', True,
              "Include the plant's mismatched uncertainty g1 (Eq. 79: x1 sin x2).",
              'true or false', read_only=True, reason=_WHY_PLANT),
    ParamSpec('matched', 'bool', True,
              "Include the plant's matched uncertainty g2 (Eq. 79: x1 - x1^3 - 0.5 x2 + "
              '1.3 cos t).',
              'true or false', read_only=True, reason=_WHY_PLANT),
    ParamSpec('mismatched_scale', 'float', 1.0,
              'Amplitude of the mismatched uncertainty, g1 -> a g1 (Eq. 79: 1; for '
              'robustness studies).', 'finite and >= 0', nonnegative=True, read_only=True,
              reason=_WHY_PLANT),
    ParamSpec('matched_scale', 'float', 1.0,
              'Amplitude of the matched uncertainty, g2 -> a g2 (Eq. 79: 1; for robustness '
              'studies).', 'finite and >= 0', nonnegative=True,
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
    ParamSpec('eta', 'float', 10.0,
              'Learning rate eta of the update law (Eq. 17; not given in the paper).',
              'finite and > 0', positive=True, paper=2.0),
    ParamSpec('rho', 'float', 10.0,
              'Leakage (e-modification) gain rho of the update law (Eq. 17; not given in the '
              'paper).', 'finite and >= 0', nonnegative=True, paper=3.0),
    ParamSpec('Q', 'float_array', [20.0, 30.0],
              'Diagonal of Q in A^T P + P A = -Q (Eq. 7, Eq. 80); P enters the lyapunov law.',
              'two finite numbers > 0 (Q positive definite)', length=2, positive=True),
    ParamSpec('xhat0', 'float_array', [0.0, 0.0],
              'Initial state estimate xhat(0) (W(0) = 0).', 'two finite numbers', length=2,
              read_only=True, reason=_WHY_X0),
    # Beyond the paper (docs/method.md, "A neural observer that converges everywhere").
    ParamSpec('start', 'str', 'measured',
              "Start-up of the estimate: 'fixed' xhat(0) = xhat0 (the paper) or 'measured' "
              'xhat(0) = the first measured x, so the weight law starts without the '
              'initial error x(0) - xhat0.', 'one of fixed, measured', choices=STARTS,
              read_only=True, reason=_WHY_X0, paper='fixed'),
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
    ParamSpec('derivative', 'str', 'difference',
              "How W'' (in ghat'') is obtained from W': 'difference', the one-step "
              "difference quotient (W'_k - W'_{k-1}) / h, or 'levant', Levant's robust "
              "exact differentiator of W' with the measured step, implicit Euler "
              "(gain levant.L); ghat' is the same with both.",
              'one of difference, levant', choices=DERIVATIVES, read_only=True,
              reason="the differentiator's state starts with the run"),
    ParamSpec('levant.L', 'float', 100.0,
              "Gain L of the levant derivative: the bound on |W'''| it assumes (per weight); "
              "it also bounds how fast its W'' can change (1.1 L). Unused by difference.",
              'finite and > 0', positive=True),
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
              + LTRO_RULE, positive=True),
    ParamSpec('ltro.mu', 'float', 1.0,
              'LTRO Riccati weight mu; L = P G^T / mu (Eq. 66-67, Section 7).',
              'finite and > 0; with phi and dt: ' + LTRO_RULE, positive=True),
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
    # Beyond the paper (docs/method.md, "A predictor for the command latency").
    ParamSpec('predict.model', 'str', 'none',
              "Latency predictor: 'none' (the paper) or 'observer', the law evaluated at "
              "the state predicted predict.latency_s ahead by the observer's model with "
              'the command in force (smc, dsmc; not dsmc_ltro).',
              'one of none, observer; observer not with mode dsmc_ltro', choices=PREDICTS),
    ParamSpec('predict.latency_s', 'float', 0.0,
              'Expected command latency tau [s] the predictor looks ahead (from a sample '
              'to the arrival of its command at the plant); 0 = no prediction. Unused by '
              'predict.model none.', 'finite and >= 0', nonnegative=True),
)

RECORDER = recorder.RECORDER
VIEWER = viewer.VIEWER
NODE_NAMES = ('plant_sim', 'neural_observer', 'controller')
#: Every node with specs: the loop nodes, then the recorder and the viewer.
ALL_NODES = NODE_NAMES + (RECORDER, VIEWER)
#: Graph-level settings per node (the recorder's and the viewer's are all they have).
GRAPH_SPECS: Dict[str, Tuple[ParamSpec, ...]] = {**graph.LOOP_GRAPH_SPECS,
                                                 RECORDER: recorder.RECORDER_SPECS,
                                                 VIEWER: viewer.VIEWER_SPECS}
#: Specs per node name, complete: the common ('/**') ones; a loop node's common, own and
#: graph-level ones; the recorder's; the viewer's.
SPECS: Dict[str, Tuple[ParamSpec, ...]] = {
    COMMON_SECTION: COMMON_SPECS,
    'plant_sim': COMMON_SPECS + PLANT_SPECS + GRAPH_SPECS['plant_sim'],
    'neural_observer': COMMON_SPECS + OBSERVER_SPECS + GRAPH_SPECS['neural_observer'],
    'controller': COMMON_SPECS + CONTROLLER_SPECS + GRAPH_SPECS['controller'],
    RECORDER: recorder.RECORDER_SPECS,
    VIEWER: viewer.VIEWER_SPECS,
}


def owner_of(name: str) -> Optional[str]:
    """Return the node whose own (non-common) parameter ``name`` is, or None."""
    for node in NODE_NAMES:
        if any(s.name == name for s in SPECS[node] if s not in COMMON_SPECS):
            return node
    if any(s.name == name for s in COMMON_SPECS):
        return COMMON_SECTION
    return None


def _A(self) -> Tuple[Tuple[float, float], Tuple[float, float]]:
    """Return A = [[0, 1], [-a1, -a2]] of x' = A x + B u + g (Eq. 5)."""
    return ((0.0, 1.0), (-self.a1, -self.a2))


CommonParams = spec_dataclass(
    'CommonParams', COMMON_SPECS,
    'Parameters every node shares (the ``/**`` section): dt, the state feedback and the '
    'schedule.', {'A': property(_A)})
#: The namespace of a plant's own parameters on plant_sim: ``plant.NAME`` (in YAML
#: ``plant: {NAME: value}``); docs/plants.md.
PLANT_PREFIX = 'plant.'
#: The types a plant's own parameter may have: one number or switch per run, so that the
#: batch engine can give each member its own value.
PLANT_PARAM_TYPES = ('float', 'int', 'bool')


def model_specs(model: str) -> Tuple[ParamSpec, ...]:
    """Return the specs of the plant ``model``'s own parameters as plant_sim declares them.

    They are the plant class's ``params``, named ``plant.NAME`` and read-only (a plant is
    fixed for a run).

    Raises
    ------
    PlantError
        ``model`` names no plant, or its ``params`` break the contract.
    """
    out = []
    for spec in resolve(model).params:
        name = getattr(spec, 'name', '')
        if not (isinstance(spec, ParamSpec) and spec.type in PLANT_PARAM_TYPES
                and name.isidentifier() and not hasattr(Plant, name)):
            raise PlantError(
                f'plant model {model!r}: its params must be ndsmc_core.params.ParamSpec of '
                f'type {", ".join(PLANT_PARAM_TYPES)}, each named by an identifier that is '
                f'not an attribute of Plant; got {name or spec!r}')
        out.append(dataclasses.replace(spec, name=PLANT_PREFIX + name, read_only=True,
                                       reason=spec.reason or _WHY_PLANT))
    return tuple(out)


def declared_model_specs(model: Any) -> Tuple[ParamSpec, ...]:
    """Return the plant's own parameters that plant_sim declares for ``model``.

    :func:`model_specs`; none where ``model`` names no plant or breaks the contract: the
    node's configure (and the pre-flight) then refuse the model with the core's message.
    """
    try:
        return model_specs(model)
    except PlantError:
        return ()


def check_model_params(model: str, given: Any,
                       source_of: Callable[[str], str] = lambda name: 'PlantParams(...)'
                       ) -> Tuple[Tuple[str, Any], ...]:
    """Return the plant's own parameters, validated: (NAME, value) of each, in spec order.

    Parameters
    ----------
    model : str
        The plant.
    given : mapping or pairs
        NAME (without ``plant.``) -> value; the rest take the plant's defaults.
    source_of : callable
        ``plant.NAME`` -> where its value came from, for the messages.

    Raises
    ------
    ParameterError
        An unknown name or a value breaking its spec (source, parameter, value, rule).
    """
    try:
        given = dict(given)
    except (TypeError, ValueError):
        raise ParameterError(f"{source_of('plant')}: the plant's parameters {given!r} are "
                             'refused: expected NAME -> value pairs') from None
    try:
        specs = {s.name[len(PLANT_PREFIX):]: s for s in model_specs(model)}
    except PlantError as exc:
        raise ParameterError(f"{source_of('model')}: parameter 'model' = {model!r} is "
                             f'refused: {exc}') from None
    for name, value in given.items():
        if name not in specs:
            raise ParameterError(
                f"{source_of(PLANT_PREFIX + str(name))}: parameter '{PLANT_PREFIX}{name}' = "
                f'{value!r} is refused: unknown parameter of plant {model!r} (rule: '
                f"{', '.join(specs) if specs else 'it has no parameters of its own'})")
    return tuple((name, spec.validate(given.get(name, spec.default), source_of(spec.name)))
                 for name, spec in specs.items())


def _model_params(p, given) -> Tuple[Tuple[str, Any], ...]:
    return check_model_params(p.model, given)


PlantParams = spec_dataclass(
    'PlantParams', PLANT_SPECS,
    'The plant (``model``, docs/plants.md), its initial state, switches and the run '
    "length; ``model_params`` the plant's own parameters (``plant.NAME`` on plant_sim) "
    'as (NAME, value) pairs in the order of its specs.',
    extra=('model_params', (), _model_params))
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


def defaults(node_name: str) -> Dict[str, Any]:
    """Return the defaults of a node (including the common ones), by ROS name."""
    return {s.name: s.default for s in SPECS[node_name]}


def paper_overlay() -> Dict[str, Dict[str, Any]]:
    """Return the paper's values where the defaults differ: node -> {ROS name: value}.

    The project's default observer design differs from the paper's configuration in a
    few parameters (docs/method.md, "The default observer"); these values give the
    paper's back (``config/variants/paper.yaml``, written from them by configgen).
    """
    out: Dict[str, Dict[str, Any]] = {}
    for node in (COMMON_SECTION,) + ALL_NODES:
        for s in SPECS[node]:
            if s.paper is not None and (node == COMMON_SECTION or s not in COMMON_SPECS):
                out.setdefault(node, {})[s.name] = s.paper
    return out


def paper_params(node_name: str, params):
    """Return ``params`` (a node's dataclass) with the paper's values of :func:`paper_overlay`."""
    over = paper_overlay().get(node_name, {})
    fields = {f.name for f in dataclasses.fields(params)}
    return dataclasses.replace(params, **{k.replace('.', '_'): v for k, v in over.items()
                                          if k.replace('.', '_') in fields})
