"""ndsmc-sim: files written, exit 2 on bad parameters with nothing written, --mode all."""

import csv
import json
import pathlib
import shutil
import subprocess

import numpy as np
import pytest

from ndsmc_core import cli, loop, metrics, params

ROOT = pathlib.Path(__file__).resolve().parent.parent

pytestmark = [pytest.mark.smoke]      # in the image too: the installed commands


def read_csv(path):
    with open(path, newline='') as fh:
        rows = list(csv.reader(fh))
    header, data = rows[0], np.array(rows[1:], dtype=float)
    return {h: data[:, i] for i, h in enumerate(header)}


def test_writes_metrics_and_exact_samples(tmp_path, capsys):
    out = tmp_path / 'run'
    assert cli.main(['--mode', 'dsmc', '--duration', '2', '--out', str(out)]) == 0
    line = capsys.readouterr().out.strip()
    assert line.startswith('ndsmc-sim dsmc: y_tail_max=') and '\n' not in line
    m = json.loads((out / 'metrics.json').read_text())
    assert tuple(m) == metrics.KEYS and m['mode'] == 'dsmc' and m['duration_s'] == 2.0
    s = read_csv(out / 'samples.csv')
    assert tuple(s) == loop.columns_for('dsmc')
    ref = loop.build(*cli.load_all([])).run(2.0)
    for k in ref:
        np.testing.assert_array_equal(s[k], ref[k])   # full precision round trip
    gains = metrics.surface_gains(params.ControllerParams(mode='dsmc'))
    assert metrics.compute_metrics(s, 'dsmc', duration=2.0, gains=gains) == m
    assert m['s1_true_tail_max'] is not None and m['s2_true_tail_max'] is not None
    assert not [p for p in out.iterdir() if p.name.startswith('.')]


def test_mode_all_writes_three_and_a_table(tmp_path, capsys):
    assert cli.main(['--mode', 'all', '--duration', '1', '--out', str(tmp_path)]) == 0
    text = capsys.readouterr().out
    for mode in params.MODES:
        assert (tmp_path / mode / 'metrics.json').is_file()
        assert (tmp_path / mode / 'samples.csv').is_file()
        assert f'ndsmc-sim {mode}:' in text
    assert 'metric' in text and 'v_tail_tv smc/dsmc' in text
    assert 'X1hat0' in (tmp_path / 'dsmc_ltro' / 'samples.csv').read_text().splitlines()[0]


@pytest.mark.parametrize('yaml_text,name', [
    ('controller:\n  ros__parameters:\n    dsmc:\n      k: [10.0, -1.0, 0.1]\n', 'dsmc.k'),
    ('/**:\n  ros__parameters:\n    a1: -5.0\n', 'a1'),
    ('neural_observer:\n  ros__parameters:\n    law: gradient\n', 'law'),
    ('plant_sim:\n  ros__parameters:\n    x0: [1.0]\n', 'x0'),
    ('/**:\n  ros__parameters:\n    dt: 0.0\n', 'dt'),
])
def test_bad_parameter_exits_2_and_writes_nothing(tmp_path, capsys, yaml_text, name):
    bad = tmp_path / 'bad.yaml'
    bad.write_text(yaml_text)
    out = tmp_path / 'out'
    assert cli.main(['--mode', 'all', '--params', str(ROOT / 'config' / 'common.yaml'),
                     str(bad), '--out', str(out)]) == 2
    err = capsys.readouterr().err
    assert f"'{name}'" in err and str(bad) in err
    assert not out.exists()


@pytest.mark.parametrize('duration', ['-1', '0'])
def test_bad_duration_exits_2(tmp_path, capsys, duration):
    # 0 is "until stopped" for the graph's plant_sim only; an offline run needs a length
    assert cli.main(['--duration', duration, '--out', str(tmp_path / 'o')]) == 2
    assert "'duration'" in capsys.readouterr().err
    assert not (tmp_path / 'o').exists()


def test_divergence_exits_1_and_writes_nothing(tmp_path, capsys):
    bad = tmp_path / 'wild.yaml'
    bad.write_text('neural_observer:\n  ros__parameters:\n    eta: 1000.0\n    rho: 0.0\n')
    out = tmp_path / 'out'
    assert cli.main(['--mode', 'dsmc', '--params', str(bad), '--out', str(out)]) == 1
    assert 'nothing written' in capsys.readouterr().err
    assert not out.exists()


def test_installed_entry_point(tmp_path):
    assert shutil.which('ndsmc-sim'), 'ndsmc-sim not on PATH: source scripts/env.sh'
    bad = tmp_path / 'bad.yaml'
    bad.write_text('controller:\n  ros__parameters:\n    h1: .nan\n')
    r = subprocess.run(['ndsmc-sim', '--params', str(bad), '--out', str(tmp_path / 'o')],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "'h1'" in r.stderr
    r = subprocess.run(['ndsmc-sim', '--mode', 'smc', '--duration', '1', '--out',
                        str(tmp_path / 'ok')], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / 'ok' / 'metrics.json').is_file()


def test_closed_pipe_ends_the_command_quietly(tmp_path):
    # `ndsmc-sim ... | head -1`: the reader goes away; no traceback on stderr.
    res = subprocess.run(f'ndsmc-sim --mode all --out {tmp_path} | head -1', shell=True,
                         capture_output=True, text=True, timeout=120)
    assert res.stdout.startswith('ndsmc-sim smc:'), res.stdout
    assert 'Traceback' not in res.stderr, res.stderr
