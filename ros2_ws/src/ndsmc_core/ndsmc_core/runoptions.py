"""run_loop's options: the table of them, their check, the usage text and the docs' table.

ROS-free: :func:`parse` checks ``scripts/run_loop.sh``'s arguments; a refused one raises
:class:`PlanError` with the message run_loop prints before it exits 2. :data:`OPTIONS`
is the one list of the options: the usage (``--help``) and the option tables of README.md
and docs/nodes.md (:func:`update_docs`) are made from it. :mod:`ndsmc_core.runplan` turns
checked options into a plan.
"""

from __future__ import annotations

import dataclasses
import os
import pathlib
import re
import textwrap
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple

from . import params

EXIT_BAD_OPTIONS = 2

PLANT = params.NODE_NAMES[0]
OBSERVER = params.NODE_NAMES[1]
CONTROLLER = params.NODE_NAMES[2]
RECORDER = params.RECORDER
VIEWER = params.VIEWER
#: Every node run_loop starts, in start order (the recorder and the viewer first, the
#: plant last); the viewer only with ``--view``.
START_ORDER = (RECORDER, VIEWER, CONTROLLER, OBSERVER, PLANT)
#: The nodes ``--nodes`` places on this host (the viewer follows ``--view``).
HOST_NODES = params.NODE_NAMES + (RECORDER,)
#: ``--view`` without a port: the viewer's default WebSocket port.
VIEW_PORT = str(next(s.default for s in params.VIEWER_SPECS if s.name == 'port'))
#: The parameter files of ``--params-dir``, in ROS's order.
PARAM_FILES = ('common',) + params.NODE_NAMES
DISCOVERY_RANGES = ('LOCALHOST', 'SUBNET', 'SYSTEM_DEFAULT')
#: ``--figures``: what the analysis at the end of a run draws (``ndsmc-analyze --figures``).
FIGURES = ('all', 'none')
#: ``--nodes`` accepts this short name of the observer.
NODE_ALIASES = {'observer': OBSERVER}


class PlanError(ValueError):
    """A run_loop option that is refused; ``usage`` says whether to print the usage too."""

    def __init__(self, message: str, usage: bool = False):
        super().__init__(message)
        self.usage = usage


@dataclasses.dataclass(frozen=True)
class Option:
    """One run_loop option: its flag, value name (None: a switch), default and meaning."""

    flag: str
    metavar: Optional[str]
    field: str
    default: Any
    meaning: str
    default_text: str = ''


# The options, in the order of the usage text. A default of None is computed (see default_text).
OPTIONS: Tuple[Option, ...] = (
    Option('--mode', '|'.join(params.MODES), 'mode', 'dsmc', 'controller law'),
    Option('--duration', 'S', 'duration', '10',
           'run length; N = round(S/dt) steps; 0 = until Ctrl-C or SIGTERM'),
    Option('--timing', '|'.join(params.TIMINGS), 'timing', 'real_time', 'plant_sim timing'),
    Option('--dt', 'S', 'dt', '',
           'sampling period of every node (the `/**` dt; e.g. 0.001 for 1 kHz); the '
           'settings counted in periods (`max_stamp_gap`, `max_interval_s`, '
           "`command_timeout_s`, `no_echo_latency_s`, the recorder's `period_s`) follow it "
           'unless set; stored in the bag', "common.yaml's"),
    Option('--params-dir', 'DIR', 'params_dir', None,
           '`common.yaml` + one YAML per node', '`config/`'),
    Option('--params', 'FILE', 'param_files', (),
           'a parameter file laid over those of the parameters directory, repeatable, '
           "e.g. `config/variants/paper.yaml` (the paper's exact configuration)"),
    Option('--no-sim', None, 'sim', True,
           'no plant_sim: a driver publishes `/plant/state`, takes `/controller/command` '
           '(real time only)'),
    Option('--domain-id', 'N', 'domain_id', None, 'explicit `ROS_DOMAIN_ID`',
           '`$ROS_DOMAIN_ID`, else 0'),
    Option('--no-record', None, 'record', True, 'do not record (no bag, no analysis)'),
    Option('--figures', '|'.join(FIGURES), 'figures', 'all',
           "the analysis's figures: all, or none (metrics, `report.md` and `signals.csv` "
           'only, a few seconds sooner; `ndsmc-analyze BAG` draws them later)'),
    Option('--bag', 'NAME', 'bag', '', 'the bag is `BAGS/NAME/`, the node logs `BAGS/NAME.logs/`',
           'MODE_TIMING[_hw]_UTCSTAMP'),
    Option('--bags-dir', 'DIR', 'bags_dir', None, 'where bags go (BAGS)', '`bags/`'),
    Option('--param', 'NODE:NAME:=VALUE', 'params', (),
           'an extra override, repeatable (NODE: plant_sim, neural_observer, controller or '
           'recorder, e.g. `recorder:rotate_s:=60.0`)'),
    Option('--respawn', None, 'respawn', False,
           'restart a controller or neural_observer that dies (docs/nodes.md, "Respawn")'),
    Option('--respawn-delay', 'S', 'respawn_delay', '1.0', 'seconds before a restart'),
    Option('--respawn-max', 'N', 'respawn_max', '3', 'restarts per node at most'),
    Option('--discovery-range', '|'.join(DISCOVERY_RANGES), 'discovery', 'LOCALHOST',
           'DDS discovery beyond this host (README, "Other hosts")'),
    Option('--static-peers', 'ADDR[,ADDR...]', 'static_peers', '',
           "the other hosts' addresses for DDS"),
    Option('--nodes', 'NODE[,NODE...]', 'nodes', '',
           'start only these nodes here (plant_sim, neural_observer, controller, recorder)',
           'all four'),
    Option('--manual-lifecycle', None, 'manual_lifecycle', False,
           'the managed nodes start unconfigured for an operator (docs/nodes.md, '
           '"Lifecycle")'),
    Option('--view', '[PORT]', 'view', '',
           'serve the loop live on this machine: the Foxglove app connects to '
           'ws://127.0.0.1:PORT, a browser opens the web page on http://127.0.0.1:PORT+1 '
           '(docs/viewer.md); PORT 0: any free ports (the viewer log says which)', 'off'),
    Option('--composed', None, 'composed', False,
           'plant_sim, neural_observer and controller as nodes of one process and one '
           'executor (`composed`, log `composed.log`), each with its own parameters; not '
           'with `--no-sim`, `--respawn`, `--nodes`'),
)
_BY_FLAG = {o.flag: o for o in OPTIONS}


#: What :class:`RunOptions` holds for an option whose default :func:`parse` computes
#: (None in :data:`OPTIONS`): the value relative to the repository and without
#: ``$ROS_DOMAIN_ID``.
_COMPUTED_FALLBACK = {'params_dir': 'config', 'bags_dir': 'bags', 'domain_id': '0'}


def _field(o: Option):
    default = _COMPUTED_FALLBACK[o.field] if o.default is None else o.default
    kind = type(default) if not isinstance(default, tuple) else Tuple[str, ...]
    return o.field, kind, dataclasses.field(default=default)


RunOptions = dataclasses.make_dataclass('RunOptions', [_field(o) for o in OPTIONS],
                                        frozen=True)
RunOptions.__module__ = __name__
RunOptions.__doc__ = ("run_loop's options as given (strings where run_loop passes them on "
                      'as text); one field per option of OPTIONS, with its default.')


def usage() -> str:
    """Return run_loop's usage text: the synopsis and every option, from :data:`OPTIONS`."""
    parts = []
    for o in OPTIONS:
        arg = o.flag if o.metavar is None else f'{o.flag} {o.metavar}'
        parts.append(f'[{arg}{" ..." if isinstance(o.default, tuple) else ""}]')
    lines, line = [], 'scripts/run_loop.sh'
    for p in parts:
        if len(line) + 1 + len(p) > 92:
            lines.append(line)
            line = ' ' * len('scripts/run_loop.sh')
        line += ' ' + p
    lines.append(line)
    lines += ['', 'Options:']
    for o in OPTIONS:
        arg = o.flag if o.metavar is None else f'{o.flag} {o.metavar}'
        lines += textwrap.wrap(_plain(o.meaning) + _default_note(o), 92,
                               initial_indent=f'  {arg:<34} '[:max(37, len(arg) + 3)],
                               subsequent_indent=' ' * 37)
    lines += ['', 'More: docs/nodes.md ("Running it").']
    return '\n'.join(lines) + '\n'


def _plain(text: str) -> str:
    return text.replace('`', '')


def _default_note(o: Option) -> str:
    if o.metavar is None:
        return ''
    if o.default_text:
        return f' (default {_plain(o.default_text)})'
    return f' (default {o.default})' if o.default not in ('', ()) else ''


def parse(argv: Sequence[str], root: str = '.',
          env: Optional[Mapping[str, str]] = None) -> Optional[RunOptions]:
    """Return run_loop's options from ``argv``, checked; None for ``-h``/``--help``.

    Parameters
    ----------
    argv : sequence of str
        run_loop's arguments.
    root : str
        The repository, for the default ``--params-dir`` (``ROOT/config``) and
        ``--bags-dir`` (``ROOT/bags``).
    env : mapping, optional
        The environment, for the default ``--domain-id`` (``$ROS_DOMAIN_ID``, else 0).

    Raises
    ------
    PlanError
        With run_loop's message for the first option that is refused.
    """
    env = os.environ if env is None else env
    values: Dict[str, Any] = {
        'params_dir': str(pathlib.Path(root) / 'config'),
        'bags_dir': str(pathlib.Path(root) / 'bags'),
        'domain_id': env.get('ROS_DOMAIN_ID') or '0'}
    extra: Dict[str, List[str]] = {}
    i = 0
    while i < len(argv):
        flag = argv[i]
        if flag in ('-h', '--help'):
            return None
        o = _BY_FLAG.get(flag)
        if o is None:
            raise PlanError(f'unknown argument {flag}', usage=True)
        if o.metavar is None:
            values[o.field] = not o.default
            i += 1
            continue
        if o.field == 'view' and (i + 1 >= len(argv) or argv[i + 1].startswith('-')):
            values['view'] = VIEW_PORT   # --view without its optional PORT
            i += 1
            continue
        if i + 1 >= len(argv) or argv[i + 1] == '':
            raise PlanError(f'{flag} needs a value ({o.metavar})')
        if isinstance(o.default, tuple):
            extra.setdefault(o.field, []).append(argv[i + 1])
        else:
            values[o.field] = argv[i + 1]
        i += 2
    opts = RunOptions(**values, **{k: tuple(v) for k, v in extra.items()})
    check(opts)
    return opts


_SECONDS = re.compile(r'[0-9]+([.][0-9]*)?')
_PERIOD = re.compile(r'[0-9]*[.]?[0-9]+([eE][-+]?[0-9]+)?')
_WHOLE = re.compile(r'[0-9]+')
_ADDRESS = re.compile(r'[A-Za-z0-9.:_-]+')


def split_list(text: str) -> List[str]:
    """Split at commas as bash's ``IFS=, read -a`` does (a trailing comma adds nothing)."""
    items = text.split(',')
    return items[:-1] if items and items[-1] == '' else items


def check(o: RunOptions) -> None:
    """Refuse a bad option of ``o`` with run_loop's message (:class:`PlanError`)."""
    if o.mode not in params.MODES:
        raise PlanError(f"--mode must be {_one_of(params.MODES)}, not '{o.mode}'")
    if o.timing not in params.TIMINGS:
        raise PlanError(f"--timing must be {_one_of(params.TIMINGS)}, not '{o.timing}'")
    if not _WHOLE.fullmatch(o.domain_id) or int(o.domain_id) > 232:
        raise PlanError(f"--domain-id must be 0..232, not '{o.domain_id}'")
    if not _SECONDS.fullmatch(o.duration):
        raise PlanError(f"--duration must be a number of seconds >= 0, not '{o.duration}'")
    if o.dt and not (_PERIOD.fullmatch(o.dt) and float(o.dt) > 0):
        raise PlanError(f"--dt must be a sampling period in seconds > 0, not '{o.dt}'")
    if not o.sim and o.timing != 'real_time':
        raise PlanError('--no-sim needs --timing real_time (a hardware driver owns its time)')
    if not _SECONDS.fullmatch(o.respawn_delay):
        raise PlanError('--respawn-delay must be a number of seconds >= 0, not '
                        f"'{o.respawn_delay}'")
    if not _WHOLE.fullmatch(o.respawn_max):
        raise PlanError(f"--respawn-max must be a whole number >= 0, not '{o.respawn_max}'")
    if o.composed:
        if not o.sim:
            raise PlanError('--composed runs the plant simulator with the other nodes; '
                            'not with --no-sim')
        if o.respawn:
            raise PlanError('--composed runs the nodes in one process, which --respawn '
                            'cannot restart one by one')
        if o.nodes:
            raise PlanError('--composed runs the three loop nodes on one host; not with '
                            '--nodes')
    if o.figures not in FIGURES:
        raise PlanError(f"--figures must be {_one_of(FIGURES)}, not '{o.figures}'")
    if o.discovery not in DISCOVERY_RANGES:
        raise PlanError(f'--discovery-range must be {_one_of(DISCOVERY_RANGES)}, not '
                        f"'{o.discovery}'")
    if o.static_peers and not all(_ADDRESS.fullmatch(a) for a in split_list(o.static_peers)):
        raise PlanError('--static-peers takes addresses separated by commas, not '
                        f"'{o.static_peers}'")
    if o.view and not (_WHOLE.fullmatch(o.view) and int(o.view) <= 65534):
        raise PlanError('--view takes a TCP port 0..65534 (the page is on PORT+1), not '
                        f"'{o.view}'")
    wanted_nodes(o)


def _one_of(choices: Sequence[str]) -> str:
    return ', '.join(choices[:-1]) + ' or ' + choices[-1]


def wanted_nodes(o: RunOptions) -> Tuple[str, ...]:
    """Return the nodes started on this host, in :data:`START_ORDER`.

    ``--nodes`` (all four of :data:`HOST_NODES` without it), and the viewer with
    ``--view``.
    """
    named = set(HOST_NODES if not o.nodes else ())
    for n in split_list(o.nodes):
        n = NODE_ALIASES.get(n, n)
        if n not in HOST_NODES:
            raise PlanError(f'--nodes takes {", ".join(HOST_NODES)} '
                            f"(comma-separated), not '{n}'")
        named.add(n)
    if o.view:
        named.add(VIEWER)
    return tuple(n for n in START_ORDER if n in named)


def check_param_files(files: Sequence[str]) -> None:
    """Refuse a ``--params`` file that does not exist."""
    for f in files:
        if not os.path.isfile(f):
            raise PlanError(f'--params {f}: no such parameter file')


def check_params_dir(params_dir: str) -> None:
    """Refuse a ``--params-dir`` without one of :data:`PARAM_FILES`."""
    for f in PARAM_FILES:
        if not os.path.isfile(os.path.join(params_dir, f'{f}.yaml')):
            raise PlanError(f'missing parameter file {params_dir}/{f}.yaml')


# --------------------------------------------------------------- generated text
OPTIONS_BEGIN = ('<!-- run_loop options: generated by `python -m ndsmc_core.runplan --docs '
                 'README.md docs/nodes.md`; do not edit by hand -->')
OPTIONS_END = '<!-- end of the generated run_loop options -->'


def _cell(text: str) -> str:
    return text.replace('|', '\\|')


def options_table() -> str:
    """Return the Markdown table of run_loop's options, from :data:`OPTIONS`."""
    lines = ['| option | meaning | default |', '| --- | --- | --- |']
    for o in OPTIONS:
        arg = o.flag if o.metavar is None else f'{o.flag} {o.metavar}'
        if o.metavar is None:
            default = 'off'
        else:
            default = o.default_text or (f'`{o.default}`' if o.default not in ('', ()) else '')
        lines.append(f'| `{_cell(arg)}` | {_cell(o.meaning)} | {_cell(default)} |')
    return '\n'.join(lines) + '\n'


def update_docs(path: pathlib.Path) -> bool:
    """Replace the generated options table in ``path`` (between the markers).

    Returns True if the file changed.
    """
    text = path.read_text(encoding='utf-8')
    start, end = text.index(OPTIONS_BEGIN), text.index(OPTIONS_END)
    new = text[:start] + OPTIONS_BEGIN + '\n\n' + options_table() + '\n' + text[end:]
    if new != text:
        path.write_text(new, encoding='utf-8')
    return new != text
