r"""Pre-flight check of the loop nodes' parameters, before any node starts (ROS-free).

``scripts/run_loop.sh`` builds each node's ROS arguments (``--params-file`` files and
``-p [node:]name:=value`` overrides), hands all of them to this module and starts
nothing if a value is refused: the same rules as the nodes (the declared types of
:data:`params.SPECS`, then :func:`params.validate_node`, then the unknown names), in
the same order, and the same one-line message a node logs before it exits with status 2::

    python -m ndsmc_core.preflight --node controller --ros-args --params-file common.yaml \
        --params-file controller.yaml -p controller:h1:=-3.0 --node plant_sim --ros-args ...

prints ``preflight: controller: invalid parameters: command line (-p h1:=...): parameter
'h1' = -3.0 is refused: not positive (rule: finite and > 0)`` on stderr and exits 2.
Exit 0 when every node's parameters pass (warnings, for a ``/**`` value no node of that
name takes, go to stderr as the nodes log them).

What a node checks, in its order (see ``ndsmc.params_ros``):

1. every declared parameter has the declared ROS type (an integer where a double is
   declared is refused, as rclpy does: ``not a double (write numbers with a decimal
   point, e.g. 2.0)``);
2. the core rules of its values (:func:`params.validate_node`: the common and the
   node's parameters and its graph settings, e.g. ``not positive``);
3. a name set for this node (its own params-file section or ``-p node:name:=``) that it
   does not declare is refused (``unknown parameter of NODE (known: ...)``); a name
   from a ``/**`` section or an unqualified ``-p`` is only warned about.

Values given with ``-p`` are typed as rcl types them (``3`` integer, ``3.0`` double,
``true`` bool, ``[1.0, 2.0]`` double array, anything else a string).

``python -m ndsmc_core.preflight --write-overrides FILE NODE:NAME:=VALUE ...`` writes
run_loop.sh's ``--param`` overrides as a ROS parameters file (:func:`overrides_document`),
which the recorder stores in the bag with the other parameter files: the analysis then
sees the values the nodes ran with, not only those of config/.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import re
import sys
from typing import Any, Dict, List, Optional, Sequence, Tuple

from ndsmc_core import params
import yaml

__all__ = ['NodeArgs', 'parse_value', 'ros_type_of', 'parse_node_args', 'parse_ros_args',
           'applies_to', 'check_node', 'node_specs', 'overrides_document', 'main']

#: ROS parameters every node has; never refused.
ROS_BUILTIN = ('use_sim_time', 'start_type_description_service')
#: Exit status of a refused pre-flight (that of a node refusing its parameters).
EXIT_BAD_PARAMETERS = 2

_NODES = params.ALL_NODES

#: Spec type -> the ROS type name a node's refusal uses (rclpy's names).
_TYPE_WORDS = {'float': 'double', 'int': 'integer', 'bool': 'bool', 'str': 'string',
               'float_array': 'double array', 'int_array': 'integer array',
               'str_array': 'string array', 'bool_array': 'bool array'}


class PreflightError(ValueError):
    """A node's parameters are refused; the message is the node's own."""


@dataclass
class NodeArgs:
    """The parameter arguments one node is started with."""

    node: str
    files: List[str] = field(default_factory=list)
    #: (name, value, qualified for this node), in command-line order.
    overrides: List[Tuple[str, Any, bool]] = field(default_factory=list)


# ------------------------------------------------------------------- value typing

_INT = re.compile(r'^[-+]?[0-9]+$')
_TRUE = ('true', 'True', 'TRUE', 'yes', 'Yes', 'YES', 'on', 'On', 'ON')
_FALSE = ('false', 'False', 'FALSE', 'no', 'No', 'NO', 'off', 'Off', 'OFF')


def _scalar(text: str) -> Any:
    text = text.strip()
    if text in _TRUE:
        return True
    if text in _FALSE:
        return False
    if _INT.match(text):
        return int(text)
    try:
        return float(text)
    except ValueError:
        pass
    if len(text) >= 2 and text[0] == text[-1] and text[0] in '\'"':
        return text[1:-1]
    return text


def parse_value(text: str) -> Any:
    """Type a ``-p name:=value`` value as rcl does (bool, integer, double, string, arrays).

    >>> parse_value('3'), parse_value('3.0'), parse_value('[1.0, 2.0]'), parse_value('a')
    (3, 3.0, [1.0, 2.0], 'a')
    """
    s = text.strip()
    if s.startswith('[') and s.endswith(']'):
        try:
            items = yaml.safe_load(s)
        except yaml.YAMLError:
            return text
        if isinstance(items, list):
            return items
    return _scalar(text)


def ros_type_of(value: Any) -> Optional[str]:
    """Return the spec type name (``float``, ``int``, ``str_array``, ...) of a ROS value.

    None when rcl would not accept it as a parameter value (a mixed list, a mapping).
    """
    if isinstance(value, bool):
        return 'bool'
    if isinstance(value, int):
        return 'int'
    if isinstance(value, float):
        return 'float'
    if isinstance(value, str):
        return 'str'
    if isinstance(value, (list, tuple)):
        kinds = {ros_type_of(v) for v in value}
        if len(kinds) == 1 and next(iter(kinds)) in ('bool', 'int', 'float', 'str'):
            return next(iter(kinds)) + '_array'
        if not value:
            return 'empty_array'
    return None


# ------------------------------------------------------------------ argument parsing

def parse_ros_args(ros_args: Sequence[str]) -> Tuple[List[str], List[Tuple[str, str, str]]]:
    """Return the parameter arguments of a command line, as rcl reads them.

    The ``--params-file`` files, and the ``-p`` / ``--param`` overrides as
    ``(target, name, value text)`` with the target node of ``-p node:name:=value``
    (``''`` for an unqualified one, ``'**'`` for ``/**:``), in command-line order. The
    one parser of these arguments: the pre-flight's and the nodes' (``ndsmc.params_ros``).
    """
    files: List[str] = []
    overrides: List[Tuple[str, str, str]] = []
    args = list(ros_args)
    i = 0
    while i < len(args):
        a = args[i]
        if a == '--params-file' and i + 1 < len(args):
            files.append(args[i + 1])
            i += 2
            continue
        if a in ('-p', '--param') and i + 1 < len(args) and ':=' in args[i + 1]:
            lhs, value = args[i + 1].split(':=', 1)
            target, _, name = lhs.rpartition(':')
            overrides.append((target.strip('/'), name, value))
            i += 2
            continue
        i += 1
    return files, overrides


def applies_to(target: str, node: str) -> bool:
    """Return True if an override of ``target`` (:func:`parse_ros_args`) sets ``node``'s."""
    return target in ('', '**') or target == node.strip('/')


def parse_node_args(node: str, ros_args: Sequence[str]) -> NodeArgs:
    """Return the ``--params-file`` files and the ``-p`` overrides that apply to ``node``."""
    files, overrides = parse_ros_args(ros_args)
    out = NodeArgs(node, files=files)
    for target, name, value in overrides:
        if applies_to(target, node):
            out.overrides.append((name, parse_value(value), target not in ('', '**')))
    return out


# ------------------------------------------------------------------------ the check

def node_specs(node: str, model: Optional[str] = None) -> Tuple[params.ParamSpec, ...]:
    """Every parameter ``node`` declares (params.SPECS: the math and the graph settings).

    plant_sim also declares the own parameters of its plant ``model`` (its default without).
    """
    specs = tuple(params.SPECS[node])
    if node == params.NODE_NAMES[0]:
        specs += params.declared_model_specs(
            params.defaults(node)['model'] if model is None else model)
    return specs


def _source_text(a: NodeArgs) -> str:
    parts = []
    if a.files:
        parts.append('params files ' + ', '.join(a.files))
    if a.overrides:
        parts.append('-p overrides of ' + ', '.join(n for n, _v, _q in a.overrides))
    return ' and '.join(parts) if parts else 'built-in defaults'


def _effective(a: NodeArgs):
    """(values, origin, names that apply to every node), as params_ros.check_unknown."""
    own = params.load(a.files, a.node) if a.files else params.ParamValues()
    shared = set(params.load(a.files, params.COMMON_SECTION)) if a.files else set()
    values: Dict[str, Any] = dict(own)
    origin: Dict[str, str] = dict(own.origin)
    for name, value, qualified in a.overrides:
        values[name] = value
        origin[name] = f'command line (-p {name}:=...)'
        if not qualified:
            shared.add(name)
    return values, origin, shared


def check_node(a: NodeArgs) -> List[str]:
    """Check one node's parameters as the node does at start-up.

    Returns
    -------
    list of str
        Warnings (names for every node that this node does not take).

    Raises
    ------
    PreflightError
        With the node's refusal message (first failing check, in the node's order).
    """
    if a.node not in _NODES:
        raise PreflightError(f'unknown node {a.node!r} (one of {", ".join(_NODES)})')
    try:
        values, origin, shared = _effective(a)
    except params.ParameterError as exc:
        raise PreflightError(str(exc)) from None
    src = _source_text(a)
    specs = node_specs(a.node, values.get('model'))
    checked = params.ParamValues()
    # 1. declared types (rclpy refuses a value of another ROS type at declaration)
    for spec in specs:
        if spec.name not in values:
            continue
        value = values[spec.name]
        got = ros_type_of(value)
        ok = got == spec.type or (got == 'empty_array' and spec.type.endswith('_array'))
        if not ok:
            want = _TYPE_WORDS.get(spec.type, spec.type)
            hint = (' (write numbers with a decimal point, e.g. 2.0)'
                    if want.startswith('double') else '')
            raise PreflightError(f"{origin.get(spec.name, src)}: parameter '{spec.name}' = "
                                 f'{value!r} is refused: not a {want}{hint}')
        checked[spec.name] = value
        checked.origin[spec.name] = origin.get(spec.name, src)
    # 2. every core rule the node applies (common, the node's builder, its graph
    #    settings), on the declared values as the node has them
    try:
        params.validate_node(a.node, checked, src)
    except params.ParameterError as exc:
        raise PreflightError(str(exc)) from None
    # 3. names the node does not declare
    known = {s.name for s in specs}
    warnings = []
    for name in values:
        if name in known or name in ROS_BUILTIN:
            continue
        if name.startswith('qos_overrides.'):
            raise PreflightError(params.qos_overrides_refusal(origin.get(name, src), name,
                                                              a.node))
        if name in shared:
            warnings.append(f"{origin.get(name, src)}: parameter '{name}' (for every node) "
                            f"is not one of {a.node}'s; ignored here")
            continue
        raise PreflightError(
            f"{origin.get(name, src)}: parameter '{name}' is refused: unknown parameter of "
            f"{a.node} (known: {', '.join(sorted(known))})")
    return warnings


def _split(argv: Sequence[str]) -> List[NodeArgs]:
    groups: List[NodeArgs] = []
    node = None
    chunk: List[str] = []
    argv = list(argv)
    i = 0
    while i < len(argv):
        if argv[i] == '--node' and i + 1 < len(argv):
            if node is not None:
                groups.append(parse_node_args(node, chunk))
            node, chunk = argv[i + 1], []
            i += 2
            continue
        chunk.append(argv[i])
        i += 1
    if node is not None:
        groups.append(parse_node_args(node, chunk))
    return groups


def overrides_document(items: Sequence[str]) -> str:
    """Return a ROS parameters file (YAML) setting the ``[NODE:]NAME:=VALUE`` overrides.

    One section per node (``/**`` for an unqualified one), in the order given, the values
    typed as rcl types a ``-p`` value (:func:`parse_value`); a later override of the same
    name wins, as on the command line.

    >>> print(overrides_document(['controller:h1:=3.0', 'controller:dsmc.k:=[1.0, 2.0]']))
    controller:
      ros__parameters:
        h1: 3.0
        dsmc.k:
        - 1.0
        - 2.0
    <BLANKLINE>

    Raises
    ------
    PreflightError
        An item that is not ``[NODE:]NAME:=VALUE``.
    """
    doc: Dict[str, Dict[str, Dict[str, Any]]] = {}
    for item in items:
        lhs, sep, value = item.partition(':=')
        target, _, name = lhs.rpartition(':')
        if not sep or not name.strip():
            raise PreflightError(f"override '{item}' is not NODE:NAME:=VALUE")
        section = target.strip('/') or '**'
        section = '/**' if section == '**' else section
        doc.setdefault(section, {'ros__parameters': {}})['ros__parameters'][name.strip()] = \
            parse_value(value)
    return yaml.safe_dump(doc, sort_keys=False, default_flow_style=False)


def main(argv: Optional[Sequence[str]] = None) -> int:
    """``python -m ndsmc_core.preflight --node NODE --ros-args ... [--node NODE ...]``."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ('-h', '--help'):
        print(__doc__)
        return 0 if argv else EXIT_BAD_PARAMETERS
    if argv[0] == '--write-overrides':
        if len(argv) < 2:
            print('preflight: --write-overrides FILE NODE:NAME:=VALUE ...', file=sys.stderr)
            return EXIT_BAD_PARAMETERS
        try:
            text = overrides_document(argv[2:])
        except PreflightError as exc:
            print(f'preflight: {exc}', file=sys.stderr)
            return EXIT_BAD_PARAMETERS
        with open(argv[1], 'w', encoding='utf8') as f:
            f.write(text)
        return 0
    groups = _split(argv)
    if not groups:
        print('preflight: expected --node NODE --ros-args ...', file=sys.stderr)
        return EXIT_BAD_PARAMETERS
    status = 0
    for g in groups:
        try:
            for w in check_node(g):
                print(f'preflight: {g.node}: warning: {w}', file=sys.stderr)
        except PreflightError as exc:
            print(f'preflight: {g.node}: invalid parameters: {exc}', file=sys.stderr)
            status = EXIT_BAD_PARAMETERS
    return status


if __name__ == '__main__':
    sys.exit(main())
