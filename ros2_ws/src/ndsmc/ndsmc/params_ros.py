"""ROS parameters of the loop nodes, declared from ``ndsmc_core.params.SPECS``.

Every parameter a core component takes is declared with a descriptor generated from
its ``ParamSpec``: type, the description with its unit, ``Live`` or ``Read-only`` with
the reason, the rule (``additional_constraints``) and for scalar numbers a
``floating_point_range`` / ``integer_range``. Values are read back and turned into the
core dataclass by the core validator, which is the one place the rules live. Live
changes of the parameters (what ``ros2 param set`` calls) are ``ndsmc.live_params``'s.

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
           'refuse_runtime_changes', 'build', 'descriptor']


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


def declare_settings(node, node_name: str):
    """Declare the specs of a settings-only node (recorder, viewer).

    Each read-only with its rule, unknown names refused, the values validated by the
    core (``params.node_settings``); a bad one raises :class:`ConfigError` naming it.

    Returns
    -------
    (settings, origin)
        The validated settings, and ``origin(name)``: where ``name`` was set (for a
        refusal the node makes itself).
    """
    from ndsmc_core import params
    src = source_text()
    values = declare_specs(node, params.SPECS[node_name], src)
    check_unknown(node, node_name)
    settings = build(lambda v, s: params.node_settings(node_name, v, s), values, src)
    return settings, lambda name: values.origin.get(name, src)
