"""Plant plug-ins: the contract, the built-in plants, and a plant from outside the repository.

The plug-in is a module written into a temporary directory that only PYTHONPATH names
(never imported from the repository), so it reaches the tools exactly as a user's
module does: ``model: "levitator:Levitator"``, or by the short name its (temporary)
distribution registers under the entry-point group ``ndsmc.plants``.
"""

import json
import math
import os
import pathlib
import subprocess
import sys

import numpy as np
import pytest

from ndsmc_core import batch, errors, loop, params, plant, plants

ROOT = pathlib.Path(__file__).resolve().parent.parent
CONFIG = [ROOT / 'config' / f'{n}.yaml'
          for n in ('common', 'plant_sim', 'neural_observer', 'controller')]

PLUGIN = '''
import numpy as np

from ndsmc_core.params import ParamSpec
from ndsmc_core.plants import Plant


class Levitator(Plant):
    """A magnetic levitator about its set gap, with a coil lag (numpy, floats and arrays)."""

    description = 'magnetic levitator about its set gap'
    params = (ParamSpec('stiffness', 'float', 2.0,
                        'Magnetic stiffness about the set gap [1/s^2].', 'finite and > 0',
                        positive=True),)

    def g(self, t, x1, x2):
        return (0.1 * np.tanh(x1) * np.cos(t),
                self.stiffness * x1 - 0.3 * x2 * np.abs(x2) + 0.4 * np.sin(3.0 * t))


class Breaks(Plant):
    """Raises from t = 0.5 s on (a plug-in's own failure, e.g. a table that ends)."""

    def g(self, t, x1, x2):
        if t >= 0.5:
            raise RuntimeError('lookup table ends at t = 0.5')
        return 0.0 * x1, 0.0 * x1


class NotAPlant:
    def g(self, t, x1, x2):
        return 0.0, 0.0


class NoG(Plant):
    pass


class NanPlant(Plant):
    def g(self, t, x1, x2):
        return float('nan'), 0.0
'''


@pytest.fixture(scope='module')
def plugin_dir(tmp_path_factory):
    """A directory with the plug-in module and a distribution that registers it."""
    d = tmp_path_factory.mktemp('plugin')
    (d / 'levitator.py').write_text(PLUGIN)
    dist = d / 'levitator_plants-0.1.dist-info'
    dist.mkdir()
    (dist / 'METADATA').write_text('Metadata-Version: 2.1\nName: levitator-plants\n'
                                   'Version: 0.1\n')
    (dist / 'entry_points.txt').write_text('[ndsmc.plants]\nlevitator = levitator:Levitator\n')
    sys.path.insert(0, str(d))
    yield d
    sys.path.remove(str(d))
    sys.modules.pop('levitator', None)


def _env(plugin_dir):
    return dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(plugin_dir)] + [p for p in os.environ.get('PYTHONPATH', '').split(os.pathsep)
                             if p]))


def _params_file(path, model, x0=(0.5, -0.5), own=''):
    path.write_text(f'plant_sim:\n  ros__parameters:\n    model: "{model}"\n'
                    f'    x0: [{x0[0]}, {x0[1]}]\n' + (f'    plant: {own}\n' if own else ''))
    return path


# ------------------------------------------------------------------------ the contract

def test_the_paper_models_are_plants_of_the_contract():
    assert plants.resolve('improved') is plants.DuffingHolmes
    assert plants.resolve('original') is plants.DuffingHolmesOriginal
    assert set(params.PAPER_MODELS) <= set(params.MODELS) == set(plants.BUILTIN)
    g1, g2 = plants.DuffingHolmes().g(0.3, 0.5, -0.2)
    assert g1 == 0.5 * math.sin(-0.2)
    assert g2 == 0.5 - 0.125 + 0.1 + 1.3 * math.cos(0.3)
    assert plants.DuffingHolmesOriginal().g(0.3, 0.5, -0.2)[0] == 0.0


@pytest.mark.parametrize('model, match', [
    ('nope', "unknown plant model 'nope'"),
    ('no_such_module:X', "cannot be loaded .ModuleNotFoundError"),
    ('levitator:Missing', 'cannot be loaded .AttributeError'),
    ('levitator:NotAPlant', 'not a subclass of ndsmc_core.plants.Plant'),
    ('levitator:NoG', r'does not define g\(self, t, x1, x2\)'),
    ('levitator:NanPlant', 'is not finite'),
])
def test_a_bad_model_is_refused_naming_the_file_and_what_was_expected(plugin_dir, model,
                                                                     match):
    with pytest.raises(params.ParameterError, match=match) as exc:
        params.plant_params({'model': model}, 'my_plant.yaml')
    msg = str(exc.value)
    assert 'my_plant.yaml' in msg and "'model'" in msg
    assert 'package.module:ClassName' in msg


def test_a_registered_short_name_resolves(plugin_dir):
    import levitator
    assert plants.resolve('levitator') is levitator.Levitator
    assert params.plant_params({'model': 'levitator'}, '<test>').model == 'levitator'


def test_a_plant_that_raises_stops_the_run_naming_the_plant_and_the_state(plugin_dir):
    cl = loop.build(params.CommonParams(), params.PlantParams(model='levitator:Breaks',
                                                              x0=(0.2, 1.0)),
                    params.ObserverParams(), params.ControllerParams(mode='dsmc'))
    with pytest.raises(errors.NonFiniteError) as exc:
        cl.run(5.0)
    assert isinstance(exc.value, plant.PlantFailed)
    msg = str(exc.value)
    assert "plant 'levitator:Breaks'" in msg and 'x1=' in msg and 'x2=' in msg
    assert 'RuntimeError: lookup table ends at t = 0.5' in msg


def test_a_diverging_plant_is_named_in_the_message():
    m = plant.PlantModel(params.PlantParams(model='van_der_pol'))
    with pytest.raises(errors.NonFiniteError, match="plant 'van_der_pol' at t=0.0"):
        m.step_floats(0.0, 1e200, 1e200, 0.0, 0.01)


# --------------------------------------------------------- the plant's own parameters

def test_a_plants_own_parameter_comes_from_the_yaml_and_changes_its_g(plugin_dir, tmp_path):
    pf = _params_file(tmp_path / 'p.yaml', 'levitator:Levitator', own='{stiffness: 1.5}')
    p = params.plant_params(params.load(pf, 'plant_sim'))
    assert p.model_params == (('stiffness', 1.5),)
    assert params.as_ros_values(p)['plant.stiffness'] == 1.5
    soft = plant.PlantModel(p).uncertainty(0.0, (0.4, 0.0))
    stiff = plant.PlantModel(params.PlantParams(model='levitator:Levitator'))
    assert stiff.plant.stiffness == 2.0          # the spec's default
    np.testing.assert_allclose(soft[1], 1.5 * 0.4 + 0.4 * np.sin(0.0))
    np.testing.assert_allclose(stiff.uncertainty(0.0, (0.4, 0.0))[1], 2.0 * 0.4)
    spec, = params.model_specs('levitator:Levitator')
    assert spec.name == 'plant.stiffness' and spec.read_only


@pytest.mark.parametrize('own, says', [
    ('{stiffness: -1.0}', "parameter 'plant.stiffness' = -1.0 is refused"),
    ('{stiffness: oops}', "parameter 'plant.stiffness' = 'oops' is refused"),
    ('{stifness: 1.0}', "parameter 'plant.stifness' = 1.0 is refused: unknown parameter of "
                        "plant 'levitator:Levitator' (rule: stiffness)"),
])
def test_a_bad_own_parameter_is_refused_naming_file_parameter_value_and_rule(
        plugin_dir, tmp_path, own, says):
    pf = _params_file(tmp_path / 'p.yaml', 'levitator:Levitator', own=own)
    with pytest.raises(params.ParameterError) as exc:
        params.plant_params(params.load(pf, 'plant_sim'))
    assert str(exc.value).startswith(str(pf)) and says in str(exc.value)


def test_a_plant_without_own_parameters_refuses_one(tmp_path):
    pf = _params_file(tmp_path / 'p.yaml', 'improved', own='{stiffness: 1.0}')
    with pytest.raises(params.ParameterError, match='has no parameters of its own'):
        params.plant_params(params.load(pf, 'plant_sim'))
    with pytest.raises(params.ParameterError, match='unknown parameter'):
        params.PlantParams(model_params={'stiffness': 1.0})


# ------------------------------------------------------------ the plug-in in every tool

@pytest.mark.parametrize('mode', params.MODES)
def test_a_plugin_runs_in_the_batch_engine_equal_to_the_scalar_loop(plugin_dir, mode):
    x0s = [(0.5, -0.5), (-1.0, 1.0), (0.0, 2.0)]
    pl = [params.PlantParams(model='levitator:Levitator', x0=x0) for x0 in x0s]
    # a member with its own value of the plant's parameter (an array in the batch)
    pl.append(params.PlantParams(model='levitator:Levitator', x0=(0.5, -0.5),
                                 model_params={'stiffness': 1.2}))
    # and a batch that mixes the plug-in with the paper's plant
    pl.append(params.PlantParams(model='improved', x0=(-1.0, 3.0)))
    n = len(pl)
    ctrl = params.ControllerParams(mode=mode)
    res = batch.simulate(batch.members(pl, [params.ObserverParams()] * n, [ctrl] * n), 2.0,
                         record=True)
    assert not res.diverged.any()
    for i, p in enumerate(pl):
        ref = loop.build(params.CommonParams(), p, params.ObserverParams(), ctrl).run(2.0)
        for c in ('x1', 'x2', 'g1', 'g2', 'x1hat', 'v'):
            np.testing.assert_allclose(res.signals[c][i], ref[c], rtol=1e-9, atol=1e-9,
                                       err_msg=f'member {i} {c}')


def test_a_plugin_outside_the_repository_runs_through_ndsmc_sim(plugin_dir, tmp_path):
    pf = _params_file(tmp_path / 'levitator.yaml', 'levitator:Levitator',
                      own='{stiffness: 1.5}')
    out = tmp_path / 'sim'
    res = subprocess.run(['ndsmc-sim', '--mode', 'dsmc', '--params', *map(str, CONFIG),
                          str(pf), '--duration', '2', '--out', str(out)],
                         env=_env(plugin_dir), capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    data = np.genfromtxt(out / 'samples.csv', delimiter=',', names=True)
    import levitator
    m = plant.PlantModel(params.PlantParams(model='levitator:Levitator',
                                            model_params={'stiffness': 1.5}))
    assert isinstance(m.plant, levitator.Levitator)
    g = np.array([m.uncertainty(t, (a, b)) for t, a, b in zip(data['t'], data['x1'],
                                                              data['x2'])])
    np.testing.assert_allclose(data['g1'], g[:, 0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(data['g2'], g[:, 1], rtol=0, atol=1e-12)
    metrics = json.loads((out / 'metrics.json').read_text())
    assert metrics['samples'] == 200


def test_a_plugin_runs_through_ndsmc_sweep_by_its_registered_name(plugin_dir, tmp_path):
    pf = _params_file(tmp_path / 'levitator.yaml', 'levitator')
    out = tmp_path / 'sweep'
    res = subprocess.run(['ndsmc-sweep', '--mode', 'dsmc', '--params', *map(str, CONFIG),
                          str(pf), '--x0-grid', '-1:1:3', '--duration', '2', '--no-figures',
                          '--progress', 'never', '--out', str(out)],
                         env=_env(plugin_dir), capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    rows = np.genfromtxt(out / 'runs.csv', delimiter=',', names=True, dtype=None,
                         encoding='utf-8')
    assert len(rows) == 9 and set(rows['model']) == {'levitator'}
    # the sweep's numbers are the scalar loop's
    i = int(np.argmax((rows['x0_1'] == 1.0) & (rows['x0_2'] == -1.0)))
    ref = loop.build(params.CommonParams(),
                     params.PlantParams(model='levitator', x0=(1.0, -1.0)),
                     params.observer_params(params.load(CONFIG, 'neural_observer')),
                     params.ControllerParams(mode='dsmc')).run(2.0)
    assert rows['y_tail_max'][i] == pytest.approx(np.abs(ref['x1'][100:]).max(), rel=1e-9)


def test_a_plugin_runs_through_ndsmc_tune(plugin_dir, tmp_path):
    out = tmp_path / 'tune'
    res = subprocess.run(['ndsmc-tune', '--mode', 'dsmc', '--plant', 'levitator:Levitator',
                          '--params', *map(str, CONFIG), '--x0-grid', '-1:1:2',
                          '--duration', '2', '--tune', 'h1,h2', '--budget', '20',
                          '--progress', 'never', '--out', str(out)],
                         env=_env(plugin_dir), capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    s = json.loads((out / 'summary.json').read_text())
    assert s['plant'] == 'levitator:Levitator'
    assert s['objective']['after'] <= s['objective']['before']
    plant_file = [str(out / 'params' / f'{n}.yaml') for n in ('common', 'plant_sim')]
    assert params.plant_params(params.load(plant_file, 'plant_sim'),
                               'params/').model == 'levitator:Levitator'


@pytest.mark.parametrize('path', sorted((ROOT / 'config' / 'plants').glob('*.yaml')),
                         ids=lambda p: p.stem)
def test_each_tuned_plant_file_names_its_plant_and_converges_in_dsmc(path):
    files = [str(p) for p in CONFIG] + [str(path)]
    for node in ('plant_sim', 'neural_observer', 'controller'):
        params.validate_node(node, params.load(files, node), str(path))
    pl = params.plant_params(params.load(files, 'plant_sim'), str(path))
    assert pl.model == path.stem and pl.model in plants.BUILTIN
    ctrl = params.controller_params(params.load(files, 'controller'), str(path))
    assert ctrl.mode == 'dsmc'
    run = loop.build(params.CommonParams(), pl,
                     params.observer_params(params.load(files, 'neural_observer'), str(path)),
                     ctrl).run(10.0)
    assert np.abs(run['x1'][500:]).max() <= 0.01      # converged (docs/metrics.md)
