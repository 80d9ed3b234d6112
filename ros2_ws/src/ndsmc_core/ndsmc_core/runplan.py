"""The plan of a ``scripts/run_loop.sh`` run: each node's command line, the order, the paths.

ROS-free and process-free: :class:`Plan` holds what follows from run_loop's checked
options (:mod:`ndsmc_core.runoptions`): every node's executable and ROS arguments
(``--ros-args --params-file ... -p node:name:=value``), which nodes start on this host
and in which order, the order they are stopped in, the respawn rule, the paths of the
bag, its log folder and ``events.json``, and the environment of the nodes. run_loop.sh
runs the plan (:func:`shell_text` gives it as bash assignments); ``docker/compose.yaml``
and the option tables of README.md and docs/nodes.md are generated from it::

    python -m ndsmc_core.runplan --help                  # run_loop's options
    python -m ndsmc_core.runplan plan [OPTIONS]          # the command lines, as JSON
    python -m ndsmc_core.runplan shell [--ros2] [OPTIONS]   # the same, for run_loop.sh
    python -m ndsmc_core.runplan --compose docker/compose.yaml
    python -m ndsmc_core.runplan --docs README.md docs/nodes.md

The plant reports its progress to a status file (:func:`ndsmc_core.runevents.write_status`),
named by the environment variable ``NDSMC_STATUS_FILE`` that run_loop sets; run_loop
shows it instead of the plant's log text.
"""

from __future__ import annotations

import dataclasses
import json
import os
import pathlib
import re
import shlex
import sys
import time
from typing import Any, Dict, List, Optional, Sequence, Tuple

from . import params, topics
from .runevents import EVENTS_NAME, progress_text, STATUS_ENV
from .runoptions import (check_param_files, check_params_dir, CONTROLLER, EXIT_BAD_OPTIONS,
                         HOST_NODES, NODE_ALIASES, OBSERVER, PARAM_FILES, parse, PlanError, PLANT,
                         RECORDER, RunOptions, split_list, START_ORDER, update_docs, usage,
                         VIEWER, wanted_nodes)

#: The executable that runs the three loop nodes in one process (``--composed``).
COMPOSED = 'composed'
#: Nodes --respawn restarts: not the plant (it owns the run's time), not the recorder
#: (it owns the bag).
RESPAWNABLE = tuple(n for n in params.NODE_NAMES if n != PLANT)
#: Seconds to wait for the nodes to stop on SIGINT: the loop nodes, then the recorder
#: (it closes the bag); then SIGTERM, and SIGKILL one second later.
STOP_GRACE = {'others': 10.0, RECORDER: 20.0}
KILL_GRACE = 1.0
#: Where the colcon install puts the executables (what ``ros2 run ndsmc EXE`` runs).
PREFIX = pathlib.PurePosixPath('ros2_ws/install/ndsmc/lib/ndsmc')

#: The variable that names Fast DDS's XML profiles file (Fast DDS 2.x, the pinned rmw).
DDS_PROFILE_ENV = 'FASTRTPS_DEFAULT_PROFILES_FILE'
#: The project's Fast DDS profile, relative to the repository (config/fastdds.xml says
#: what it sets and why): run_loop's nodes get it with --respawn, unless the caller
#: names one (its periodic traffic costs deadline misses at 1 kHz).
DDS_PROFILE = pathlib.PurePosixPath('config/fastdds.xml')


def ros_double(text: str, fmt: str) -> str:
    """Return ``text`` as a ROS double literal (with a decimal point), printf-style."""
    out = fmt % float(text)
    return out if re.search('[.eEn]', out) else out + '.0'


def _list(items: Sequence[str]) -> str:
    """Return a ROS string-array literal, as run_loop writes one: ``['a','b']``."""
    return '[' + ','.join(f"'{i}'" for i in items) + ']'


@dataclasses.dataclass(frozen=True)
class Plan:
    """What a run does, from its options: command lines, order, paths, rules.

    Parameters
    ----------
    options : RunOptions
        Checked options (:func:`parse`); the builders do not check again, so that a
        template (``${MODE:-dsmc}``, docker/compose.yaml) can stand for a value.
    run_dt : str
        The run's dt as text: ``--dt`` (as a ROS double), else common.yaml's
        (:func:`common_dt`).
    stamp : str
        The UTC time of the run (``%Y%m%d-%H%M%S``) for the default bag name.
    launcher : sequence of str
        What runs an executable: ``('ros2', 'run', 'ndsmc')``, or () for the
        executable's path in :attr:`prefix`.
    prefix : str
        The install directory of the executables.
    dds_profile : str
        The Fast DDS profiles file the nodes get (:data:`DDS_PROFILE_ENV`); '' for none
        (the caller's own, or docker/compose.yaml's services).
    """

    options: RunOptions
    run_dt: str = repr(params.DT)
    stamp: str = '00000000-000000'
    launcher: Tuple[str, ...] = ()
    prefix: str = str(PREFIX)
    dds_profile: str = ''

    # ---------------------------------------------------------------- values
    @property
    def duration_f(self) -> str:
        """Return the duration as run_loop passes it (a ROS double, 6 decimals)."""
        return _maybe(self.options.duration, lambda d: '%.6f' % float(d))

    @property
    def dt_override(self) -> str:
        """Return ``--dt`` as a ROS double ('' without it)."""
        return ros_double(self.options.dt, '%.9g') if self.options.dt else ''

    @property
    def open_ended(self) -> bool:
        """Return True for ``--duration 0``: a Ctrl-C or SIGTERM ends the run normally."""
        return float(self.options.duration) == 0

    @property
    def overrides(self) -> Tuple[str, ...]:
        """Return the user's ``--param`` overrides, then one ``NODE:dt:=`` per loop node."""
        o = self.options.params
        if self.options.dt:
            o += tuple(f'{n}:dt:={self.dt_override}' for n in params.NODE_NAMES)
        return o

    @property
    def nodes(self) -> Tuple[str, ...]:
        """Return the processes started on this host, in start order.

        ``composed`` for the three loop nodes with ``--composed``; no plant with
        ``--no-sim``; the viewer with ``--view``.
        """
        o = self.options
        if o.composed:
            return (((RECORDER,) if o.record else ()) + ((VIEWER,) if o.view else ())
                    + (COMPOSED,))
        want = wanted_nodes(o)
        return tuple(n for n in START_ORDER if n in want
                     and (n != RECORDER or o.record) and (n != PLANT or o.sim))

    @property
    def plant_process(self) -> Optional[str]:
        """Return the process the plant runs in, if on this host (its end ends the run)."""
        return next((n for n in self.nodes if n in (PLANT, COMPOSED)), None)

    @property
    def records_here(self) -> bool:
        """Return True if the bag, its analysis and the metrics are made on this host."""
        return self.options.record and RECORDER in self.nodes

    def stop_order(self) -> List[Tuple[Tuple[str, ...], float]]:
        """Return the SIGINT rounds: (nodes, seconds to wait for them), in order.

        The loop nodes in reverse start order (the plant first), then the recorder, which
        closes the bag once the last messages reached it.
        """
        others = tuple(n for n in reversed(self.nodes) if n != RECORDER)
        rec = tuple(n for n in self.nodes if n == RECORDER)
        return [(others, STOP_GRACE['others']), (rec, STOP_GRACE[RECORDER])]

    def respawn_decision(self, node: str, restarts: int) -> str:
        """Return what to do when ``node`` died after ``restarts`` restarts.

        ``'restart'`` (after :attr:`respawn_delay`), ``'exhausted'`` (``--respawn-max``
        reached: the run ends) or ``'end'`` (no ``--respawn``, or a node that is never
        restarted: the run ends).
        """
        if not self.options.respawn or node not in RESPAWNABLE:
            return 'end'
        return 'restart' if restarts < self.respawn_max else 'exhausted'

    @property
    def respawn_delay(self) -> float:
        """Return the seconds between a death and its restart."""
        return float(self.options.respawn_delay)

    @property
    def respawn_max(self) -> int:
        """Return the most restarts per node."""
        return int(self.options.respawn_max)

    # ----------------------------------------------------------------- paths
    @property
    def bag_name(self) -> str:
        """Return ``--bag``, else ``MODE_TIMING[_hw]_STAMP``."""
        o = self.options
        return o.bag or f'{o.mode}_{o.timing}{"" if o.sim else "_hw"}_{self.stamp}'

    @property
    def bag_dir(self) -> str:
        """Return the bag's folder: BAGS/NAME."""
        return os.path.join(self.options.bags_dir, self.bag_name)

    @property
    def log_dir(self) -> str:
        """Return the node logs' folder: BAGS/NAME.logs."""
        return self.bag_dir + '.logs'

    def log_file(self, node: str) -> str:
        """Return the log of ``node`` (its stdout and stderr)."""
        return os.path.join(self.log_dir, f'{node}.log')

    def cmd_file(self, node: str) -> str:
        """Return the file of the command line ``node`` was started with."""
        return os.path.join(self.log_dir, f'{node}.cmd')

    @property
    def events_file(self) -> str:
        """Return the file of every death and restart (:class:`ndsmc_core.runevents.Events`)."""
        return os.path.join(self.log_dir, EVENTS_NAME)

    @property
    def overrides_file(self) -> str:
        """Return the ``--param`` overrides as a parameters file, stored in the bag."""
        return os.path.join(self.log_dir, 'overrides.yaml')

    @property
    def status_file(self) -> str:
        """Return the file of the plant's progress (:func:`ndsmc_core.runevents.write_status`)."""
        return os.path.join(self.log_dir, f'{PLANT}.status.json')

    @property
    def analyze_log(self) -> str:
        """Return the file of the output of ``ndsmc-analyze``."""
        return os.path.join(self.log_dir, 'analyze.log')

    # ----------------------------------------------------------- environment
    def env(self) -> Dict[str, str]:
        """Return the variables run_loop sets for its nodes (on top of the caller's)."""
        o = self.options
        out = {'ROS_DOMAIN_ID': o.domain_id, 'ROS_AUTOMATIC_DISCOVERY_RANGE': o.discovery,
               'PYTHONUNBUFFERED': '1', STATUS_ENV: self.status_file}
        if o.static_peers:   # Jazzy separates static peers by ';'
            out['ROS_STATIC_PEERS'] = o.static_peers.replace(',', ';')
        if self.dds_profile:
            out[DDS_PROFILE_ENV] = self.dds_profile
        return out

    # --------------------------------------------------------- command lines
    def executable(self, exe: str) -> List[str]:
        """Return the command that runs executable ``exe``."""
        if self.launcher:
            return list(self.launcher) + [exe]
        return [f'{self.prefix}/{exe}']

    def _pfile(self, name: str) -> str:
        return f'{self.options.params_dir}/{name}.yaml'

    def _common(self) -> List[str]:
        return ['--params-file', self._pfile('common')]

    def _node_files(self, node: str) -> List[str]:
        """Return ``--params-file`` of the node's file, then of each ``--params`` file."""
        return ['--params-file', self._pfile(node)] + [
            a for f in self.options.param_files for a in ('--params-file', f)]

    def _sim_time(self) -> List[str]:
        return ['-p', 'use_sim_time:=true'] if self.options.timing == 'lockstep' else []

    def _user(self) -> List[str]:
        return [a for p in self.overrides for a in ('-p', p)]

    def lifecycle_args(self, node: str) -> List[str]:
        """Return the extra arguments of a managed node under ``--manual-lifecycle``."""
        if not self.options.manual_lifecycle or node not in params.NODE_NAMES:
            return []
        out = ['-p', f'{node}:autostart:=false']
        if node == PLANT:   # it waits for the operator, not for the graph's start-up
            out += ['-p', f'{PLANT}:wait_timeout_s:=3600.0']
        return out

    def ros_args(self, node: str, overrides_file: Optional[str] = None) -> List[str]:
        """Return the ROS arguments of ``node``.

        What it is started (and respawned) with and what the pre-flight checks; the
        recorder's without its ``output``.

        ``overrides_file`` is the parameters file of the overrides the recorder stores
        (default :attr:`overrides_file`; none without overrides).
        """
        o = self.options
        if node == CONTROLLER:
            return (['--ros-args'] + self._common() + self._node_files(node)
                    + ['-p', f'{node}:mode:={o.mode}'] + self._sim_time() + self._user())
        if node == OBSERVER:
            return (['--ros-args'] + self._common() + self._node_files(node)
                    + self._sim_time() + self._user())
        if node == PLANT:
            wait_for = [OBSERVER, CONTROLLER] + ([RECORDER] if o.record else [])
            recorder = RECORDER if o.record else "''"
            out = ['--ros-args'] + self._common() + self._node_files(node) + [
                '-p', f'{node}:timing:={o.timing}', '-p', f'{node}:duration:={self.duration_f}',
                '-p', f'{node}:wait_for:={_list(wait_for)}',
                '-p', f'{node}:wait_for_recorder:={recorder}']
            if o.mode == 'dsmc_ltro':
                # the controller does not wait for the observer; in lockstep the plant
                # does, so that both estimates are recorded step by step
                out += ['-p', f'{node}:lockstep_sync:='
                              f'{_list([topics.COMMAND.topic, topics.ESTIMATE.topic])}']
            return out + self._sim_time() + self._user()
        if node == RECORDER:
            files = [self._pfile(f) for f in PARAM_FILES] + list(o.param_files)
            if self.overrides:
                files.append(overrides_file or self.overrides_file)
            custom = [f'mode={o.mode}', f'timing={o.timing}', f'duration={self.duration_f}',
                      f'sim={"true" if o.sim else "false"}', f'domain_id={o.domain_id}',
                      f'dt={self.run_dt}']
            return (['--ros-args', '-p', f'custom_data:={_list(custom)}',
                     '-p', f'period_s:={self.run_dt}', '-p', f'params_files:={_list(files)}']
                    + self._sim_time() + self._user())
        if node == VIEWER:
            port = int(o.view or 0)
            http = port + 1 if port else 0
            return (['--ros-args', '-p', f'{node}:port:={port}', '-p', f'{node}:http_port:={http}']
                    + self._sim_time() + self._user())
        raise ValueError(f'no such node {node!r}; one of {", ".join(START_ORDER)}')

    def command(self, node: str, overrides_file: Optional[str] = None) -> List[str]:
        """Return the whole command line ``node`` (or ``composed``) is started with."""
        if node == RECORDER:
            return (self.executable(node) + self.ros_args(node, overrides_file)
                    + ['-p', f'output:={self.bag_dir}'])
        if node == COMPOSED:
            # One process: the three nodes' files (a section per node), the --params
            # files, their node-qualified -p as when alone, after --ros-args and the files.
            head = len(['--ros-args'] + self._common() + self._node_files(CONTROLLER))
            return (self.executable(COMPOSED) + ['--ros-args'] + self._common()
                    + [a for n in params.NODE_NAMES for a in ('--params-file', self._pfile(n))]
                    + self._node_files(CONTROLLER)[2:]
                    + self.ros_args(CONTROLLER)[head:] + self.ros_args(PLANT)[head:]
                    + self.lifecycle_args(CONTROLLER) + self.lifecycle_args(OBSERVER)
                    + self.lifecycle_args(PLANT))
        return self.executable(node) + self.ros_args(node) + self.lifecycle_args(node)

    def restart_command(self, node: str) -> List[str]:
        """Return the command a respawned node is restarted with.

        Its ROS arguments, without ``--manual-lifecycle``'s: it rejoins a running loop by
        itself.
        """
        return self.executable(node) + self.ros_args(node)

    def preflight_args(self, overrides_file: Optional[str] = None) -> List[str]:
        """Return the arguments of ``python -m ndsmc_core.preflight``.

        For every node to be started (the recorder's with ``overrides_file``).
        """
        o = self.options
        nodes = [CONTROLLER, OBSERVER] + ([PLANT] if o.sim else []) + (
            [RECORDER] if o.record else []) + ([VIEWER] if o.view else [])
        return [a for n in nodes for a in ['--node', n] + self.ros_args(n, overrides_file)]

    def view_text(self) -> str:
        """Return where ``--view`` serves the loop ('' without it), as run_loop says it."""
        if not self.options.view:
            return ''
        port = int(self.options.view)
        where = (f'ws://127.0.0.1:{port} (Foxglove app), http://127.0.0.1:{port + 1}/ (web page)'
                 if port else 'on free ports')
        return f'live view {where}; the addresses are in {self.log_file(VIEWER)}'

    def lifecycle_nodes(self) -> List[str]:
        """Return the managed nodes an operator drives here under ``--manual-lifecycle``."""
        want = wanted_nodes(self.options)
        return [n for n in (CONTROLLER, OBSERVER, PLANT)
                if n in want and (n != PLANT or self.options.sim)]

    def as_dict(self) -> Dict[str, Any]:
        """Return the plan as JSON-ready data.

        Every process's command line, the stop rounds, the paths and the environment.
        """
        return {'nodes': {n: self.command(n) for n in self.nodes},
                'stop_order': [list(n) for n, _ in self.stop_order()],
                'respawn': {'nodes': list(RESPAWNABLE) if self.options.respawn else [],
                            'delay_s': self.respawn_delay, 'max': self.respawn_max},
                'bag_dir': self.bag_dir, 'log_dir': self.log_dir,
                'events_file': self.events_file, 'env': self.env()}


def _maybe(text: str, fn) -> str:
    """``fn(text)``, or ``text`` itself where it is a template (``${...}``)."""
    return text if text.startswith('${') else fn(text)


def common_dt(params_dir: str, param_files: Sequence[str] = ()) -> str:
    """Return the dt of ``params_dir/common.yaml`` and the ``--params`` files as text.

    The paper's without one.
    """
    values = params.load([os.path.join(params_dir, 'common.yaml')] + list(param_files),
                         params.COMMON_SECTION)
    return repr(float(values.get('dt', params.DT)))


COMPOSE_HEADER = """\
# Generated by `python -m ndsmc_core.runplan --compose docker/compose.yaml` from the plan
# of scripts/run_loop.sh (ndsmc_core/runplan.py); do not edit by hand.
#
# The ndsmc graph as four services on one ROS domain: recorder, controller, observer
# and plant, each its own container from the image docker/build.sh makes.
#
#   bash docker/build.sh
#   NDSMC_UID=$(id -u) NDSMC_GID=$(id -g) NDSMC_BAG=compose_1 \\
#       docker compose -f docker/compose.yaml up --abort-on-container-exit
#   bash docker/run.sh -- ndsmc-analyze bags/compose_1      # metrics, figures, report.md
#
# The plant runs MODE's loop in real time for DURATION seconds and exits; with
# --abort-on-container-exit compose then stops the others (the recorder closes the bag
# on SIGTERM). DDS finds the services on the compose network (SUBNET discovery); a
# hardware driver on the host or the LAN joins with the same ROS_DOMAIN_ID once the
# services use `network_mode: host` instead. The bag lands in ../bags/NDSMC_BAG (an
# existing name is refused: pick a new one per run).
x-node: &node
  image: ${NDSMC_IMAGE:-ndsmc:latest}
  # the bag belongs to the caller (NDSMC_UID/NDSMC_GID), as with docker/run.sh
  user: "${NDSMC_UID:-1000}:${NDSMC_GID:-1000}"
  environment:
    ROS_DOMAIN_ID: ${ROS_DOMAIN_ID:-42}
    ROS_AUTOMATIC_DISCOVERY_RANGE: SUBNET
    PYTHONUNBUFFERED: "1"
  volumes:
    - ../config:/ndsmc/config:ro
  networks: [ros]
  init: true
  stop_signal: SIGINT
  stop_grace_period: 20s

services:
"""
#: The compose service of each node, and what else it needs.
COMPOSE_SERVICES = ((RECORDER, RECORDER, ['    volumes:', '      - ../config:/ndsmc/config:ro',
                                          '      - ../bags:/ndsmc/bags']),
                    (CONTROLLER, CONTROLLER, []), ('observer', OBSERVER, []),
                    ('plant', PLANT, ['    depends_on: [recorder, controller, observer]']))


def compose_plan() -> Plan:
    """Return the plan docker/compose.yaml runs.

    The paths inside the image, the mode, duration and domain left to compose's
    variables (MODE, DURATION, ROS_DOMAIN_ID, NDSMC_BAG).
    """
    o = RunOptions(mode='${MODE:-dsmc}', duration='${DURATION:-10.0}',
                   domain_id='${ROS_DOMAIN_ID:-42}', params_dir='config', bags_dir='bags',
                   bag='${NDSMC_BAG:-compose}')
    # config/common.yaml is written from params.DT (configgen), so this is its dt
    return Plan(o, run_dt=repr(params.DT))


_PLAIN_ITEM = re.compile(r'[A-Za-z0-9_./:=-]+')


def _yaml_item(text: str) -> str:
    return text if _PLAIN_ITEM.fullmatch(text) else json.dumps(text)


def compose_text(plan: Optional[Plan] = None) -> str:
    """Return docker/compose.yaml: one service per node, its command from the plan."""
    plan = plan or compose_plan()
    lines = [COMPOSE_HEADER.rstrip('\n')]
    for service, node, extra in COMPOSE_SERVICES:
        lines += [f'  {service}:', '    <<: *node'] + extra + ['    command:']
        lines += [f'      - {_yaml_item(a)}' for a in plan.command(node)]
        lines.append('')
    lines += ['networks:', '  ros: {}']
    return '\n'.join(lines) + '\n'


# ------------------------------------------------------------ the plan, for bash
def _sh(name: str, value: Any) -> str:
    if isinstance(value, (list, tuple)):
        return f'{name}=(' + ' '.join(shlex.quote(str(v)) for v in value) + ')'
    if isinstance(value, bool):
        value = int(value)
    return f'{name}={shlex.quote(str(value))}'


def shell_text(plan: Plan) -> str:
    """Return the plan as bash assignments, for run_loop.sh to ``eval``.

    ``nodes`` (the processes in start order), ``cmd_NODE`` (each one's command line),
    ``restart_NODE`` (a respawnable node's), ``stop_round_I`` (the nodes of stop round I)
    and ``stop_rounds`` (each round's grace, whole seconds), ``preflight`` (with
    ``@OVERRIDES@`` for the overrides file the pre-flight reads), ``overrides``, the
    paths, the values the messages show, and ``export`` of the nodes' environment.
    """
    o = plan.options
    lines = [_sh('nodes', plan.nodes)]
    lines += [_sh(f'cmd_{n}', plan.command(n)) for n in plan.nodes]
    respawnable = [n for n in plan.nodes if plan.respawn_decision(n, 0) == 'restart']
    lines += [_sh(f'restart_{n}', plan.restart_command(n)) for n in respawnable]
    lines += [_sh(f'stop_round_{i}', nodes) for i, (nodes, _) in enumerate(plan.stop_order())]
    lines += [
        _sh('preflight', plan.preflight_args(OVERRIDES_TOKEN)),
        _sh('overrides', plan.overrides),
        _sh('respawnable', ' ' + ' '.join(respawnable) + ' '),
        _sh('respawn_delay', o.respawn_delay), _sh('respawn_max', plan.respawn_max),
        _sh('stop_rounds', [int(s) for _, s in plan.stop_order()]),
        _sh('kill_grace_s', int(KILL_GRACE)),
        _sh('bag_dir', plan.bag_dir), _sh('log_dir', plan.log_dir),
        _sh('events_file', plan.events_file), _sh('status_file', plan.status_file),
        _sh('progress_waiting', progress_text(None)),
        _sh('overrides_file', plan.overrides_file), _sh('analyze_log', plan.analyze_log),
        _sh('plant_name', plan.plant_process or ''),
        _sh('plant_log', plan.log_file(plan.plant_process or PLANT)),
        _sh('records_here', plan.records_here),
        _sh('record', o.record), _sh('figures', o.figures), _sh('sim', o.sim),
        _sh('mode', o.mode),
        _sh('timing', o.timing), _sh('duration', o.duration),
        _sh('duration_f', plan.duration_f), _sh('open_ended', plan.open_ended),
        _sh('manual_lc', o.manual_lifecycle),
        _sh('lifecycle_nodes', ' '.join(plan.lifecycle_nodes())),
        _sh('bags_dir', o.bags_dir), _sh('host_nodes', _host_nodes(o)),
        _sh('view_text', plan.view_text()),
        _sh('prefix', plan.prefix)]
    lines += ['export ' + _sh(k, v) for k, v in plan.env().items()]
    return '\n'.join(lines) + '\n'


def _host_nodes(o: RunOptions) -> str:
    """``--nodes`` as given (run_loop says so), '' where it names all four in order."""
    named = ' '.join(NODE_ALIASES.get(n, n) for n in split_list(o.nodes))
    return '' if named == ' '.join(HOST_NODES) else named


#: Stands for the overrides file in :func:`shell_text`'s ``preflight``.
OVERRIDES_TOKEN = '@OVERRIDES@'


def plan_from_argv(argv: Sequence[str], root: str, ros2: bool = False,
                   stamp: Optional[str] = None,
                   environ: Optional[Dict[str, str]] = None) -> Optional[Plan]:
    """Return the plan of run_loop's arguments ``argv`` (None for ``--help``).

    Parameters
    ----------
    argv : sequence of str
        run_loop's arguments.
    root : str
        The repository: the default folders and the install prefix are in it.
    ros2 : bool
        True where ``ros2 run ndsmc`` starts the executables; else they are run from the
        install prefix, and each must be there.
    stamp : str, optional
        The UTC time for the default bag name; now without it.
    environ : dict, optional
        The caller's environment (``os.environ`` without it): a Fast DDS profiles file
        named there (:data:`DDS_PROFILE_ENV`) is kept, else with ``--respawn`` the
        nodes get :data:`DDS_PROFILE`.

    Raises
    ------
    PlanError
        With run_loop's message for a refused option, a missing parameter file or a
        missing executable.
    """
    o = parse(argv, root)
    if o is None:
        return None
    check_params_dir(o.params_dir)
    check_param_files(o.param_files)
    o = dataclasses.replace(o, params_dir=os.path.abspath(o.params_dir),
                            bags_dir=os.path.abspath(o.bags_dir),
                            param_files=tuple(os.path.abspath(f) for f in o.param_files))
    prefix = os.path.join(os.path.abspath(root), str(PREFIX))
    if not ros2:
        for exe in START_ORDER + (COMPOSED,):
            if not os.access(os.path.join(prefix, exe), os.X_OK):
                raise PlanError(f"{prefix}/{exe} is missing; run 'make setup' "
                                '(or scripts/build.sh)')
    run_dt = ros_double(o.dt, '%.9g') if o.dt else common_dt(o.params_dir, o.param_files)
    env = os.environ if environ is None else environ
    profile = ('' if env.get(DDS_PROFILE_ENV) or not o.respawn
               else os.path.join(os.path.abspath(root), str(DDS_PROFILE)))
    return Plan(o, run_dt=run_dt, launcher=('ros2', 'run', 'ndsmc') if ros2 else (),
                prefix=prefix, stamp=stamp or time.strftime('%Y%m%d-%H%M%S', time.gmtime()),
                dds_profile=profile)


# ------------------------------------------------------------------------ the CLI
def main(argv: Optional[Sequence[str]] = None) -> int:
    """``python -m ndsmc_core.runplan`` (see the module docstring)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ('-h', '--help'):
        print(usage(), end='')
        return 0
    if argv[0] == '--docs' and len(argv) > 1:
        for p in argv[1:]:
            update_docs(pathlib.Path(p))
        return 0
    if argv[0] == '--compose' and len(argv) == 2:
        pathlib.Path(argv[1]).write_text(compose_text(), encoding='utf-8')
        return 0
    if argv[0] in ('plan', 'shell'):
        ros2 = argv[0] == 'shell' and argv[1:2] == ['--ros2']
        try:
            plan = plan_from_argv(argv[1 + ros2:], os.environ.get('NDSMC_ROOT', '.'), ros2)
        except PlanError as exc:
            if exc.usage:
                print(usage(), end='', file=sys.stderr)
            print(f'run_loop: {exc}', file=sys.stderr)
            return EXIT_BAD_OPTIONS
        if plan is None:
            text = usage()
            print(f'printf %s {shlex.quote(text)}; exit 0' if argv[0] == 'shell' else text,
                  end='\n' if argv[0] == 'shell' else '')
        elif argv[0] == 'shell':
            print(shell_text(plan), end='')
        else:
            print(json.dumps(plan.as_dict(), indent=2))
        return 0
    print(f'runplan: unexpected arguments {argv!r}; expected --help, plan [OPTIONS], '
          'shell [--ros2] [OPTIONS], --compose FILE or --docs FILE...', file=sys.stderr)
    return EXIT_BAD_OPTIONS


if __name__ == '__main__':
    sys.exit(main())
