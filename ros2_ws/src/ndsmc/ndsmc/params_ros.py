"""ROS parameters of the loop nodes, declared from ``ndsmc_core.params.SPECS``.

Every parameter a core component takes is declared with a descriptor generated from
its ``ParamSpec``: type, the description with its unit, ``Live`` or ``Read-only`` with
the reason, the rule (``additional_constraints``) and for scalar numbers a
``floating_point_range`` / ``integer_range``. Values are read back and turned into the
core dataclass by the core validator, which is the one place the rules live. Live
parameters are changed through the standard parameter services (what ``ros2 param set``
calls): :func:`live_parameters` validates a change with the core's start-up rules and
hands it to the node, which applies it at its next step; a refusal returns the core's
reason in the ``SetParametersResult``; a change rclpy's descriptor checks would refuse
(read-only, another type, out of range) is refused ahead of them with the core's message
too, so that every refusal reaches the node's change log.

The values and the set of overrides are rclpy's (``--params-file``, ``-p``, launch,
composition's parameter_overrides); the command line is read only to name the file a
bad value came from in a message. ``qos_overrides.*`` (rclpy's QosOverridingOptions) is
refused by name: the nodes' QoS is set by ``qos_depth``, ``qos_publisher_depth`` and
``qos_reliability``. A rejected value raises ``ConfigError`` with the core's
message (source file, parameter, value, rule); the node's main() logs it and exits with
status 2 before any publisher exists.

The "source" of the values is what the user passed: the files after ``--params-file``
in the command line and the ``-p name:=value`` overrides.
"""

from __future__ import annotations

import sys
from typing import Dict, Iterable, List, Optional, Sequence

from ndsmc_core import preflight
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType)
from rclpy.exceptions import (InvalidParameterTypeException, InvalidParameterValueException,
                              ParameterException)

__all__ = ['ConfigError', 'params_files_from_argv', 'overrides_from_argv', 'source_text',
           'origins', 'declare_specs', 'declare_extra', 'check_unknown',
           'refuse_runtime_changes', 'build', 'descriptor', 'live_parameters', 'stop_live']


class ConfigError(ValueError):
    """Invalid node configuration; the message names the parameter."""


def params_files_from_argv(argv: Optional[Sequence[str]] = None) -> List[str]:
    """Return the files given after ``--params-file`` in the ROS arguments."""
    return preflight.parse_ros_args(sys.argv if argv is None else argv)[0]


def overrides_from_argv(argv: Optional[Sequence[str]] = None,
                        node_name: Optional[str] = None) -> List[str]:
    """Names of the parameters set with ``-p [node:]name:=value`` / ``--param``.

    With ``node_name``, only the overrides that apply to that node: unqualified ones
    (``/**``) and those qualified with its name.
    """
    return [name for name, _q in _overrides(argv, node_name)]


def _overrides(argv, node_name):
    """(name, qualified) of the overrides that apply to ``node_name`` (all with None)."""
    _files, overrides = preflight.parse_ros_args(sys.argv if argv is None else argv)
    return [(name, target not in ('', '**')) for target, name, _v in overrides
            if node_name is None or preflight.applies_to(target, node_name)]


def source_text(argv: Optional[Sequence[str]] = None) -> str:
    """Return a human-readable source of the parameter values, for error messages."""
    files = params_files_from_argv(argv)
    over = overrides_from_argv(argv)
    parts = []
    if files:
        parts.append('params files ' + ', '.join(files))
    if over:
        parts.append('-p overrides of ' + ', '.join(over))
    return ' and '.join(parts) if parts else 'built-in defaults'


_TYPE_NAMES = {
    ParameterType.PARAMETER_BOOL: 'bool', ParameterType.PARAMETER_INTEGER: 'integer',
    ParameterType.PARAMETER_DOUBLE: 'double', ParameterType.PARAMETER_STRING: 'string',
    ParameterType.PARAMETER_DOUBLE_ARRAY: 'double array',
    ParameterType.PARAMETER_INTEGER_ARRAY: 'integer array',
    ParameterType.PARAMETER_STRING_ARRAY: 'string array',
    ParameterType.PARAMETER_BOOL_ARRAY: 'bool array',
}


def _ros_default(spec, dt=None):
    """Return the spec's default (at ``dt``, for one counted in periods) in its ROS type."""
    default = spec.default_for(dt)
    if spec.type == 'float':
        return float(default)
    if spec.type == 'float_array':
        return [float(v) for v in default]
    if spec.type == 'str_array':
        return [str(v) for v in default]
    return default


def descriptor(spec) -> ParameterDescriptor:
    """Return the ROS descriptor of a core ParamSpec (type, live/read-only, rule, range)."""
    d = ParameterDescriptor(
        description=spec.describe(), additional_constraints=spec.rule,
        type=getattr(ParameterType, spec.ros_type), read_only=bool(spec.read_only))
    rng = spec.ros_range()
    if rng is not None and spec.type == 'float':
        d.floating_point_range = [FloatingPointRange(from_value=rng[0], to_value=rng[1],
                                                     step=0.0)]
    elif rng is not None and spec.type == 'int':
        d.integer_range = [IntegerRange(from_value=rng[0], to_value=rng[1], step=1)]
    return d


_descriptor = descriptor


def _declare(node, name, default, descriptor, source) -> object:
    try:
        if isinstance(default, list) and not default:
            # rclpy would type [] as a byte array: declare the type, default unset.
            from rclpy.parameter import Parameter
            ptype = Parameter.Type(descriptor.type)
            value = node.declare_parameter(name, ptype, descriptor).value
            return [] if value is None else value
        return node.declare_parameter(name, default, descriptor).value
    except InvalidParameterTypeException as exc:
        got = _override_value(node, name)
        want = _TYPE_NAMES.get(descriptor.type, str(descriptor.type))
        hint = (' (write numbers with a decimal point, e.g. 2.0)'
                if want.startswith('double') else '')
        raise ConfigError(
            f"{source}: parameter '{name}' = {got!r} is refused: not a {want}{hint}") from exc
    except (InvalidParameterValueException, ParameterException) as exc:
        raise ConfigError(f"{source}: parameter '{name}' is refused: {exc}") from exc


def _override_value(node, name):
    # rclpy keeps the overrides it parsed from --params-file / -p; read for the message.
    over = getattr(node, '_parameter_overrides', {}).get(name)
    return None if over is None else over.value


def origins(node_name: str, argv: Optional[Sequence[str]] = None) -> Dict[str, str]:
    """Parameter name -> where its value came from (a params file or the -p override)."""
    from ndsmc_core import params
    argv = list(sys.argv if argv is None else argv)
    out: Dict[str, str] = {}
    files = params_files_from_argv(argv)
    if files:
        try:
            out.update(params.load(files, node_name).origin)
        except params.ParameterError:
            pass  # rcl parsed the files already; a message without the file name will do
    for name in overrides_from_argv(argv, node_name):
        out[name] = f'command line (-p {name}:=...)'
    return out


def declare_specs(node, specs: Iterable, source: Optional[str] = None):
    """Declare one ROS parameter per core ParamSpec.

    Returns
    -------
    ndsmc_core.params.ParamValues
        Name -> value, with ``.origin`` telling the core validators which file (or -p)
        set each value, so that their ParameterError names it.
    """
    from ndsmc_core import params
    where = origins(node.get_name())
    values = params.ParamValues()
    for spec in specs:
        origin = where.get(spec.name, source or 'defaults')
        over = _override_value(node, spec.name)
        if over is not None and spec.type in ('float', 'int') and spec.ros_range() and \
                not (spec.open_ended and over == 0):
            # The core's message, not rclpy's range refusal (the same as the pre-flight's).
            try:
                spec.validate(over, origin)
            except params.ParameterError as exc:
                raise ConfigError(str(exc)) from None
        # 'dt' (a common parameter) is declared before the settings counted in periods
        values[spec.name] = _declare(node, spec.name, _ros_default(spec, values.get('dt')),
                                     _descriptor(spec), origin)
        if spec.name in where:
            values.origin[spec.name] = where[spec.name]
    return values


def check_unknown(node, node_name: str, argv: Optional[Sequence[str]] = None) -> None:
    """Refuse a parameter meant for this node that the node does not declare.

    rclpy ignores such overrides silently; a typo (``etaa``) would then run with the
    default, which is exactly what must not happen. Meant for this node: set in its own
    section of a params file or with ``-p <node>:name:=...``. A name only in a ``/**``
    section or an unqualified ``-p`` (which apply to every node) is warned about.
    """
    from ndsmc_core import params
    argv = list(sys.argv if argv is None else argv)
    where = origins(node_name, argv)
    shared = set()
    files = params_files_from_argv(argv)
    if files:
        try:
            shared = set(params.load(files, params.COMMON_SECTION))
        except params.ParameterError:
            pass
    shared |= {name for name, qualified in _overrides(argv, node_name) if not qualified}
    builtin = {'use_sim_time', 'start_type_description_service'}
    # rclpy's view of what was passed to this node (files, -p, launch, composition)
    names = list(getattr(node, '_parameter_overrides', {})) or list(where)
    for name in names:
        origin = where.get(name, 'parameter overrides')
        if name in builtin or node.has_parameter(name):
            continue
        if name.startswith('qos_overrides.'):
            raise ConfigError(params.qos_overrides_refusal(origin, name, node_name))
        if name in shared:
            node.get_logger().warning(
                f"{origin}: parameter '{name}' (for every node) is not one of {node_name}'s; "
                'ignored here')
            continue
        known = sorted(p for p in node.list_parameters([], 0).names if p not in builtin)
        raise ConfigError(
            f"{origin}: parameter '{name}' is refused: unknown parameter of {node_name} "
            f"(known: {', '.join(known)})")


def declare_extra(node, name: str, default, description: str, source: Optional[str] = None,
                  read_only: bool = True, choices: Optional[Sequence[str]] = None):
    """Declare a node-level (ROS-only) parameter; ``choices`` are checked here."""
    where = origins(node.get_name())
    source = where.get(name, source or 'defaults')
    desc = ParameterDescriptor(description=description, read_only=read_only)
    if choices:
        desc.additional_constraints = 'one of: ' + ', '.join(choices)
    value = _declare(node, name, default, desc, source)
    if choices and value not in choices:
        raise ConfigError(
            f"{source}: parameter '{name}' = {value!r} is refused: unknown value "
            f"(rule: one of {', '.join(choices)})")
    return value


def live_parameters(node, specs: Iterable, apply, refused=None):
    """Serve live parameter changes through the parameter services.

    ``apply(changes, source)`` gets name -> value of the live parameters in one
    ``set_parameters`` call, validates them with the core (``apply_changes``: start-up
    rules, cross-field ones included) and queues them for the node's next step; it
    raises ``ParameterError`` to refuse, and the core's message becomes the
    ``SetParametersResult.reason`` (nothing is applied). Register after every
    parameter is declared (declaration runs the callbacks).

    rclpy checks a value against its descriptor (read-only, type, range) before any
    on-set callback runs, so such a refusal would never reach the node. Therefore every
    change to one of ``specs`` is first checked here, ahead of rclpy
    (:func:`ndsmc_core.params.check_change` after the ROS type, the core's message), by
    wrapping the node's ``set_parameters_atomically`` / ``set_parameters`` (what the
    parameter services call) while the callback is registered. ``refused(changes,
    source, reason)``, if given, is called for every refused change, whichever check
    refused it (the nodes log a ``refused`` event). Stop with :func:`stop_live`.

    Returns
    -------
    callable
        The on-set callback (for :func:`stop_live`).
    """
    from rcl_interfaces.msg import SetParametersResult
    from ndsmc_core import params
    specs = tuple(specs)
    live = {s.name for s in specs if s.live}
    by_name = {s.name: s for s in specs}
    source = 'parameter service'

    def refuse(changes, reason):
        if refused is not None:
            refused(changes, source, reason)
        return SetParametersResult(successful=False, reason=reason)

    def on_set(parameters):
        changes = {p.name: _plain(p.value) for p in parameters
                   if p.name != 'use_sim_time'}
        if not changes:
            return SetParametersResult(successful=True)
        other = sorted(n for n in changes if n not in live)
        if other:
            return refuse(changes, f'{node.get_name()}: {", ".join(other)} cannot change '
                                   f'while the node runs (read-only or not a parameter of '
                                   f'this node)')
        try:
            apply(changes, source)
        except params.ParameterError as exc:
            return refuse(changes, str(exc))
        return SetParametersResult(successful=True)

    def precheck(parameters):
        """Return a refusal of the parameters that rclpy's checks would refuse, or None."""
        ours = [p for p in parameters if p.name in by_name]
        if not ours:
            return None
        changes = {p.name: _plain(p.value) for p in ours}
        try:
            for p in ours:
                _check_ros_type(by_name[p.name], p, source)
            params.check_change(specs, changes, source)
        except params.ParameterError as exc:
            return refuse(changes, str(exc))
        return None

    node.add_on_set_parameters_callback(on_set)
    on_set.precheck = precheck
    _install_precheck(node)
    node._ndsmc_live = on_set
    return on_set


def stop_live(node, on_set) -> None:
    """Stop serving live changes (:func:`live_parameters`): sets are rclpy's alone again."""
    node.remove_on_set_parameters_callback(on_set)
    if getattr(node, '_ndsmc_live', None) is on_set:
        node._ndsmc_live = None


def _install_precheck(node) -> None:
    """Wrap the node's set methods once: the current live callback's precheck runs first."""
    if getattr(node, '_ndsmc_precheck_installed', False):
        return
    node._ndsmc_precheck_installed = True
    original = node.set_parameters_atomically

    def set_parameters_atomically(parameter_list):
        current = getattr(node, '_ndsmc_live', None)
        # only while its on-set callback is registered (also after a plain
        # remove_on_set_parameters_callback instead of stop_live)
        if current is not None and current in getattr(
                node, '_on_set_parameters_callbacks', (current,)):
            refusal = current.precheck(list(parameter_list))
            if refusal is not None:
                return refusal
        return original(parameter_list)

    def set_parameters(parameter_list):
        # rclpy's set_parameters: each parameter set atomically on its own
        return [set_parameters_atomically([p]) for p in parameter_list]

    node.set_parameters_atomically = set_parameters_atomically
    node.set_parameters = set_parameters


def _check_ros_type(spec, parameter, source) -> None:
    """Refuse a value of another ROS type than the spec's, as rclpy would (core message)."""
    from rclpy.parameter import Parameter
    from ndsmc_core.params import ParameterError
    want = getattr(ParameterType, spec.ros_type)
    got = parameter.type_
    if got == Parameter.Type.NOT_SET or got.value == want:
        return
    name = _TYPE_NAMES.get(want, str(want))
    hint = ' (write numbers with a decimal point, e.g. 2.0)' if name.startswith('double') \
        else ''
    raise ParameterError(f"{source}: parameter '{spec.name}' = {_plain(parameter.value)!r} "
                         f'is refused: not a {name}{hint}')


def _plain(value):
    """Return a parameter value as the core validators take it (lists for arrays)."""
    if isinstance(value, (str, bytes, bool, int, float)) or value is None:
        return value
    try:
        return list(value)
    except TypeError:
        return value


def refuse_runtime_changes(node) -> None:
    """Refuse ``ros2 param set`` after start-up (except ``use_sim_time``).

    The core components take their parameters when they are built and have no bumpless
    retuning; a value accepted but not applied would be worse than a clear refusal.
    Register this after every parameter is declared (declaration runs the callbacks).
    """
    from rcl_interfaces.msg import SetParametersResult

    def on_set(parameters):
        names = [p.name for p in parameters if p.name != 'use_sim_time']
        if not names:
            return SetParametersResult(successful=True)
        return SetParametersResult(
            successful=False,
            reason=f'{node.get_name()} takes its parameters at start-up; restart it with '
                   f'the new value of {", ".join(names)} (params file or -p)')
    node.add_on_set_parameters_callback(on_set)


def build(builder, values: Dict[str, object], source: Optional[str] = None):
    """Call a core validator ``builder(values, source)``; ParameterError -> ConfigError."""
    from ndsmc_core.params import ParameterError
    source = source or source_text()
    try:
        return builder(values, source)
    except ParameterError as exc:
        raise ConfigError(str(exc)) from exc


def echo_scheduled(node, events: Iterable[dict]) -> None:
    """Show the ``schedule`` parameter's applied changes as the parameters' values.

    ``events`` are the core's new change-log events; those whose source is the
    schedule are set on ``node`` with ``node._echo`` True, so that the node's own
    on-set callback lets them through without queueing them a second time.
    """
    from rclpy.parameter import Parameter
    for ev in events:
        if not str(ev.get('source', '')).startswith("parameter 'schedule'"):
            continue
        node._echo = True
        try:
            node.set_parameters([Parameter(n, value=(
                [float(x) for x in v] if isinstance(v, list) else v))
                for n, v in ev['changes'].items()])
        finally:
            node._echo = False
