"""Parameters: specs complete, config/ equals the defaults, ROS-style loading, validation."""

import dataclasses
import math
import pathlib

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ndsmc_core import configgen, params

ROOT = pathlib.Path(__file__).resolve().parent.parent
CONFIG = ROOT / 'config'
FILES = {params.COMMON_SECTION: 'common.yaml', 'plant_sim': 'plant_sim.yaml',
         'neural_observer': 'neural_observer.yaml', 'controller': 'controller.yaml'}
CLASSES = {params.COMMON_SECTION: params.CommonParams, 'plant_sim': params.PlantParams,
           'neural_observer': params.ObserverParams, 'controller': params.ControllerParams}
OWN_SPECS = {params.COMMON_SECTION: params.COMMON_SPECS, 'plant_sim': params.PLANT_SPECS,
             'neural_observer': params.OBSERVER_SPECS,
             'controller': params.CONTROLLER_SPECS}
VALIDATORS = {params.COMMON_SECTION: params.common_params, 'plant_sim': params.plant_params,
              'neural_observer': params.observer_params,
              'controller': params.controller_params}


@pytest.mark.parametrize('section', list(CLASSES))
def test_specs_cover_every_dataclass_field_with_its_default(section):
    cls, specs = CLASSES[section], OWN_SPECS[section]
    fields = {f.name: f for f in dataclasses.fields(cls)}
    # and PlantParams' model_params: the plant's own parameters, specs of its model
    extra = ['model_params'] if section == 'plant_sim' else []
    assert sorted(fields) == sorted([s.field for s in specs] + extra)
    default = cls()
    for s in specs:
        value = getattr(default, s.field)
        assert (list(value) if isinstance(value, tuple) else value) == s.default, s.name
        assert s.ros_type.startswith('PARAMETER_')
        assert s.description and s.rule


def test_node_specs_include_common():
    for node in params.NODE_NAMES:
        names = [s.name for s in params.SPECS[node]]
        assert names[:3] == ['dt', 'a1', 'a2']
        assert len(set(names)) == len(names)


def test_paper_defaults():
    c, p = params.CommonParams(), params.PlantParams()
    ctrl = params.ControllerParams()
    assert (c.dt, c.a1, c.a2) == (0.01, 5.0, 2.0)
    assert p.x0 == (-1.0, 3.0) and p.duration == 10.0 and p.model == 'improved'
    assert params.ObserverParams().Q == (20.0, 30.0)
    assert (ctrl.h1, ctrl.h2) == (2.0, 0.5)
    assert ctrl.smc_k == (1.0, 0.1) and ctrl.smc_lam == (1.0,)
    assert ctrl.dsmc_k == (10.0, 1.0, 0.1) and ctrl.dsmc_lam == (10.0, 1.0)
    assert (ctrl.ltro_phi, ctrl.ltro_mu) == (10000.0, 1.0)
    assert params.DT == 0.01


@pytest.mark.parametrize('section', list(FILES))
def test_config_equals_defaults(section):
    path = CONFIG / FILES[section]
    values = params.load([path], section)
    # An empty-list default is written as a commented example (rcl cannot type []).
    # A setting counted in periods is left unset, so that it follows dt.
    specs = [s for s in OWN_SPECS[section] + params.GRAPH_SPECS.get(section, ())
             if s.default != [] and s.periods is None]
    assert set(values) == {s.name for s in specs}
    assert VALIDATORS[section](values, str(path)) == CLASSES[section]()
    if section in params.GRAPH_SPECS:
        got = params.node_settings(section, values, str(path))
        assert dict(got) == dict(params.node_settings(section))
    for s in specs:
        raw = values[s.name]
        assert raw == s.default and type(raw) is type(s.default), s.name
        if s.type == 'float_array':
            assert all(type(v) is float for v in raw), s.name   # ROS wants doubles


@pytest.mark.parametrize('section', list(FILES))
def test_config_is_what_the_generator_writes(section):
    assert (CONFIG / FILES[section]).read_text() == configgen.render(section)


def test_the_paper_file_is_what_the_generator_writes_and_gives_the_paper_values():
    assert (CONFIG / configgen.PAPER_FILE).read_text() == configgen.render_paper()
    files = [str(CONFIG / f) for f in FILES.values()] + [str(CONFIG / configgen.PAPER_FILE)]
    over = params.paper_overlay()
    assert over == {'neural_observer': {'eta': 2.0, 'rho': 3.0, 'start': 'fixed',
                                        'no_echo_latency_s': 0.0}}
    values = params.load(files, 'neural_observer')
    obs = params.observer_params(values)
    assert (obs.start, obs.eta, obs.rho) == ('fixed', 2.0, 3.0)
    assert obs == params.paper_params('neural_observer', params.ObserverParams())
    assert params.node_settings('neural_observer', values).no_echo_latency_s == 0.0
    assert params.paper_params('controller', params.ControllerParams()) == \
        params.ControllerParams()


def test_load_merges_wildcard_first_then_node_and_files_in_order(tmp_path):
    a = tmp_path / 'a.yaml'
    a.write_text(yaml.safe_dump({
        'controller': {'ros__parameters': {'h1': 3.0, 'dsmc': {'k': [1.0, 2.0, 3.0]}}},
        '/**': {'ros__parameters': {'h1': 9.0, 'dt': 0.02}},
        'plant_sim': {'ros__parameters': {'duration': 4.0}},
    }))
    b = tmp_path / 'b.yaml'
    b.write_text(yaml.safe_dump({'/controller': {'ros__parameters': {'h2': 0.25}},
                                 '/**': {'ros__parameters': {'a1': 6.0}}}))
    values = params.load([a, b], 'controller')
    assert values['h1'] == 3.0            # node section wins over the wildcard
    assert values['dsmc.k'] == [1.0, 2.0, 3.0]
    assert values['h2'] == 0.25 and values['a1'] == 6.0 and values['dt'] == 0.02
    assert 'duration' not in values
    assert values.origin['h2'] == str(b) and values.origin['h1'] == str(a)
    ctrl = params.controller_params(values, 'x')
    assert ctrl.h1 == 3.0 and ctrl.dsmc_k == (1.0, 2.0, 3.0)
    assert params.common_params(values).dt == 0.02


def test_texts_merge_as_the_files_do(tmp_path):
    """The loader of a bag's recorded files is the files' loader: same values, same order."""
    a = yaml.safe_dump({'/**': {'ros__parameters': {'dt': 0.02, 'h1': 9.0}},
                        'controller': {'ros__parameters': {'h1': 3.0}}})
    b = yaml.safe_dump({'/**': {'ros__parameters': {'dt': 0.005}}})
    (tmp_path / 'a.yaml').write_text(a)
    (tmp_path / 'b.yaml').write_text(b)
    from_files = params.load([tmp_path / 'a.yaml', tmp_path / 'b.yaml'], 'controller')
    from_texts = params.load_texts([('a.yaml', a), ('b.yaml', b)], 'controller')
    assert dict(from_texts) == dict(from_files) == {'dt': 0.005, 'h1': 3.0}
    assert from_texts.origin == {'dt': 'b.yaml', 'h1': 'a.yaml'}
    assert params.load_texts([('b.yaml', b), ('a.yaml', a)], 'controller')['dt'] == 0.02
    with pytest.raises(params.ParameterError, match='bag.yaml: not valid YAML'):
        params.load_texts([('bag.yaml', 'a: [1')], 'controller')


def test_error_names_file_parameter_value_rule(tmp_path):
    f = tmp_path / 'bad.yaml'
    f.write_text('controller:\n  ros__parameters:\n    dsmc:\n      lam: [10.0, -1.0]\n')
    with pytest.raises(params.ParameterError) as exc:
        params.controller_params(params.load([CONFIG / 'controller.yaml', f], 'controller'))
    msg = str(exc.value)
    assert str(f) in msg and "'dsmc.lam'" in msg and '[10.0, -1.0]' in msg
    assert 'lam2 s + lam1 is Hurwitz' in msg


@pytest.mark.parametrize('name,value,rule', [
    ('a1', -5.0, 'Hurwitz'), ('a2', 0.0, 'Hurwitz'), ('dt', 0.0, '> 0'),
    ('dt', -0.01, '> 0'), ('dt', math.nan, 'finite'), ('a1', math.inf, 'finite'),
])
def test_common_rules(name, value, rule):
    with pytest.raises(params.ParameterError, match=rule) as exc:
        params.common_params({name: value}, 'common.yaml')
    assert f"'{name}'" in str(exc.value) and 'common.yaml' in str(exc.value)


def test_unknown_parameter_and_bad_files(tmp_path):
    with pytest.raises(params.ParameterError, match="'etta'.*unknown parameter"):
        params.observer_params({'etta': 1.0}, 'obs.yaml')
    # ROS built-ins and the common ones are accepted by every node
    params.observer_params({'use_sim_time': False, 'dt': 0.01})
    bad = tmp_path / 'x.yaml'
    bad.write_text('controller: [1, 2]\n')
    with pytest.raises(params.ParameterError, match='ros__parameters'):
        params.load([bad], 'controller')
    bad.write_text('a: [\n')
    with pytest.raises(params.ParameterError, match='not valid YAML'):
        params.load([bad], 'controller')
    with pytest.raises(params.ParameterError, match='cannot read'):
        params.load([tmp_path / 'missing.yaml'], 'controller')


def test_dataclass_construction_validates_too():
    with pytest.raises(params.ParameterError, match="'h2'"):
        params.ControllerParams(h2=0.0)
    with pytest.raises(params.ParameterError, match="'mode'"):
        params.ControllerParams(mode='pid')
    with pytest.raises(params.ParameterError, match="'law'"):
        params.ObserverParams(law='gradient')
    with pytest.raises(params.ParameterError, match="'x0'"):
        params.PlantParams(x0=(1.0, 2.0, 3.0))


# ------------------------------------------------------------ property-based

ALL_SPECS = [(sec, s) for sec, specs in OWN_SPECS.items() for s in specs]

_wrong_type = st.one_of(st.none(), st.text(max_size=5), st.dictionaries(st.text(max_size=2),
                                                                     st.integers(), max_size=2))
_nonfinite = st.sampled_from([math.nan, math.inf, -math.inf])


@st.composite
def invalid_value(draw):
    section, spec = draw(st.sampled_from(ALL_SPECS))
    t = spec.type
    if t == 'float':
        options = [_wrong_type, st.booleans(), _nonfinite, st.lists(st.floats(), max_size=2)]
        if spec.positive:
            options.append(st.floats(max_value=0.0, allow_nan=False))
        if spec.nonnegative:
            options.append(st.floats(max_value=-1e-300, allow_nan=False))
        value = draw(st.one_of(*options))
    elif t == 'bool':
        value = draw(st.one_of(_wrong_type, st.integers(), st.floats()))
    elif t == 'str':
        # model has no choices: its rule is to name a plant (the built-ins are valid)
        valid = spec.choices or params.MODELS
        value = draw(st.one_of(st.text(max_size=12).filter(lambda v: v not in valid),
                               st.integers(), st.booleans(), st.none()))
    elif t == 'str_array':
        value = draw(st.one_of(_wrong_type.filter(lambda v: not isinstance(v, dict) or v),
                               st.lists(st.one_of(st.integers(), st.none()), min_size=1,
                                        max_size=3)))
    else:  # float_array
        n = spec.length
        good = st.floats(min_value=0.1, max_value=100.0)
        options = [
            st.lists(good, max_size=6).filter(lambda v: len(v) != n),
            st.lists(good, min_size=n, max_size=n).flatmap(
                lambda v: st.tuples(st.integers(0, n - 1), _nonfinite).map(
                    lambda iv: v[:iv[0]] + [iv[1]] + v[iv[0] + 1:])),
            st.lists(st.one_of(st.text(max_size=3), st.booleans(), st.none()),
                     min_size=n, max_size=n),
            _wrong_type,
        ]
        if spec.positive:
            options.append(st.lists(good, min_size=n, max_size=n).flatmap(
                lambda v: st.tuples(st.integers(0, n - 1),
                                    st.floats(max_value=0.0, allow_nan=False)).map(
                    lambda iv: v[:iv[0]] + [iv[1]] + v[iv[0] + 1:])))
        value = draw(st.one_of(*options))
    return section, spec, value


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(invalid_value())
def test_random_invalid_parameters_are_refused_naming_the_parameter(case):
    section, spec, value = case
    with pytest.raises(params.ParameterError) as exc:
        VALIDATORS[section]({spec.name: value}, 'random.yaml')
    msg = str(exc.value)
    assert f"'{spec.name}'" in msg
    assert 'random.yaml' in msg
    assert spec.rule in msg


def test_docs_parameter_table_is_generated_from_the_specs():
    text = (ROOT / 'docs' / 'nodes.md').read_text()
    start = text.index(configgen.TABLE_BEGIN) + len(configgen.TABLE_BEGIN)
    table = text[start:text.index(configgen.TABLE_END)].strip('\n') + '\n'
    assert table == configgen.params_table()
    rows = [r for r in table.splitlines()[2:]]
    names = {(r.split('|')[1].strip(' `'), r.split('|')[2].strip(' `')) for r in rows}
    for node in params.ALL_NODES:
        for s in params.SPECS[node]:
            owner = params.COMMON_SECTION if s in params.COMMON_SPECS else node
            assert (owner, s.name) in names, (node, s.name)
    assert '| `controller` | `h1` | float | `2.0` | live | (0, inf) |' in table
    assert '| `recorder` | `rotate_s` | float | `5.0` | read-only: ' in table
    assert {n for o, n in names if o == 'recorder'} == {s.name for s in params.RECORDER_SPECS}


# ------------------------------------------------------------------ recorder settings

def test_recorder_settings_are_specs_with_the_recorders_defaults():
    got = params.node_settings(params.RECORDER)
    assert dict(got) == {
        'output': '', 'topics': (), 'regex': '', 'exclude': '', 'include_hidden': False,
        'custom_data': (), 'params_files': (), 'rotate_s': 5.0, 'discovery_s': 0.5,
        'period_s': 0.01, 'depth': 1000, 'start_paused': False}
    assert all(s.read_only and s.reason for s in params.SPECS[params.RECORDER])
    # no common parameters: the recorder has no dt, a1, a2 or schedule
    assert not {s.name for s in params.SPECS[params.RECORDER]} & {
        s.name for s in params.COMMON_SPECS}
    assert params.validate_node(params.RECORDER, {'depth': 10})['settings'].depth == 10


@pytest.mark.parametrize('name, value, says', [
    ('rotate_s', -1.0, 'negative (rule: finite and >= 0)'),
    ('discovery_s', 0.0, 'not positive (rule: finite and > 0)'),
    ('depth', 0, 'not positive (rule: an integer > 0)'),
    ('depth', 2.5, 'not an integer'),
    ('regex', '(unclosed', 'not a regular expression'),
    ('exclude', '[', 'not a regular expression'),
    ('custom_data', ['mode=dsmc', '=x'], "entry '=x' is not 'key=value'"),
    ('custom_data', 'mode=dsmc', 'not a list'),
    ('params_files', ['no/such.yaml'], "entry 'no/such.yaml' is not a readable file"),
    ('start_paused', 1, 'not a boolean'),
])
def test_recorder_refuses_bad_settings_naming_parameter_value_and_rule(name, value, says):
    spec = {s.name: s for s in params.RECORDER_SPECS}[name]
    with pytest.raises(params.ParameterError) as exc:
        params.node_settings(params.RECORDER, {name: value}, 'cmd')
    msg = str(exc.value)
    assert msg.startswith(f"cmd: parameter '{name}' = {value!r} is refused: ")
    assert says in msg and f'(rule: {spec.rule})' in msg


def test_recorder_accepts_what_run_loop_passes(tmp_path):
    f = tmp_path / 'common.yaml'
    f.write_text('/**: {ros__parameters: {dt: 0.01}}\n')
    got = params.node_settings(params.RECORDER, {
        'output': str(tmp_path / 'bag'), 'params_files': [str(f)],
        'custom_data': ['mode=dsmc', 'timing=lockstep', 'note=a=b']})
    assert got.params_files == (str(f),) and got.custom_data[2] == 'note=a=b'


def test_an_open_ended_duration_is_zero_on_the_graph_only():
    spec = next(s for s in params.PLANT_SPECS if s.name == 'duration')
    assert spec.open_ended and spec.ros_range()[0] == 0.0     # the node may declare 0
    with pytest.raises(params.ParameterError, match='not positive'):
        spec.validate(0.0, 'test')                           # an offline run may not
    assert spec.validate(2.5, 'test') == 2.5
    others = [s for specs in (params.COMMON_SPECS, params.PLANT_SPECS,
                              params.OBSERVER_SPECS, params.CONTROLLER_SPECS)
              for s in specs if s.positive and s is not spec]
    assert others and all(s.ros_range()[0] > 0 for s in others if s.ros_range())


# ------------------------------------------------------------ settings counted in periods

PERIOD_SETTINGS = {('neural_observer', 'max_stamp_gap'): 5, ('neural_observer',
                   'max_interval_s'): 5, ('controller', 'max_stamp_gap'): 5,
                   ('controller', 'max_interval_s'): 5, ('plant_sim', 'command_timeout_s'): 5,
                   ('recorder', 'period_s'): 1, ('neural_observer', 'no_echo_latency_s'): 2}


def test_the_settings_counted_in_periods_are_exactly_these():
    got = {(node, s.name): s.periods for node, specs in params.GRAPH_SPECS.items()
           for s in specs if s.periods is not None}
    assert got == PERIOD_SETTINGS


@pytest.mark.parametrize('dt', [0.01, 0.001, 0.002, 0.05])
def test_settings_counted_in_periods_follow_dt_unless_set(dt):
    for (node, name), n in PERIOD_SETTINGS.items():
        values = {} if node == params.RECORDER else {'dt': dt}
        want = n * dt if node != params.RECORDER else n * params.DT
        assert params.node_settings(node, values)[name] == want, (node, name)
        assert params.node_settings(node, dict(values, **{name: 0.3}))[name] == 0.3
    # at the paper's dt the derived default is the documented one, to the bit
    for specs in params.GRAPH_SPECS.values():
        for s in specs:
            if s.periods is not None:
                assert s.default_for(params.DT) == s.default


def test_a_spec_whose_default_disagrees_with_its_periods_is_refused():
    with pytest.raises(AssertionError, match='is not 5 periods of dt'):
        params.ParamSpec('x', 'float', 0.04, 'x', 'x', periods=5)


@pytest.mark.parametrize('argv, rc', [(['--help'], 0), (['-h'], 0), (['--doc'], 2),
                                      (['a', 'b'], 2)])
def test_configgen_writes_nothing_on_help_or_bad_arguments(argv, rc, tmp_path, monkeypatch,
                                                           capsys):
    monkeypatch.chdir(tmp_path)
    assert configgen.main(argv) == rc
    assert list(tmp_path.iterdir()) == []
    assert capsys.readouterr().err
