"""The plan of a run_loop.sh run (ndsmc_core.runoptions, runplan, runevents), ROS-free.

The options refused with run_loop's messages, each node's command line, the order, the
respawn rule, events.json and the plant's status file.
"""

import json
import os
import pathlib
import subprocess

import pytest

from ndsmc_core import params, runevents, runoptions, runplan

ROOT = pathlib.Path(__file__).resolve().parents[1]
CONFIG = ROOT / 'config'
P = 'cfg'   # a params dir by name: the command lines do not read it


def plan_of(*argv, run_dt='0.01'):
    o = runoptions.parse(list(argv) + ['--params-dir', P, '--bags-dir', 'B'], env={})
    return runplan.Plan(o, run_dt=run_dt, stamp='20260101-000000')


def files(*names):
    return [a for n in names for a in ('--params-file', f'{P}/{n}.yaml')]


# ------------------------------------------------------------------------ options
@pytest.mark.parametrize('argv, message', [
    (['--mode', 'pid'], "--mode must be smc, dsmc or dsmc_ltro, not 'pid'"),
    (['--timing', 'fast'], "--timing must be real_time or lockstep, not 'fast'"),
    (['--domain-id', '233'], "--domain-id must be 0..232, not '233'"),
    (['--domain-id', '-1'], "--domain-id must be 0..232, not '-1'"),
    (['--duration', '-1'], "--duration must be a number of seconds >= 0, not '-1'"),
    (['--duration', '1e3'], "--duration must be a number of seconds >= 0, not '1e3'"),
    (['--dt', '0'], "--dt must be a sampling period in seconds > 0, not '0'"),
    (['--dt', 'fast'], "--dt must be a sampling period in seconds > 0, not 'fast'"),
    (['--no-sim', '--timing', 'lockstep'],
     '--no-sim needs --timing real_time (a hardware driver owns its time)'),
    (['--respawn-delay', 'x'], "--respawn-delay must be a number of seconds >= 0, not 'x'"),
    (['--respawn-max', '1.5'], "--respawn-max must be a whole number >= 0, not '1.5'"),
    (['--composed', '--no-sim'],
     '--composed runs the plant simulator with the other nodes; not with --no-sim'),
    (['--composed', '--respawn'], '--composed runs the nodes in one process, which '
                                  '--respawn cannot restart one by one'),
    (['--composed', '--nodes', 'controller'],
     '--composed runs the three loop nodes on one host; not with --nodes'),
    (['--figures', 'some'], "--figures must be all or none, not 'some'"),
    (['--discovery-range', 'LAN'],
     "--discovery-range must be LOCALHOST, SUBNET or SYSTEM_DEFAULT, not 'LAN'"),
    (['--static-peers', 'a b'], '--static-peers takes addresses separated by commas, not '
                                "'a b'"),
    (['--static-peers', 'h1,,h2'], '--static-peers takes addresses separated by commas, '
                                   "not 'h1,,h2'"),
    (['--nodes', 'plant'], '--nodes takes plant_sim, neural_observer, controller, recorder '
                           "(comma-separated), not 'plant'"),
    (['--nodes', 'viewer'], '--nodes takes plant_sim, neural_observer, controller, recorder '
                            "(comma-separated), not 'viewer'"),
    (['--view', '65535'], "--view takes a TCP port 0..65534 (the page is on PORT+1), not "
                          "'65535'"),
    (['--view', 'web'], "--view takes a TCP port 0..65534 (the page is on PORT+1), not 'web'"),
    (['--mode'], '--mode needs a value (smc|dsmc|dsmc_ltro)'),
    (['--bag', ''], '--bag needs a value (NAME)'),
])
def test_every_bad_option_is_refused_with_run_loops_message(argv, message):
    with pytest.raises(runoptions.PlanError) as exc:
        runoptions.parse(argv, env={})
    assert str(exc.value) == message
    assert not exc.value.usage


def test_an_unknown_argument_is_refused_with_the_usage():
    with pytest.raises(runoptions.PlanError) as exc:
        runoptions.parse(['--mdoe', 'smc'], env={})
    assert str(exc.value) == 'unknown argument --mdoe' and exc.value.usage


@pytest.mark.parametrize('argv', [['--help'], ['-h'], ['--mode', 'smc', '--help']])
def test_help_is_no_options(argv):
    assert runoptions.parse(argv, env={}) is None


def test_defaults_are_run_loops():
    o = runoptions.parse([], root='/r', env={'ROS_DOMAIN_ID': '7'})
    assert (o.mode, o.duration, o.timing, o.dt, o.sim, o.record) == (
        'dsmc', '10', 'real_time', '', True, True)
    assert (o.params_dir, o.bags_dir, o.domain_id) == ('/r/config', '/r/bags', '7')
    assert (o.respawn, o.respawn_delay, o.respawn_max) == (False, '1.0', '3')
    assert runoptions.parse([], env={}).domain_id == '0'


@pytest.mark.parametrize('argv', [['--nodes', 'controller,'], ['--static-peers', 'h1,h2,'],
                                  ['--duration', '7.'], ['--dt', '.5e-3'],
                                  ['--domain-id', '232'], ['--nodes', 'observer']])
def test_what_bash_accepts_is_accepted(argv):
    assert runoptions.parse(argv, env={}) is not None


def test_a_params_dir_without_a_file_is_refused(tmp_path):
    (tmp_path / 'common.yaml').write_text('{}\n')
    with pytest.raises(runoptions.PlanError, match='missing parameter file .*/plant_sim.yaml'):
        runoptions.check_params_dir(str(tmp_path))
    runoptions.check_params_dir(str(CONFIG))


def test_the_usage_lists_every_option():
    text = runoptions.usage()
    for o in runoptions.OPTIONS:
        assert text.count(o.flag + ' ') + text.count(o.flag + ']') >= 2, o.flag
    assert '--manual-lifecycle' in text and max(len(ln) for ln in text.splitlines()) <= 92


# ------------------------------------------------------------------ command lines
def test_the_default_command_lines():
    p = plan_of()
    exe = 'ros2_ws/install/ndsmc/lib/ndsmc/'
    assert p.nodes == ('recorder', 'controller', 'neural_observer', 'plant_sim')
    assert p.command('controller') == [exe + 'controller', '--ros-args'] + files(
        'common', 'controller') + ['-p', 'controller:mode:=dsmc']
    assert p.command('neural_observer') == [exe + 'neural_observer', '--ros-args'] + files(
        'common', 'neural_observer')
    assert p.command('plant_sim') == [exe + 'plant_sim', '--ros-args'] + files(
        'common', 'plant_sim') + [
        '-p', 'plant_sim:timing:=real_time', '-p', 'plant_sim:duration:=10.000000',
        '-p', "plant_sim:wait_for:=['neural_observer','controller','recorder']",
        '-p', 'plant_sim:wait_for_recorder:=recorder']
    pf = ','.join(f"'{P}/{n}.yaml'" for n in ('common',) + params.NODE_NAMES)
    assert p.command('recorder') == [
        exe + 'recorder', '--ros-args', '-p',
        "custom_data:=['mode=dsmc','timing=real_time','duration=10.000000','sim=true',"
        "'domain_id=0','dt=0.01']", '-p', 'period_s:=0.01', '-p', f'params_files:=[{pf}]',
        '-p', 'output:=B/dsmc_real_time_20260101-000000']


def test_ros2_run_is_the_launcher_where_there_is_ros2cli():
    o = runoptions.parse([], env={})
    p = runplan.Plan(o, launcher=('ros2', 'run', 'ndsmc'))
    assert p.command('controller')[:5] == ['ros2', 'run', 'ndsmc', 'controller', '--ros-args']


@pytest.mark.parametrize('mode', params.MODES)
@pytest.mark.parametrize('timing', params.TIMINGS)
def test_mode_and_timing(mode, timing):
    p = plan_of('--mode', mode, '--timing', timing)
    sim_time = ['-p', 'use_sim_time:=true'] if timing == 'lockstep' else []
    ctrl = p.ros_args('controller')
    assert ctrl[ctrl.index(f'controller:mode:={mode}') - 1] == '-p'
    assert ctrl[-len(sim_time) or len(ctrl):] == sim_time
    plant = p.ros_args('plant_sim')
    assert f'plant_sim:timing:={timing}' in plant
    sync = "plant_sim:lockstep_sync:=['/controller/command','/observer/estimate']"
    assert (sync in plant) == (mode == 'dsmc_ltro')
    for node in p.nodes:
        assert (p.ros_args(node)[-2:] == sim_time) or not sim_time, node


def test_no_record_and_no_sim():
    p = plan_of('--no-record', '--no-sim')
    assert p.nodes == ('controller', 'neural_observer')
    assert p.plant_process is None and not p.records_here
    assert p.bag_name == 'dsmc_real_time_hw_20260101-000000'
    plant = plan_of('--no-record').ros_args('plant_sim')
    assert "plant_sim:wait_for:=['neural_observer','controller']" in plant
    assert "plant_sim:wait_for_recorder:=''" in plant
    assert "'sim=false'" in plan_of('--no-sim').ros_args('recorder')[2]


def test_dt_and_params_are_overrides_of_every_node_in_order():
    p = plan_of('--dt', '1e-3', '--param', 'controller:dsmc.k:=[2.0,2.0]',
                '--param', 'recorder:rotate_s:=60.0', run_dt='0.001')
    assert p.overrides == ('controller:dsmc.k:=[2.0,2.0]', 'recorder:rotate_s:=60.0',
                           'plant_sim:dt:=0.001', 'neural_observer:dt:=0.001',
                           'controller:dt:=0.001')
    want = [a for o in p.overrides for a in ('-p', o)]
    for node in p.nodes:
        assert p.ros_args(node)[-len(want):] == want, node
    rec = p.ros_args('recorder')
    assert 'period_s:=0.001' in rec and "'dt=0.001'" in rec[2]
    assert rec[rec.index('period_s:=0.001') + 2].endswith(f",'{p.overrides_file}']")
    assert ",'/tmp/o.yaml']" in p.ros_args('recorder', '/tmp/o.yaml')[6]
    assert "params_files:=['cfg/common.yaml'" in plan_of().ros_args('recorder')[6]
    assert 'overrides' not in plan_of().ros_args('recorder')[6]


@pytest.mark.parametrize('text, ros', [('0.001', '0.001'), ('1e-3', '0.001'), ('2', '2.0'),
                                       ('.5', '0.5'), ('1e-12', '1e-12')])
def test_dt_is_a_ros_double(text, ros):
    assert runplan.ros_double(text, '%.9g') == ros
    assert plan_of('--dt', text).dt_override == ros


def test_manual_lifecycle_starts_the_managed_nodes_unconfigured():
    p = plan_of('--manual-lifecycle')
    assert p.command('controller')[-2:] == ['-p', 'controller:autostart:=false']
    assert p.command('neural_observer')[-2:] == ['-p', 'neural_observer:autostart:=false']
    assert p.command('plant_sim')[-4:] == ['-p', 'plant_sim:autostart:=false',
                                           '-p', 'plant_sim:wait_timeout_s:=3600.0']
    assert 'autostart' not in ' '.join(p.command('recorder'))
    # a respawned node rejoins the running loop by itself
    assert 'autostart' not in ' '.join(p.restart_command('controller'))
    assert p.lifecycle_nodes() == ['controller', 'neural_observer', 'plant_sim']
    assert plan_of('--manual-lifecycle', '--no-sim').lifecycle_nodes() == [
        'controller', 'neural_observer']


def test_composed_runs_the_three_loop_nodes_in_one_process():
    p = plan_of('--composed', '--manual-lifecycle', '--mode', 'dsmc_ltro')
    assert p.nodes == ('recorder', 'composed') and p.plant_process == 'composed'
    cmd = p.command('composed')
    assert cmd[:2] == ['ros2_ws/install/ndsmc/lib/ndsmc/composed', '--ros-args']
    assert cmd[2:10] == files('common', 'plant_sim', 'neural_observer', 'controller')
    assert cmd[10:12] == ['-p', 'controller:mode:=dsmc_ltro']
    plant = p.ros_args('plant_sim')[5:]
    assert cmd[12:12 + len(plant)] == plant
    assert cmd[12 + len(plant):] == (p.lifecycle_args('controller')
                                     + p.lifecycle_args('neural_observer')
                                     + p.lifecycle_args('plant_sim'))
    assert plan_of('--composed', '--no-record').nodes == ('composed',)


def test_params_files_lay_over_each_nodes_file_in_order_and_are_recorded():
    p = plan_of('--params', 'a.yaml', '--params', 'b.yaml')
    over = ['--params-file', 'a.yaml', '--params-file', 'b.yaml']
    assert p.ros_args('controller')[:9] == ['--ros-args'] + files('common', 'controller') + over
    assert p.ros_args('neural_observer') == ['--ros-args'] + files(
        'common', 'neural_observer') + over
    assert p.ros_args('plant_sim')[:9] == ['--ros-args'] + files('common', 'plant_sim') + over
    rec = p.ros_args('recorder')
    pf = ','.join([f"'{P}/{n}.yaml'" for n in ('common',) + params.NODE_NAMES]
                  + ["'a.yaml'", "'b.yaml'"])
    assert f'params_files:=[{pf}]' in rec
    composed = plan_of('--composed', '--params', 'a.yaml').command('composed')
    assert composed[2:12] == files('common', 'plant_sim', 'neural_observer', 'controller') + [
        '--params-file', 'a.yaml']
    assert composed.count('a.yaml') == 1 and composed[12:14] == ['-p', 'controller:mode:=dsmc']


def test_a_params_file_that_does_not_exist_is_refused(tmp_path):
    with pytest.raises(runoptions.PlanError, match='--params nope.yaml: no such parameter file'):
        runplan.plan_from_argv(['--params-dir', str(CONFIG), '--params', 'nope.yaml'],
                               str(tmp_path), ros2=True)
    p = runplan.plan_from_argv(['--params-dir', str(CONFIG), '--params',
                                str(CONFIG / 'variants' / 'paper.yaml')], str(tmp_path),
                               ros2=True, stamp='x')
    assert p.options.param_files == (str(CONFIG / 'variants' / 'paper.yaml'),)


def test_nodes_starts_only_the_named_here_in_start_order():
    p = plan_of('--nodes', 'plant_sim,observer')
    assert p.nodes == ('neural_observer', 'plant_sim') and not p.records_here
    assert plan_of('--nodes', 'recorder', '--no-sim').nodes == ('recorder',)
    assert plan_of('--nodes', 'plant_sim', '--no-sim').nodes == ()


@pytest.mark.parametrize('argv, port, http', [
    (['--view'], 8765, 8766), (['--view', '--mode', 'smc'], 8765, 8766),
    (['--view', '9000'], 9000, 9001), (['--view', '0'], 0, 0)])
def test_view_starts_the_viewer_beside_the_run(argv, port, http):
    p = plan_of(*argv)
    assert p.nodes == ('recorder', 'viewer', 'controller', 'neural_observer', 'plant_sim')
    assert p.command('viewer') == ['ros2_ws/install/ndsmc/lib/ndsmc/viewer', '--ros-args',
                                   '-p', f'viewer:port:={port}', '-p',
                                   f'viewer:http_port:={http}']
    # the plant does not wait for it; it stops with the loop nodes, before the recorder
    assert 'viewer' not in ' '.join(p.ros_args('plant_sim'))
    assert p.stop_order()[0][0][-1] == 'viewer' and p.stop_order()[1][0] == ('recorder',)
    assert p.preflight_args()[-len(p.ros_args('viewer')) - 2:] == (
        ['--node', 'viewer'] + p.ros_args('viewer'))
    assert p.respawn_decision('viewer', 0) == 'end'
    assert str(port or 'free ports') in p.view_text() and p.log_file('viewer') in p.view_text()
    assert plan_of('--view', '--nodes', 'controller').nodes == ('viewer', 'controller')
    assert plan_of('--view', '--composed').nodes == ('recorder', 'viewer', 'composed')
    assert plan_of().view_text() == '' and 'viewer' not in plan_of().nodes


def test_preflight_args_cover_every_node_to_be_started():
    p = plan_of('--no-record')
    assert p.preflight_args() == (['--node', 'controller'] + p.ros_args('controller')
                                  + ['--node', 'neural_observer']
                                  + p.ros_args('neural_observer')
                                  + ['--node', 'plant_sim'] + p.ros_args('plant_sim'))
    assert p.preflight_args().count('--node') == 3
    assert plan_of().preflight_args().count('--node') == 4
    assert plan_of('--no-sim', '--no-record').preflight_args().count('--node') == 2


def test_environment_and_paths():
    p = plan_of('--bag', 'b1', '--domain-id', '12', '--discovery-range', 'SUBNET',
                '--static-peers', '10.0.0.2,host3')
    assert p.env() == {'ROS_DOMAIN_ID': '12', 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET',
                       'PYTHONUNBUFFERED': '1', runevents.STATUS_ENV: p.status_file,
                       'ROS_STATIC_PEERS': '10.0.0.2;host3'}
    assert (p.bag_dir, p.log_dir) == ('B/b1', 'B/b1.logs')
    assert p.events_file == 'B/b1.logs/events.json'
    assert p.status_file == 'B/b1.logs/plant_sim.status.json'
    assert p.log_file('controller') == 'B/b1.logs/controller.log'


# ------------------------------------------------------------- order and respawn
def test_stop_order_is_the_loop_nodes_in_reverse_then_the_recorder():
    assert plan_of().stop_order() == [
        (('plant_sim', 'neural_observer', 'controller'), 10.0), (('recorder',), 20.0)]
    assert plan_of('--composed').stop_order() == [(('composed',), 10.0), (('recorder',), 20.0)]
    assert plan_of('--no-record').stop_order()[1] == ((), 20.0)


@pytest.mark.parametrize('argv, node, restarts, decision', [
    ([], 'controller', 0, 'end'),
    (['--respawn'], 'controller', 0, 'restart'),
    (['--respawn'], 'neural_observer', 2, 'restart'),
    (['--respawn'], 'neural_observer', 3, 'exhausted'),
    (['--respawn', '--respawn-max', '0'], 'controller', 0, 'exhausted'),
    (['--respawn'], 'plant_sim', 0, 'end'),
    (['--respawn'], 'recorder', 0, 'end'),
])
def test_respawn_decisions(argv, node, restarts, decision):
    assert plan_of(*argv).respawn_decision(node, restarts) == decision


def test_the_plan_as_json():
    d = plan_of('--respawn', '--respawn-delay', '0.5').as_dict()
    assert json.loads(json.dumps(d)) == d
    assert d['respawn'] == {'nodes': ['neural_observer', 'controller'], 'delay_s': 0.5,
                            'max': 3}
    assert list(d['nodes']) == ['recorder', 'controller', 'neural_observer', 'plant_sim']


# --------------------------------------------------------------- the plan in bash
def test_bash_reads_the_plan_back_as_it_is():
    """run_loop.sh evals shell_text: every array and value arrives whole, quotes and all."""
    p = plan_of('--param', 'plant_sim:x0:=[1.0, 0.0]', '--bag', "it's a bag",
                '--respawn', '--nodes', 'controller,observer,plant_sim')
    script = runplan.shell_text(p) + (
        'for n in "${nodes[@]}"; do declare -n c="cmd_$n"; printf "%s\\0" "$n" "${c[@]}";'
        ' printf "\\n"; done; declare -n r=restart_controller; printf "%s\\0" "${r[@]}";'
        ' printf "\\n%s|%s|%s|%s\\n" "$bag_dir" "$respawnable" "$host_nodes" '
        '"$NDSMC_STATUS_FILE"')
    out = subprocess.run(['bash', '-c', script], capture_output=True, text=True,
                         check=True).stdout.split('\n')
    got = {ln.split('\0')[0]: ln.split('\0')[1:-1] for ln in out[:3]}
    assert got == {n: p.command(n) for n in p.nodes}
    assert out[3].split('\0')[:-1] == p.restart_command('controller')
    assert out[4] == (f'{p.bag_dir}| controller neural_observer |controller neural_observer '
                      f'plant_sim|{p.status_file}')


@pytest.mark.parametrize('argv, figures', [([], 'all'), (['--figures', 'none'], 'none')])
def test_bash_gets_what_the_analysis_draws(argv, figures):
    """run_loop passes ``--figures`` on to ``ndsmc-analyze``; all unless told none."""
    script = runplan.shell_text(plan_of(*argv)) + 'printf "%s" "$figures"'
    out = subprocess.run(['bash', '-c', script], capture_output=True, text=True, check=True)
    assert out.stdout == figures


@pytest.mark.parametrize('argv', [[], ['--no-record'], ['--composed'],
                                  ['--nodes', 'recorder,controller']])
def test_bash_gets_the_stop_rounds_the_plant_log_and_the_waiting_text(argv):
    """run_loop stops round by round from the plan: its nodes and grace per round."""
    p = plan_of(*argv)
    script = runplan.shell_text(p) + (
        'for ((r = 0; r < ${#stop_rounds[@]}; r++)); do declare -n s="stop_round_$r";'
        ' printf "%s|%s\\n" "${stop_rounds[$r]}" "${s[*]+"${s[*]}"}"; done;'
        ' printf "%s|%s|%s|%s\\n" "$kill_grace_s" "$plant_log" "$overrides_file"'
        ' "$progress_waiting"')
    out = subprocess.run(['bash', '-c', script], capture_output=True, text=True,
                         check=True).stdout.splitlines()
    assert out[:-1] == [f'{int(s)}|{" ".join(nodes)}' for nodes, s in p.stop_order()]
    plant = p.plant_process or 'plant_sim'
    assert out[-1] == (f'{int(runplan.KILL_GRACE)}|{p.log_file(plant)}|{p.overrides_file}|'
                       f'{runevents.progress_text(None)}')


def test_plan_from_argv_checks_the_files_and_the_executables(tmp_path):
    with pytest.raises(runoptions.PlanError, match='recorder is missing; run .make setup'):
        runplan.plan_from_argv(['--params-dir', str(CONFIG)], str(tmp_path))
    p = runplan.plan_from_argv(['--params-dir', str(CONFIG), '--bags-dir', 'rel'],
                               str(tmp_path), ros2=True, stamp='x')
    assert p.options.bags_dir == os.path.abspath('rel') and p.run_dt == repr(params.DT)
    assert p.command('controller')[:4] == ['ros2', 'run', 'ndsmc', 'controller']
    with pytest.raises(runoptions.PlanError, match='missing parameter file'):
        runplan.plan_from_argv(['--params-dir', str(tmp_path)], str(tmp_path), ros2=True)
    assert runplan.plan_from_argv(['--help'], str(tmp_path)) is None


def test_with_respawn_the_nodes_get_the_projects_fast_dds_profile_unless_the_caller_names_one():
    argv = ['--params-dir', str(CONFIG), '--respawn']
    p = runplan.plan_from_argv(argv, str(ROOT), ros2=True, stamp='x', environ={})
    assert p.env()[runplan.DDS_PROFILE_ENV] == str(ROOT / 'config' / 'fastdds.xml')
    assert 'export FASTRTPS_DEFAULT_PROFILES_FILE=' in runplan.shell_text(p)
    # without --respawn Fast DDS's defaults (the profile's traffic costs misses at 1 kHz)
    p = runplan.plan_from_argv(argv[:-1], str(ROOT), ros2=True, stamp='x', environ={})
    assert runplan.DDS_PROFILE_ENV not in p.env()
    assert 'FASTRTPS_DEFAULT_PROFILES_FILE' not in runplan.shell_text(p)
    own = {runplan.DDS_PROFILE_ENV: '/my/profile.xml'}
    p = runplan.plan_from_argv(argv, str(ROOT), ros2=True, stamp='x', environ=own)
    assert runplan.DDS_PROFILE_ENV not in p.env()     # the caller's is inherited, kept
    # docker/compose.yaml's services run without it
    assert runplan.DDS_PROFILE_ENV not in runplan.compose_plan().env()


def test_the_fast_dds_profile_sets_what_it_says():
    """config/fastdds.xml: a default participant and writer profile, the documented times."""
    import xml.etree.ElementTree as ET
    ns = {'f': 'http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles'}
    root = ET.parse(ROOT / runplan.DDS_PROFILE).getroot()

    def seconds(path):
        el = root.find(path, ns)
        return int(el.find('f:sec', ns).text) + int(el.find('f:nanosec', ns).text) * 1e-9
    part = 'f:participant[@is_default_profile="true"]/f:rtps/f:builtin/f:discovery_config/'
    assert seconds(part + 'f:leaseAnnouncement') == pytest.approx(0.2)
    assert seconds(part + 'f:leaseDuration') == pytest.approx(10.0)
    writer = 'f:data_writer[@is_default_profile="true"]/f:times/f:heartbeatPeriod'
    assert seconds(writer) == pytest.approx(0.1)


# ------------------------------------------------------------------------ events
def test_events_are_json_whatever_the_names(tmp_path):
    path = str(tmp_path / 'events.json')
    ev = runevents.Events()
    ev.add('con"trol\\ler\n', 'died', 12.5, **runevents.died_fields(-9))
    ev.add('controller', 'restarted', 13.0, attempt=1)
    ev.write(path)
    doc = json.loads(pathlib.Path(path).read_text())
    assert doc == {'version': 1, 'events': [
        {'node': 'con"trol\\ler\n', 'event': 'died', 'wall_time': 12.5, 'exit_status': 137,
         'signal': 'SIGKILL'},
        {'node': 'controller', 'event': 'restarted', 'wall_time': 13.0, 'attempt': 1}]}
    assert runevents.Events.load(path).events == doc['events']
    assert runevents.Events.load(str(tmp_path / 'none.json')).events == []
    with pytest.raises(ValueError, match='not finite'):
        ev.add('controller', 'died', float('nan'))


@pytest.mark.parametrize('rc, fields', [
    (0, {'exit_status': 0}), (1, {'exit_status': 1}),
    (-15, {'exit_status': 143, 'signal': 'SIGTERM'}),
    (137, {'exit_status': 137, 'signal': 'SIGKILL'}),
    (130, {'exit_status': 130, 'signal': 'SIGINT'})])
def test_died_fields_from_python_or_shell_return_codes(rc, fields):
    assert runevents.died_fields(rc) == fields


def test_the_events_cli_appends(tmp_path):
    path = str(tmp_path / 'events.json')
    assert runevents.main([path, 'controller', 'died', '100.25', 'exit_status=137']) == 0
    assert runevents.main([path, 'controller', 'restarted', '101.5', 'attempt=1']) == 0
    assert runevents.main([path]) == 2
    text = pathlib.Path(path).read_text()
    assert text.startswith('{"version": 1, "events": [\n  {"node": "controller"')
    assert [(e['event'], e['wall_time']) for e in json.loads(text)['events']] == [
        ('died', 100.25), ('restarted', 101.5)]


# ------------------------------------------------------------------- the status
def test_the_status_round_trip(tmp_path):
    path = str(tmp_path / 'plant_sim.status.json')
    assert runevents.read_status(path) is None
    assert runevents.progress_text(None) == 'starting (waiting for the graph)'
    runevents.write_status(path, 1.234, 10.0, 124)
    s = runevents.read_status(path)
    assert s == {'t': 1.234, 'total': 10.0, 'step': 124, 'text': 'progress t=1.23/10 s'}
    runevents.write_status(path, 3.0, None, 301)
    assert runevents.read_status(path)['text'] == 'progress t=3.00 s'
    assert os.listdir(tmp_path) == ['plant_sim.status.json']   # no temporary left
    pathlib.Path(path).write_text('{"t": 1')   # half a file is no status
    assert runevents.read_status(path) is None


# --------------------------------------------------------------- generated files
def test_compose_yaml_is_generated_from_the_plan():
    """docker/compose.yaml is `python -m ndsmc_core.runplan --compose docker/compose.yaml`."""
    assert (ROOT / 'docker' / 'compose.yaml').read_text() == runplan.compose_text()
    p = runplan.compose_plan()
    text = runplan.compose_text()
    for node in ('recorder', 'controller', 'neural_observer', 'plant_sim'):
        for arg in p.command(node):
            assert arg in text, (node, arg)


@pytest.mark.parametrize('doc', ['README.md', 'docs/nodes.md'])
def test_the_docs_option_tables_are_generated_from_the_options(doc):
    """As `configgen --docs` does for parameters: the table between the markers."""
    text = (ROOT / doc).read_text()
    start = text.index(runoptions.OPTIONS_BEGIN) + len(runoptions.OPTIONS_BEGIN)
    table = text[start:text.index(runoptions.OPTIONS_END)].strip('\n') + '\n'
    assert table == runoptions.options_table()
    for o in runoptions.OPTIONS:
        assert f'| `{o.flag}' in table, o.flag


def test_update_docs_rewrites_only_the_table(tmp_path):
    doc = tmp_path / 'doc.md'
    doc.write_text(f'before\n{runoptions.OPTIONS_BEGIN}\nold\n{runoptions.OPTIONS_END}\nafter\n')
    assert runoptions.update_docs(doc)
    assert doc.read_text() == (f'before\n{runoptions.OPTIONS_BEGIN}\n\n'
                               f'{runoptions.options_table()}\n{runoptions.OPTIONS_END}\nafter\n')
    assert not runoptions.update_docs(doc)


def test_the_cli_prints_the_usage_and_refuses_what_it_does_not_know(capsys):
    assert runplan.main(['--help']) == 0
    assert capsys.readouterr().out == runoptions.usage()
    assert runplan.main(['--compse', 'x']) == 2
    assert runplan.main(['plan', '--mode', 'pid']) == 2
    assert "run_loop: --mode must be smc, dsmc or dsmc_ltro, not 'pid'" in capsys.readouterr().err
