"""ndsmc-sweep: grids and draws, the outputs, bad input, engines, a dask cluster."""

import csv
import json
import math
import pathlib

import pytest

from ndsmc_analysis import sweep
from ndsmc_core import batch, params

PAPER = pathlib.Path(__file__).resolve().parent.parent / 'config' / 'variants' / 'paper.yaml'


def _rows(out):
    with open(out / 'runs.csv', newline='') as fh:
        return list(csv.DictReader(fh))


def _summary(out):
    return json.loads((out / 'summary.json').read_text())


@pytest.fixture(scope='module')
def x0_sweep(tmp_path_factory):
    out = tmp_path_factory.mktemp('sweep')
    # without the ghat'' bound, so that some runs diverge (the paper observer, issue 9)
    rc = sweep.main(['--mode', 'dsmc', '--params', str(PAPER), '--x0-grid', '-2.5:2.5:5',
                     '--grid', 'ghat_ddot_max=0',
                     '--duration', '6', '--out', str(out)])
    assert rc == 0
    return out


def test_runs_csv_has_one_row_per_x0_and_every_metric(x0_sweep):
    rows = _rows(x0_sweep)
    assert len(rows) == 25
    cols = list(rows[0])
    for c in ('run', 'mode', 'status', 'x0_1', 'x0_2', 'model') + batch.METRIC_KEYS:
        assert c in cols, c
    pts = {(float(r['x0_1']), float(r['x0_2'])) for r in rows}
    assert pts == {(a, b) for a in (-2.5, -1.25, 0.0, 1.25, 2.5)
                   for b in (-2.5, -1.25, 0.0, 1.25, 2.5)}


def test_diverging_runs_are_recorded_not_fatal(x0_sweep):
    rows = _rows(x0_sweep)
    div = [r for r in rows if r['status'] == 'diverged']
    # x0 = [2.5, -2.5] diverges under the neural DSMC (paper observer, no ghat'' bound)
    assert any(float(r['x0_1']) == 2.5 and float(r['x0_2']) == -2.5 for r in div)
    for r in div:
        assert r['y_tail_max'] == '' and float(r['diverged_t']) >= 0.0
    for r in rows:
        if r['status'] == 'converged':
            assert float(r['y_tail_max']) <= 0.01
        if r['status'] == 'not_converged':
            assert float(r['y_tail_max']) > 0.01


def test_summary_counts_match_the_rows(x0_sweep):
    s = _summary(x0_sweep)['modes']['dsmc']
    rows = _rows(x0_sweep)
    assert s['runs'] == 25
    assert s['converged'] == sum(r['status'] == 'converged' for r in rows)
    assert s['diverged'] == sum(r['status'] == 'diverged' for r in rows)
    assert s['converged_share'] == pytest.approx(s['converged'] / 25)
    assert s['wall_s'] > 0
    ys = sorted(float(r['y_tail_max']) for r in rows if r['status'] != 'diverged')
    assert s['quantiles']['y_tail_max']['p0'] == pytest.approx(ys[0])
    assert s['quantiles']['y_tail_max']['p100'] == pytest.approx(ys[-1])


def test_figures_are_written(x0_sweep):
    for name in ('convergence_dsmc.png', 'hist_y_tail.png', 'hist_chattering.png'):
        p = x0_sweep / name
        assert p.is_file() and p.stat().st_size > 1000, name


def test_scalar_engine_gives_the_same_rows(tmp_path, x0_sweep):
    rc = sweep.main(['--mode', 'dsmc', '--params', str(PAPER), '--x0-grid', '-2.5:2.5:5',
                     '--grid', 'ghat_ddot_max=0',
                     '--duration', '6', '--engine', 'scalar', '--no-figures',
                     '--out', str(tmp_path)])
    assert rc == 0
    a, b = _rows(x0_sweep), _rows(tmp_path)
    assert [r['status'] for r in a] == [r['status'] for r in b]
    for ra, rb in zip(a, b):
        assert ra['diverged_t'] == rb['diverged_t'] or math.isclose(
            float(ra['diverged_t']), float(rb['diverged_t']))
        for k in batch.METRIC_KEYS:
            if ra[k] == '':
                assert rb[k] == ''
            else:
                assert float(ra[k]) == pytest.approx(float(rb[k]), rel=1e-9, abs=1e-12), k


def test_grid_of_two_gains_and_plant_models_with_heatmap(tmp_path):
    rc = sweep.main(['--mode', 'smc,dsmc_ltro', '--grid', 'h1=1,2', '--grid',
                     'controller.h2=0.25:0.5:2', '--grid', 'model=improved,original',
                     '--duration', '2', '--out', str(tmp_path)])
    assert rc == 0
    rows = _rows(tmp_path)
    assert len(rows) == 2 * 2 * 2 * 2
    assert {r['controller.h1'] for r in rows} == {'1.0', '2.0'}
    assert {r['controller.h2'] for r in rows} == {'0.25', '0.5'}
    assert {r['model'] for r in rows} == {'improved', 'original'}
    assert (tmp_path / 'heatmap_controller.h1__controller.h2_smc.png').is_file()


def test_random_draws_are_seeded(tmp_path):
    args = ['--mode', 'dsmc', '--random', 'x0=uniform:-1:1', '--random',
            'eta=loguniform:0.5:4', '--samples', '6', '--seed', '3', '--duration', '1',
            '--no-figures']
    assert sweep.main(args + ['--out', str(tmp_path / 'a')]) == 0
    assert sweep.main(args + ['--out', str(tmp_path / 'b')]) == 0
    a, b = _rows(tmp_path / 'a'), _rows(tmp_path / 'b')
    assert len(a) == 6
    assert [(r['x0_1'], r['neural_observer.eta']) for r in a] == \
        [(r['x0_1'], r['neural_observer.eta']) for r in b]
    etas = [float(r['neural_observer.eta']) for r in a]
    assert all(0.5 <= e <= 4 for e in etas) and len(set(etas)) == 6


def test_spec_file(tmp_path):
    spec = tmp_path / 'sweep.yaml'
    spec.write_text("modes: [smc]\nduration: 1\ngrid:\n  x0: [[0.5, 0.5], [1.0, -1.0]]\n"
                    "  plant_sim.matched: [true, false]\n")
    assert sweep.main(['--spec', str(spec), '--no-figures', '--out', str(tmp_path / 'o')]) == 0
    rows = _rows(tmp_path / 'o')
    assert len(rows) == 4 and {r['matched'] for r in rows} == {'true', 'false'}


@pytest.mark.parametrize('argv,needle', [
    (['--x0-grid', '1:2'], 'LO:HI:N'),
    (['--x0-grid', '2:1:3'], 'LO <= HI'),
    (['--x0-grid', 'a:1:3'], 'not a number'),
    (['--mode', 'pid'], "'pid' is not one of"),
    (['--grid', 'nosuch=1,2'], "unknown parameter 'nosuch'"),
    (['--grid', 'controller.eta=1'], "controller has no parameter 'eta'"),
    (['--grid', 'h1=-1'], "parameter 'h1' = -1.0 is refused"),
    (['--grid', 'h1'], 'NAME=VALUES'),
    (['--random', 'eta=normal:0:1'], 'expected uniform:LO:HI'),
    (['--random', 'eta=loguniform:0:1'], 'LO > 0'),
    (['--duration', '-3'], "'duration'"),
    (['--params', '/nonexistent.yaml'], 'cannot read parameter file'),
    (['--converged-y', '0'], '--converged-y'),
])
def test_bad_input_exits_2_naming_it(tmp_path, capsys, argv, needle):
    out = tmp_path / 'o'
    assert sweep.main(argv + ['--out', str(out)]) == 2
    err = capsys.readouterr().err
    assert needle in err, err
    assert not out.exists()


def test_bad_spec_file(tmp_path, capsys):
    spec = tmp_path / 's.yaml'
    spec.write_text('modes: [dsmc]\ngrdi: {h1: [1]}\n')
    assert sweep.main(['--spec', str(spec), '--out', str(tmp_path / 'o')]) == 2
    assert "unknown keys ['grdi']" in capsys.readouterr().err


def test_progress_bar_only_when_asked_or_a_tty(tmp_path, capsys):
    base = ['--mode', 'smc', '--x0-grid', '0:1:2', '--duration', '0.5', '--no-figures']
    assert sweep.main(base + ['--out', str(tmp_path / 'a')]) == 0
    assert '[' not in capsys.readouterr().err       # pytest's stderr is not a tty
    assert sweep.main(base + ['--progress', 'always', '--out', str(tmp_path / 'b')]) == 0
    assert '4/4 runs' in capsys.readouterr().err


def test_dask_local_cluster_gives_the_same_results(tmp_path):
    distributed = pytest.importorskip('distributed')
    base = ['--mode', 'dsmc', '--x0-grid', '-2.5:2.5:4', '--duration', '2', '--chunk', '5',
            '--no-figures']
    assert sweep.main(base + ['--out', str(tmp_path / 'local')]) == 0
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                                  dashboard_address=None) as cluster:
        assert sweep.main(base + ['--scheduler', cluster.scheduler_address,
                                  '--out', str(tmp_path / 'dask')]) == 0
    a, b = _rows(tmp_path / 'local'), _rows(tmp_path / 'dask')
    assert a == b
    s = _summary(tmp_path / 'dask')
    assert s['meta']['scheduler'] and s['modes']['dsmc']['runs'] == 16


def test_resolve_name():
    assert sweep.resolve_name('x0')[0] == 'plant_sim'
    assert sweep.resolve_name('controller.dsmc.k')[1].name == 'dsmc.k'
    assert sweep.resolve_name('eta')[0] == 'neural_observer'
    assert params.MODES
