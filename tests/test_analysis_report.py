"""ndsmc-analyze on bags of known content: every figure and metric, with the values the
bag implies.

The bags are written by ``tests/synth.py`` from the offline closed loop's samples
(``ndsmc_core.loop``), topic by topic and stamp by stamp as the graph publishes them,
with a known wall-clock model, so the expected metrics are ``compute_metrics`` of those
samples and that timing.
"""

from __future__ import annotations

import json
import re
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from ndsmc_analysis import analyze

import synth
from ndsmc_analysis.figures import PAPER_FIGURE_MAP, figures_for
from ndsmc_analysis.signals import read_run
from ndsmc_core import loop, metrics, params, topics

MODES = params.MODES
DT = 0.01
STEP_TOPICS = 7  # state, uncertainty, estimate, weights, command, internals, timing


@pytest.fixture(scope='module')
def samples():
    """10 s offline runs, paper defaults, per mode."""
    out = {}
    for mode in MODES:
        closed = loop.build(controller=params.ControllerParams(mode=mode))
        out[mode] = closed.run(10.0)
    return out


def _expected_metrics(bag: synth.SynthBag, n_topics: int):
    timing = None
    if bag.timing is not None:
        timing = dict(bag.timing, dt=DT)
    n = bag.signals['t'].size
    return metrics.compute_metrics(bag.signals, bag.mode, timing=timing,
                                   messages_expected=n * n_topics,
                                   messages_recorded=n * n_topics,
                                   gains=metrics.surface_gains(
                                       params.ControllerParams(mode=bag.mode)))


@pytest.mark.parametrize('mode', MODES)
def test_every_figure_and_metric_with_the_values_the_bag_implies(tmp_path, samples, mode):
    model = synth.TimingModel(misses=(120, 480), seed=3)
    bag = synth.write_bag(tmp_path / f'run_{mode}', samples[mode], mode, timing_model=model)
    assert analyze.main([str(bag.path), '-q']) == 0

    got = json.loads((bag.path / 'metrics.json').read_text())
    assert list(got) == list(metrics.KEYS) + ['messages_rejected']
    assert got.pop('messages_rejected') == {}
    assert got == _expected_metrics(bag, STEP_TOPICS)
    # Independent of compute_metrics: what was put into the bag.
    s = samples[mode]
    tail = s['t'] >= 5.0
    assert got['y_tail_max'] == float(np.max(np.abs(s['x1'][tail])))
    assert got['v_max_abs'] == float(np.max(np.abs(s['v'])))
    assert got['samples'] == 1000
    assert got['deadline_misses'] == 2
    lat = (bag.timing['command_arrival_wall'] - bag.timing['state_pub_wall'])[
        bag.timing['command_arrival_wall'] >= 0] * 1e3
    assert got['loop_latency_ms_max'] == pytest.approx(lat.max(), rel=1e-9)
    assert got['messages_expected'] == got['messages_recorded'] == 7000
    assert all(v is not None for k, v in got.items()), 'a simulator bag gives every metric'

    figs = bag.path / 'figures'
    expected = {spec.filename(mode) for spec in figures_for(mode)}
    assert {p.name for p in figs.glob('*.png')} == expected
    for name in expected:
        assert (figs / name).read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    # The paper figure numbers of this mode are all there.
    numbers = {n for n, (m, _) in PAPER_FIGURE_MAP.items() if m in (None, mode)}
    assert {int(re.match(r'fig(\d+)_', p.name).group(1)) for p in figs.glob('fig*.png')} == numbers

    report = (bag.path / 'report.md').read_text()
    for key in metrics.KEYS:
        assert f'`{key}`' in report
    for name in expected:
        assert f'](figures/{name})' in report

    header = (bag.path / 'signals.csv').read_text().split('\n', 1)[0].split(',')
    data = np.genfromtxt(bag.path / 'signals.csv', delimiter=',', skip_header=1)  # '' = NaN
    for col in loop.columns_for(mode):
        np.testing.assert_array_equal(data[:, header.index(col)], s[col], err_msg=col)
    # the latency of every step, from what the bag's /plant/timing says
    arr, pub = bag.timing['command_arrival_wall'], bag.timing['state_pub_wall']
    np.testing.assert_allclose(data[:, header.index('loop_latency_ms')],
                               np.where(arr >= 0, (arr - pub) * 1e3, np.nan), rtol=1e-12)
    layout = ET.parse(bag.path / 'plotjuggler_layout.xml').getroot()
    assert layout.find('./previouslyLoaded_Datafiles/fileInfo').get('filename') == 'signals.csv'
    curves = [c.get('name') for c in layout.iter('curve')]
    assert 'x1' in curves and set(curves) <= set(header)
    # The Foxglove layout: the same panes, each curve the message path of its field in
    # the bag's layouts, and the panel tree holding every panel once.
    fox = json.loads((bag.path / 'foxglove_layout.json').read_text())
    paths = {p['label']: p['value'] for cfg in fox['configById'].values() for p in cfg['paths']}
    # (the latency is a difference of two /plant/timing fields: in the CSV only)
    assert set(paths) == set(curves) - {'loop_latency_ms'} and 'loop_latency_ms' in curves
    layouts = {name: td.layout for name, td in read_run(bag.path).topics.items()}
    for label, path in paths.items():
        topic, index = re.fullmatch(r'(/[\w/]+)\.data\[(\d+)\]', path).groups()
        assert layouts[topic].fields[int(index)] == label, path

    def leaves(node):
        return [node] if isinstance(node, str) else leaves(node['first']) + leaves(
            node['second'])
    assert sorted(leaves(fox['layout'])) == sorted(fox['configById'])
    assert 'foxglove_layout.json' in report


def test_the_latency_figure_draws_each_step_and_marks_those_without_their_command(
        tmp_path, samples):
    from ndsmc_analysis.figures import timing
    model = synth.TimingModel(misses=(120, 480), lost=np.arange(300, 310), seed=3)
    bag = synth.write_bag(tmp_path / 'lat', samples['dsmc'], 'dsmc', timing_model=model)
    run = read_run(bag.path)
    arr = bag.timing['command_arrival_wall']
    assert (arr < 0).sum() == 12              # 2 late + 10 lost: none of their own
    fig = timing.loop_latency(run, None, {'loop_latency_ms_p99': 3.0, 'deadline_misses': 12})
    lines = {str(ln.get_label()): ln for ln in fig.axes[0].get_lines()}
    drawn = lines['state published -> command in']
    np.testing.assert_allclose(np.asarray(drawn.get_ydata()),
                               ((arr - bag.timing['state_pub_wall']) * 1e3)[arr >= 0],
                               rtol=1e-12)
    np.testing.assert_array_equal(np.asarray(lines['12 step(s) without their own command']
                                             .get_xdata()), samples['dsmc']['t'][arr < 0])
    assert 'deadline misses 12' in fig.axes[0].texts[0].get_text()


def test_figure_registry_covers_figs_2_to_22():
    assert sorted(PAPER_FIGURE_MAP) == list(range(2, 23))
    for mode in MODES:
        names = [spec.filename(mode) for spec in figures_for(mode)]
        assert len(names) == len(set(names))
    assert 'udot' not in {spec.key for spec in figures_for('smc')}
    assert 'ltro_error' in {spec.key for spec in figures_for('dsmc_ltro')}
    assert 'ltro_error' not in {spec.key for spec in figures_for('dsmc')}


def test_hardware_bag_gives_null_ghat_error_and_numbers_for_the_rest(tmp_path, samples):
    """No /plant/uncertainty and no /plant/timing: timing from the receive times."""
    s = samples['dsmc']
    bag = synth.write_bag(tmp_path / 'hw', s, 'dsmc', clock=False,
                          omit=(topics.UNCERTAINTY.topic, topics.PLANT_TIMING.topic))
    assert analyze.main([str(bag.path), '-q']) == 0
    got = json.loads((bag.path / 'metrics.json').read_text())
    assert list(got) == list(metrics.KEYS) + ['messages_rejected']
    assert got.pop('messages_rejected') == {}
    assert got['ghat_err_tail_rms'] is None
    # no ground truth on hardware: the true-surface metrics cannot be computed either
    assert [k for k, v in got.items() if v is None] == [
        's1_true_tail_max', 's2_true_tail_max', 'ghat_err_tail_rms']
    # Latency from the log times of state and command with equal stamps.
    lat_ms = (bag.log_ns[topics.COMMAND.topic] - bag.log_ns[topics.STATE.topic]) * 1e-6
    assert got['loop_latency_ms_max'] == pytest.approx(lat_ms.max(), rel=1e-6)
    assert got['loop_latency_ms_p50'] == pytest.approx(np.percentile(lat_ms, 50), rel=1e-6)
    assert got['messages_expected'] == got['messages_recorded'] == 5 * 1000
    hw = {k: v for k, v in s.items() if k not in ('g1', 'g2')}
    want = metrics.compute_metrics(hw, 'dsmc')
    for key in ('y_tail_max', 'y_iae', 's1_tail_max', 's2_tail_max', 'reach_time_s1',
                'reach_time_s2', 'v_tail_tv', 'u_tail_tv', 'v_max_abs', 'obs_err_tail_max'):
        assert got[key] == want[key], key
    report = (bag.path / 'report.md').read_text()
    assert 'receive times' in report
    csv = np.genfromtxt(bag.path / 'signals.csv', delimiter=',', names=True)
    np.testing.assert_allclose(csv['loop_latency_ms'], lat_ms, rtol=1e-9)
    assert (bag.path / 'figures' / 'fig03_uncertainty.png').exists()


def test_comparison_of_three_runs(tmp_path, samples):
    bags = [synth.write_bag(tmp_path / 'bags' / m, samples[m], m) for m in MODES]
    out = tmp_path / 'cmp'
    assert analyze.main([str(b.path) for b in bags] +
                        ['--out', str(out), '--figures', 'comparison', '-q']) == 0
    for b in bags:
        got = json.loads((out / b.path.name / 'metrics.json').read_text())
        assert got.pop('messages_rejected') == {}
        assert got == _expected_metrics(b, STEP_TOPICS)
        assert not (b.path / 'metrics.json').exists(), '--out leaves the bag alone'
    report = (out / 'report.md').read_text()
    rows = {line.split('|')[1].strip(' `'): line for line in report.splitlines()
            if line.startswith('| `')}
    for key in metrics.KEYS:
        assert key in rows
    for i, b in enumerate(bags):
        m = json.loads((out / b.path.name / 'metrics.json').read_text())
        cells = [c.strip() for c in rows['y_tail_max'].split('|')[2:-1]]
        assert float(cells[i]) == pytest.approx(m['y_tail_max'], rel=1e-5)
    for key in ('y', 'x2', 's1', 's2', 'v', 'udot', 'v_tail_tv'):
        assert (out / 'figures' / f'compare_{key}.png').exists()
        assert f'figures/compare_{key}.png' in report
    for b in bags:          # --figures comparison: none of a run's own
        assert not list((out / b.path.name).rglob('*.png'))
        assert 'Not drawn (`ndsmc-analyze --figures`' in (out / b.path.name / 'report.md'
                                                          ).read_text()
    table = json.loads((out / 'comparison_metrics.json').read_text())
    assert [r['run'] for r in table] == list(MODES)
    assert 'Chattering: SMC against DSMC' in report


def test_comparison_default_goes_next_to_the_first_bag(tmp_path, samples):
    bags = [synth.write_bag(tmp_path / m, samples[m], m) for m in ('smc', 'dsmc')]
    assert analyze.main([str(b.path) for b in bags] + ['--figures', 'none', '-q']) == 0
    for b in bags:
        assert (b.path / 'metrics.json').exists() and (b.path / 'report.md').exists()
        assert (b.path / 'signals.csv').exists()
    assert (tmp_path / 'comparison' / 'report.md').exists()
    assert (tmp_path / 'comparison' / 'comparison_metrics.csv').exists()
    assert not list(tmp_path.rglob('*.png'))             # --figures none
    assert 'Not drawn (`ndsmc-analyze --figures none`)' in (
        tmp_path / 'comparison' / 'report.md').read_text()
