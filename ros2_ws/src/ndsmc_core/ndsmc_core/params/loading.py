"""Loading and building parameters: files, dataclasses, live changes, pre-flight.

ROS 2 parameter files, the node dataclasses with the cross-field rules, live changes,
the graph-level settings, the pre-flight check of a node.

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
import pathlib
from typing import Any, Callable, Dict, Iterable, Mapping, Optional, Tuple, Union

import numpy as np
import yaml

from .engine import check_change, ParameterError, specs_of
from .paper import (_CLASSES, check_model_params, COMMON_SECTION, COMMON_SPECS, CommonParams,
                    ControllerParams, defaults, GRAPH_SPECS, LTRO_RULE, ObserverParams,
                    PLANT_PREFIX, PlantParams, RECORDER, ROS_BUILTIN, SPECS, VIEWER)
from .. import linalg
from ..ltro import ltro_gains, LTRO_MATRICES


class ParamValues(dict):
    """A dict of ROS parameter name -> value that remembers which file set each one."""

    def __init__(self, *args, origin: Optional[Mapping[str, str]] = None, **kwargs):
        super().__init__(*args, **kwargs)
        self.origin: Dict[str, str] = dict(origin or {})


def flatten(section: Mapping, prefix: str, out: Dict[str, Any]) -> None:
    """Put the values of a ``ros__parameters`` mapping into ``out`` by dotted name."""
    for key, value in section.items():
        name = f'{prefix}{key}'
        if isinstance(value, Mapping):
            flatten(value, name + '.', out)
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
    texts = []
    for path in files:
        path = str(path)
        try:
            with open(path, encoding='utf-8') as fh:
                texts.append((path, fh.read()))
        except OSError as exc:
            raise ParameterError(f'{path}: cannot read parameter file: {exc.strerror}') from None
    return load_texts(texts, node_name)


def load_texts(texts: Iterable[Tuple[str, str]], node_name: str) -> ParamValues:
    """Merge what applies to one node from parameter files given as texts.

    ``texts`` are ``(source, YAML text)`` pairs in the order ROS takes the files (later
    values win; in each, the ``/**`` section first, then the node's own): what
    :func:`load` reads from disk, or the files a bag's ``custom_data`` holds
    (``params:<path>``, in the order the run gave them). ``.origin`` names the source.

    Raises
    ------
    ParameterError
        If a text is not YAML or does not have the ``ros__parameters`` layout.
    """
    sections = (COMMON_SECTION,) if node_name == COMMON_SECTION else (
        COMMON_SECTION,) + _node_keys(node_name)
    values = ParamValues()
    for path, text in texts:
        try:
            doc = yaml.safe_load(text)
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
            flatten(node['ros__parameters'], '', flat)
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
    plant_own = node_name == 'plant_sim'
    if strict:
        known = own | {s.name for s in SPECS.get(node_name, ())} | {
            s.name for s in COMMON_SPECS} | set(ROS_BUILTIN)
        for name in values:
            if name not in known and not name.startswith('qos_overrides.') and not (
                    plant_own and name.startswith(PLANT_PREFIX)):
                where = origin.get(name, source)
                raise ParameterError(
                    f"{where}: parameter '{name}' = {values[name]!r} is refused: unknown "
                    f"parameter (rule: one of {', '.join(sorted(own))})")
    kwargs = {}
    for spec in specs:
        if spec.name in values:
            kwargs[spec.field] = spec.validate(values[spec.name],
                                               origin.get(spec.name, source))
    if plant_own:   # the plant's own parameters, by the specs of its model
        kwargs['model_params'] = check_model_params(
            kwargs.get('model', cls.model),
            {n[len(PLANT_PREFIX):]: v for n, v in values.items() if n.startswith(PLANT_PREFIX)},
            lambda name: origin.get(name, source))
    out = cls(**kwargs)
    if node_name != COMMON_SECTION and _CROSS.get(node_name):
        check_cross(out, common_params(values, source), source)
    return out


# ----------------------------------------------------------------- cross-field rules

def _check_ltro(p, common, source: str) -> None:
    """phi, mu (controller) and dt (common): the Euler-stepped LTRO must be stable."""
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
            rad = float(max(abs(np.linalg.eigvals(np.array(M)))))
            raise ParameterError(
                f"{source}: parameters 'ltro.phi' = {p.ltro_phi!r}, 'ltro.mu' = "
                f"{p.ltro_mu!r} with 'dt' = {common.dt!r} are refused: the LTRO of X{i} "
                f'stepped at dt is unstable (spectral radius {rad:.4g}; rule: {LTRO_RULE})')


def _check_predict(p, common, source: str) -> None:
    """predict.model and mode: dsmc_ltro has no predictor (its LTRO is driven by u')."""
    if p.predict_model != 'none' and p.mode == 'dsmc_ltro':
        raise ParameterError(
            f"{source}: parameter 'predict.model' = {p.predict_model!r} with 'mode' = "
            "'dsmc_ltro' is refused: the LTRO's model is driven by the law's u', not by "
            "the command in force, so it cannot predict the state at the command's "
            'arrival (rule: predict.model observer only with mode smc or dsmc)')


#: Rules that involve several parameters, per node: f(params, common, source) raises.
#: The same rules run at start-up (:func:`controller_params` ...), for every live change
#: (:func:`apply_changes`) and for every point of a schedule.
_CROSS: Dict[str, Tuple[Callable, ...]] = {
    'controller': (_check_ltro, _check_predict),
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
            out = {s.name: (list(getattr(p, s.field)) if s.type.endswith('_array')
                            else getattr(p, s.field)) for s in specs}
            out.update((PLANT_PREFIX + n, v) for n, v in getattr(p, 'model_params', ()))
            return out
    raise TypeError(f'not an ndsmc params dataclass: {type(p).__name__}')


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
        recorder and the viewer only ``settings``; the others are None).

    Raises
    ------
    ParameterError
        The first broken rule, with the message the node gives.
    """
    values = ParamValues({} if values is None else values,
                         origin=getattr(values, 'origin', {}))
    if node_name in (RECORDER, VIEWER):   # settings only: no math, no common parameters
        return {'common': None, 'params': None,
                'settings': node_settings(node_name, values, source)}
    if node_name == 'plant_sim' and values.get('duration') == 0:
        values['duration'] = defaults('plant_sim')['duration']
    return {'common': common_params(values, source),
            'params': _BUILDERS[node_name](values, source),
            'settings': node_settings(node_name, values, source)}
