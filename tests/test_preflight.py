"""The pre-flight check (ndsmc_core.preflight), ROS-free: it refuses what the nodes refuse,
with their messages, and passes what they accept."""

import shutil
import subprocess
import sys

import pytest
import yaml

from ndsmc_core import params, preflight

import graph_util

CONFIG = graph_util.CONFIG


def node_args(node, *over, files=None):
    files = files or [CONFIG / 'common.yaml', CONFIG / f'{node}.yaml']
    args = []
    for f in files:
        args += ['--params-file', str(f)]
    for o in over:
        args += ['-p', o]
    return preflight.parse_node_args(node, args)


def refusal(node, *over, files=None):
    with pytest.raises(preflight.PreflightError) as exc:
        preflight.check_node(node_args(node, *over, files=files))
    return str(exc.value)


@pytest.mark.parametrize('node', ['plant_sim', 'neural_observer', 'controller'])
def test_the_shipped_config_passes(node):
    assert preflight.check_node(node_args(node)) == []


@pytest.mark.parametrize('argv', [
    ['--timing', 'lockstep', '--duration', '0', '--no-record', '--mode', 'dsmc_ltro'],
    ['--dt', '0.001', '--manual-lifecycle', '--param', 'recorder:rotate_s:=60.0'],
    ['--no-sim', '--mode', 'smc']])
def test_what_run_loop_passes_passes(argv, tmp_path):
    """Every node's arguments as run_loop's plan starts them (ndsmc_core.runplan) pass."""
    from ndsmc_core import runplan
    o = runplan.parse(argv + ['--params-dir', str(CONFIG)], root=str(graph_util.ROOT))
    plan = runplan.Plan(o, run_dt=o.dt or runplan.common_dt(o.params_dir))
    overrides = tmp_path / 'overrides.yaml'
    if plan.overrides:
        assert preflight.main(['--write-overrides', str(overrides), *plan.overrides]) == 0
    for node in plan.nodes:
        args = plan.ros_args(node, str(overrides))
        assert args[0] == '--ros-args'
        assert preflight.check_node(preflight.parse_node_args(node, args[1:])) == [], node


@pytest.mark.parametrize('text,value', [
    ('3', 3), ('-3.0', -3.0), ('1e3', 1000.0), ('true', True), ('False', False),
    ('[1.0, 2.0]', [1.0, 2.0]), ('[1, 2]', [1, 2]), ("['a','b']", ['a', 'b']),
    ('hold', 'hold'), ("''", ''), ('nan', float('nan'))])
def test_values_are_typed_as_rcl_types_them(text, value):
    got = preflight.parse_value(text)
    if value != value:
        assert got != got
    else:
        assert got == value and type(got) is type(value)


def test_a_bad_value_is_refused_with_origin_value_and_rule():
    msg = refusal('controller', 'controller:h1:=-3.0')
    assert msg == ("command line (-p h1:=...): parameter 'h1' = -3.0 is refused: not "
                   'positive (rule: finite and > 0)')


def test_an_integer_for_a_double_is_refused_as_rclpy_refuses_it():
    assert refusal('controller', 'controller:h1:=3').endswith(
        "parameter 'h1' = 3 is refused: not a double (write numbers with a decimal point, "
        'e.g. 2.0)')


def test_an_unknown_name_for_the_node_is_refused_and_one_for_every_node_warned():
    msg = refusal('controller', 'controller:etaa:=2.0')
    assert "parameter 'etaa' is refused: unknown parameter of controller (known: " in msg
    warnings = preflight.check_node(node_args('controller', 'etaa:=2.0'))
    assert len(warnings) == 1 and "'etaa' (for every node)" in warnings[0]


def test_an_override_for_another_node_is_not_this_nodes():
    assert preflight.check_node(node_args('controller', 'neural_observer:eta:=-1.0')) == []
    assert 'eta' in refusal('neural_observer', 'neural_observer:eta:=-1.0')


def test_one_parser_of_the_parameter_arguments_for_the_preflight_and_the_nodes():
    argv = ['controller', '--ros-args', '--params-file', 'a.yaml', '-p', 'h1:=3.0',
            '-p', 'controller:h2:=0.25', '--param', '/plant_sim:duration:=0.0',
            '-p', '/**:dt:=0.005', '--params-file', 'b.yaml', '-p', 'no_value']
    files, overrides = preflight.parse_ros_args(argv)
    assert files == ['a.yaml', 'b.yaml']
    assert overrides == [('', 'h1', '3.0'), ('controller', 'h2', '0.25'),
                         ('plant_sim', 'duration', '0.0'), ('**', 'dt', '0.005')]
    assert [preflight.applies_to(t, 'controller') for t, _n, _v in overrides] == [
        True, True, False, True]
    got = preflight.parse_node_args('controller', argv)
    assert got.files == files
    assert got.overrides == [('h1', 3.0, False), ('h2', 0.25, True), ('dt', 0.005, False)]


def test_core_cross_rules_and_lengths():
    assert 'wrong length 2, expected 3' in refusal('controller', 'controller:dsmc.k:=[1.0,2.0]')
    assert "'mode' = 'pid'" in refusal('controller', 'controller:mode:=pid')
    assert "'a1'" in refusal('controller', 'a1:=-1.0')
    assert "'x0'" in refusal('plant_sim', 'plant_sim:x0:=[1.0]')


def test_a_bad_value_in_a_params_file_names_the_file(tmp_path):
    shutil.copy(CONFIG / 'common.yaml', tmp_path / 'common.yaml')
    import re
    text = (CONFIG / 'neural_observer.yaml').read_text()
    bad, n = re.subn(r'(?m)^(\s+eta:) [0-9.]+$', r'\1 -2.0', text)
    assert n == 1, 'the shipped file sets eta once'
    (tmp_path / 'neural_observer.yaml').write_text(bad)
    files = [tmp_path / 'common.yaml', tmp_path / 'neural_observer.yaml']
    msg = refusal('neural_observer', files=files)
    assert msg.startswith(f"{tmp_path / 'neural_observer.yaml'}: parameter 'eta' = -2.0")


def test_plant_duration_zero_means_run_until_stopped():
    assert preflight.check_node(node_args('plant_sim', 'plant_sim:duration:=0.0')) == []
    assert "'duration'" in refusal('plant_sim', 'plant_sim:duration:=-1.0')


def test_cli_exits_2_with_one_line_per_refused_node():
    cmd = [sys.executable, '-m', 'ndsmc_core.preflight',
           '--node', 'controller', '--ros-args', '--params-file', str(CONFIG / 'common.yaml'),
           '--params-file', str(CONFIG / 'controller.yaml'), '-p', 'controller:h1:=-3.0',
           '--node', 'neural_observer', '--ros-args', '--params-file',
           str(CONFIG / 'common.yaml'), '--params-file', str(CONFIG / 'neural_observer.yaml')]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=60)
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert lines == ["preflight: controller: invalid parameters: command line (-p h1:=...): "
                     "parameter 'h1' = -3.0 is refused: not positive (rule: finite and > 0)"]
    ok = subprocess.run(cmd[:cmd.index('-p')] + cmd[cmd.index('-p') + 2:],
                        capture_output=True, text=True, timeout=60)
    assert ok.returncode == 0, ok.stderr


def test_the_recorder_is_checked_like_the_other_nodes(tmp_path):
    ok = preflight.parse_node_args('recorder', ['-p', f'output:={tmp_path / "bag"}',
                                                '-p', 'rotate_s:=0.0', '-p', 'depth:=10'])
    assert preflight.check_node(ok) == []
    bad = preflight.parse_node_args('recorder', ['-p', 'rotate_s:=-1.0'])
    with pytest.raises(preflight.PreflightError, match="'rotate_s' = -1.0 is refused: "
                                                       'negative'):
        preflight.check_node(bad)
    typo = preflight.parse_node_args('recorder', ['-p', 'recorder:depht:=10'])
    with pytest.raises(preflight.PreflightError, match='unknown parameter of recorder'):
        preflight.check_node(typo)


def test_qos_overrides_are_refused_by_name_as_the_nodes_refuse_them():
    msg = refusal('controller', 'controller:qos_overrides./plant/state.subscription.depth:=5')
    assert "parameter 'qos_overrides./plant/state.subscription.depth' is refused: " \
        'qos_overrides (QosOverridingOptions) are not supported' in msg
    assert 'qos_depth' in msg


def test_overrides_document_is_a_parameters_file_of_the_overrides(tmp_path):
    text = preflight.overrides_document(['controller:h1:=3', 'controller:h1:=3.5',
                                         'h2:=0.4', '/neural_observer:eta:=1.5',
                                         "controller:schedule:=['2.0: mode=smc']"])
    assert yaml.safe_load(text) == {
        'controller': {'ros__parameters': {'h1': 3.5, 'schedule': ['2.0: mode=smc']}},
        '/**': {'ros__parameters': {'h2': 0.4}},
        'neural_observer': {'ros__parameters': {'eta': 1.5}}}
    # what the nodes read from it is what the overrides set (the core's file loader)
    f = tmp_path / 'overrides.yaml'
    f.write_text(text)
    assert params.load([str(f)], 'controller')['h1'] == 3.5
    with pytest.raises(preflight.PreflightError, match="'controller:h1' is not"):
        preflight.overrides_document(['controller:h1'])
    out = tmp_path / 'cli.yaml'
    assert preflight.main(['--write-overrides', str(out), 'controller:h1:=3.0']) == 0
    assert yaml.safe_load(out.read_text())['controller']['ros__parameters'] == {'h1': 3.0}
    assert preflight.main(['--write-overrides', str(out), 'nonsense']) == 2
