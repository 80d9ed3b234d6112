"""ndsmc_core.liveview: what the viewer sends and when (no ROS, no socket).

- the JSON schema of a layout names every field of its label, as numbers, all required;
- offer keeps only the newest message per topic; take hands them out at most once per
  1 / max_rate_hz, the newest of each topic, then nothing until a new one arrives;
- a non-finite or mis-sized message is refused, counted and never handed out, and
  leaves the newest good one in place;
- a message is read with the layout of its label; a layout change is flagged.
"""

import json
import math

import numpy as np
import pytest

from ndsmc_core import liveview, params, topics


@pytest.mark.parametrize('layout', list(topics.LAYOUTS.values())
                         + [topics.INTERNALS_LTRO, topics.PLANT_TIMING_ONSET],
                         ids=lambda lay: liveview.schema_name(lay))
def test_schema_names_every_field_of_the_layout(layout):
    schema = liveview.json_schema(layout)
    json.dumps(schema)                          # it is JSON
    assert schema['type'] == 'object'
    assert list(schema['properties']) == list(layout.fields)
    assert ','.join(schema['properties']) == layout.label
    assert all(p['type'] == 'number' for p in schema['properties'].values())
    assert schema['required'] == list(layout.fields)
    assert schema['additionalProperties'] is False
    assert schema['title'] == liveview.schema_name(layout)


def test_schema_names_tell_the_two_internals_layouts_apart():
    assert liveview.schema_name(topics.STATE) == 'ndsmc.plant.state'
    assert liveview.schema_name(topics.INTERNALS) == 'ndsmc.controller.internals'
    assert liveview.schema_name(topics.INTERNALS_LTRO) == 'ndsmc.controller.internals.ltro'
    names = {liveview.schema_name(lay) for lay in (*topics.LAYOUTS.values(),
                                                   topics.INTERNALS_LTRO,
                                                   topics.PLANT_TIMING_ONSET)}
    assert len(names) == len(topics.LAYOUTS) + 2


def test_rate_limit_gives_at_most_one_due_per_period():
    rate = liveview.RateLimit(50.0)
    assert rate.period == pytest.approx(0.02)
    assert rate.due(10.0)
    assert not rate.due(10.005)
    assert rate.due(10.02)
    assert not rate.due(10.03)
    assert rate.due(10.05)
    # 1 s of polling every 1 ms: 50 dues (51 with the one at the start of the grid)
    rate = liveview.RateLimit(50.0)
    assert sum(rate.due(k * 1e-3) for k in range(1000)) in (50, 51)
    # 10 s of polling at random times, 1000 polls a second: at most 50 a second (+1)
    rng = np.random.default_rng(1)
    rate = liveview.RateLimit(50.0)
    assert sum(rate.due(t) for t in np.sort(rng.uniform(0, 10, 10_000))) <= 501
    for bad in (0.0, -1.0, math.nan, math.inf):
        with pytest.raises(ValueError):
            liveview.RateLimit(bad)


def test_rate_limit_is_due_at_every_poll_of_a_jittery_timer_at_the_rate():
    rng = np.random.default_rng(2)
    rate = liveview.RateLimit(50.0)
    # a timer of period 0.02 s whose callbacks run up to 9 ms early or late
    polls = 1.0 + 0.02 * np.arange(500) + rng.uniform(-0.009, 0.009, 500)
    polls[0] = 1.0
    assert all(rate.due(t) for t in polls)


def _state(t, x1=1.0, x2=2.0):
    return [t, x1, x2]


def test_take_hands_out_one_message_per_topic_at_the_limited_rate():
    view = liveview.LiveView(10.0)          # period 0.1 s
    for k in range(5):
        assert view.offer(topics.STATE.topic, topics.STATE.label, _state(k * 0.01, k)) is None
    out = view.take(100.0)
    assert [(o.layout, o.values) for o in out] == [
        (topics.STATE, {'t': 0.04, 'x1': 4.0, 'x2': 2.0})]            # the newest only
    assert out[0].new_layout                                          # first on its topic
    # within the period: nothing, even with a new message; it waits for the next period
    view.offer(topics.STATE.topic, topics.STATE.label, _state(0.05))
    assert view.take(100.03) == []
    out = view.take(100.1)
    assert [(o.layout, o.values['t'], o.new_layout) for o in out] == [
        (topics.STATE, 0.05, False)]
    # nothing new: nothing sent, however long it has been
    assert view.take(200.0) == []
    assert view.offered[topics.STATE.topic] == 6 and view.sent[topics.STATE.topic] == 2


def test_take_gives_the_topics_one_stamp_where_they_have_it():
    """The state, its estimate and its command of one instant: a client can subtract."""
    view = liveview.LiveView(10.0)
    est = [0.0] * topics.ESTIMATE.size
    for k in range(6):           # the estimate lags the state by one step, the command two
        view.offer(topics.STATE.topic, '', _state(k * 0.01, k))
        if k >= 1:
            view.offer(topics.ESTIMATE.topic, '', [(k - 1) * 0.01, k - 1.0] + est[2:])
        if k >= 2:
            view.offer(topics.COMMAND.topic, '', [(k - 2) * 0.01, -float(k)])
    out = view.take(0.0)
    assert [(o.layout, o.values['t']) for o in out] == [
        (topics.STATE, 0.03), (topics.ESTIMATE, 0.03), (topics.COMMAND, 0.03)]
    assert out[0].values['x1'] == 3.0 and out[1].values['x1hat'] == 3.0
    # a topic without that stamp (its news is older than the others' newest): its newest
    view.offer(topics.STATE.topic, '', _state(0.50, 50))
    view.offer(topics.COMMAND.topic, '', [0.10, 1.0])
    out = view.take(1.0)
    assert [(o.layout, o.values['t']) for o in out] == [
        (topics.STATE, 0.50), (topics.COMMAND, 0.10)]


def test_take_never_steps_back_on_a_topic_but_follows_a_new_run():
    view = liveview.LiveView(10.0)
    view.offer(topics.STATE.topic, '', _state(0.50, 50))
    assert [o.values['t'] for o in view.take(0.0)] == [0.50]
    # a lagging topic's stamp is older than what the state gave: the state gives its newest
    view.offer(topics.STATE.topic, '', _state(0.40, 40))
    view.offer(topics.STATE.topic, '', _state(0.60, 60))
    view.offer(topics.COMMAND.topic, '', [0.40, 1.0])
    out = view.take(1.0)
    assert [(o.layout, o.values['t']) for o in out] == [
        (topics.STATE, 0.60), (topics.COMMAND, 0.40)]
    # the stamps start again (a new run, the viewer left running): followed at once
    view.offer(topics.STATE.topic, '', _state(0.0, 0))
    view.offer(topics.STATE.topic, '', _state(0.01, 1))
    assert [o.values['t'] for o in view.take(2.0)] == [0.01]


def test_a_stamp_offered_again_keeps_the_newer_message_and_only_recent_ones_are_kept():
    view = liveview.LiveView(10.0, [topics.STATE.topic])
    view.offer(topics.STATE.topic, '', _state(0.0, 1))
    view.offer(topics.STATE.topic, '', _state(0.0, 2))
    assert view.take(0.0)[0].values['x1'] == 2.0
    for k in range(1, 2 * liveview.LiveView.RECENT):
        view.offer(topics.STATE.topic, '', _state(k * 0.01, k))
    assert len(view._pending[topics.STATE.topic]) == liveview.LiveView.RECENT


@pytest.mark.parametrize('bad', [math.nan, math.inf, -math.inf])
def test_non_finite_messages_are_refused_and_never_sent(bad):
    view = liveview.LiveView(50.0)
    assert view.offer(topics.STATE.topic, topics.STATE.label, _state(0.0)) is None
    why = view.offer(topics.STATE.topic, topics.STATE.label, _state(0.01, x2=bad))
    assert why is not None and 'non-finite' in why and 'x2' in why
    out = view.take(0.0)
    assert [o.values for o in out] == [{'t': 0.0, 'x1': 1.0, 'x2': 2.0}]
    assert view.refused[topics.STATE.topic] == 1
    # a topic whose only message was non-finite sends nothing
    view.offer(topics.COMMAND.topic, topics.COMMAND.label, [0.0, bad])
    assert view.take(1.0) == []
    for o in out:
        assert all(math.isfinite(v) for v in o.values.values())
        json.dumps(o.values, allow_nan=False)


def test_wrong_size_and_unknown_label_are_refused():
    view = liveview.LiveView(50.0)
    assert 'expected 3 values' in view.offer(topics.STATE.topic, topics.STATE.label, [0.0, 1.0])
    assert 'matches no known layout' in view.offer(topics.STATE.topic, 't,a,b', [0.0, 1, 2])
    assert view.refused[topics.STATE.topic] == 2
    assert view.take(0.0) == []


def test_the_label_chooses_the_layout_and_a_change_is_flagged():
    view = liveview.LiveView(50.0, [topics.INTERNALS.topic])
    base = [0.0] + [1.0] * (topics.INTERNALS.size - 1)
    view.offer(topics.INTERNALS.topic, topics.INTERNALS.label, base)
    (out,) = view.take(0.0)
    assert out.layout is topics.INTERNALS and out.new_layout
    ltro = [0.01] + [2.0] * (topics.INTERNALS_LTRO.size - 1)
    view.offer(topics.INTERNALS.topic, topics.INTERNALS_LTRO.label, ltro)
    (out,) = view.take(1.0)
    assert out.layout is topics.INTERNALS_LTRO and out.new_layout
    assert out.values['X2hat1'] == 2.0
    view.offer(topics.INTERNALS.topic, topics.INTERNALS_LTRO.label, ltro)
    (out,) = view.take(2.0)
    assert not out.new_layout
    # no label: the topic's fixed layout
    view = liveview.LiveView(50.0, [topics.STATE.topic])
    assert view.offer(topics.STATE.topic, '', _state(0.0)) is None


def test_the_topics_of_one_layout_are_announced_and_not_flagged_again():
    """The viewer advertises these channels at its start; take() does not flag them new."""
    view = liveview.LiveView(50.0, [topics.STATE.topic, topics.INTERNALS.topic,
                                    topics.PLANT_TIMING.topic, topics.COMMAND.topic])
    assert view.announce() == [topics.STATE, topics.COMMAND]
    view.offer(topics.STATE.topic, topics.STATE.label, _state(0.0))
    view.offer(topics.INTERNALS.topic, topics.INTERNALS.label,
               [0.0] + [1.0] * (topics.INTERNALS.size - 1))
    assert [(o.layout, o.new_layout) for o in view.take(0.0)] == [
        (topics.STATE, False), (topics.INTERNALS, True)]


def test_served_topics_default_to_every_topic_and_are_checked():
    assert liveview.LiveView(50.0).topics == tuple(topics.LAYOUTS)
    assert liveview.LiveView(50.0, [topics.STATE.topic]).topics == (topics.STATE.topic,)
    with pytest.raises(ValueError, match='not ndsmc topics'):
        liveview.LiveView(50.0, ['/plant/stat'])


def test_viewer_settings_are_specs_localhost_by_default():
    got = params.node_settings(params.VIEWER)
    assert dict(got) == {'host': '127.0.0.1', 'port': 8765, 'http_port': 8766,
                         'max_rate_hz': 50.0, 'topics': ()}
    assert all(s.read_only and s.reason for s in params.SPECS[params.VIEWER])
    assert params.validate_node(params.VIEWER, {'port': 0})['settings'].port == 0
    for name, value, rule in [('host', '', 'an IP address'),
                              ('host', 'example.org', 'an IP address'),
                              ('port', 70000, '[0, 65535]'), ('port', -1, '[0, 65535]'),
                              ('http_port', -2, '[-1, 65535]'),
                              ('max_rate_hz', 0.0, '> 0'),
                              ('max_rate_hz', math.nan, '> 0'),
                              ('topics', ['/nope'], 'ndsmc topic names')]:
        with pytest.raises(params.ParameterError) as exc:
            params.node_settings(params.VIEWER, {name: value}, 'cmd')
        assert name in str(exc.value) and rule in str(exc.value), (name, value, exc.value)
    assert params.node_settings(params.VIEWER, {'host': '::1'}).host == '::1'


def test_page_server_serves_the_page_files_and_the_websocket_port_only(tmp_path):
    import urllib.error
    import urllib.request
    for name in liveview.PAGE_FILES:
        (tmp_path / name).write_text(f'content of {name}')
    page = liveview.PageServer('127.0.0.1', 0, tmp_path, 4321)
    try:
        base = f'http://127.0.0.1:{page.port}/'

        def get(path):
            with urllib.request.urlopen(base + path, timeout=10) as r:
                return r.headers['Content-Type'], r.read().decode()
        assert get('') == ('text/html; charset=utf-8', 'content of index.html')
        for name, ctype in liveview.PAGE_FILES.items():
            assert get(name) == (ctype, f'content of {name}')
        assert json.loads(get('config.json')[1]) == {'ws_port': 4321}
        for other in ('../etc/passwd', 'nope.js', 'web/index.html'):
            with pytest.raises(urllib.error.HTTPError) as exc:
                get(other)
            assert exc.value.code == 404
    finally:
        page.close()


def test_page_server_refuses_a_folder_without_the_page(tmp_path):
    with pytest.raises(FileNotFoundError, match='uPlot.iife.min.js'):
        liveview.PageServer('127.0.0.1', 0, tmp_path, 4321)


def test_the_shipped_page_is_complete_and_fetches_nothing_from_elsewhere():
    import pathlib
    import re
    web = pathlib.Path(__file__).resolve().parents[1] / 'ros2_ws' / 'src' / 'ndsmc' / 'web'
    assert sorted(p.name for p in web.iterdir()) == sorted(liveview.PAGE_FILES)
    assert 'MIT License' in (web / 'uPlot.LICENSE').read_text()
    for name in ('index.html', 'viewer.js'):
        text = (web / name).read_text()
        # every src/href/fetch is a file of the page itself
        refs = re.findall(r'(?:src|href)="([^"]+)"|fetch\(\'([^\']+)\'\)', text)
        for ref in (a or b for a, b in refs):
            assert ref in liveview.PAGE_FILES or ref == 'config.json', (name, ref)
        assert not re.search(r'https?://', text.replace('http://HOST', '')), name


# ------------------------------------------------------------------ the change log
def test_change_log_events_go_out_as_markers_with_the_mode_after_a_switch():
    from ndsmc_core import events
    view = liveview.LiveView(50.0)
    switch = {'kind': 'switch', 'node': 'controller', 't': 2.0, 'from_mode': 'dsmc',
              'to_mode': 'smc', 'changes': {'mode': 'smc'}}
    retune = {'kind': 'retune', 'node': 'neural_observer', 't': 3.5, 'changes': {'eta': 5.0}}
    life = {'kind': 'lifecycle', 'node': 'plant_sim', 't': None, 'transition': 'activate',
            'state': 'active'}
    for ev in (switch, retune, life):
        assert view.offer_event(events.encode(ev)) is None
    view.offer_mode('dsmc_ltro')
    got = view.take_events()
    assert got == [
        {'kind': 'switch', 'node': 'controller', 't': 2.0, 'label': '-> smc', 'mode': 'smc'},
        {'kind': 'retune', 'node': 'neural_observer', 't': 3.5, 'label': 'eta=5',
         'mode': None},
        {'kind': 'lifecycle', 'node': 'plant_sim', 't': None,
         'label': 'plant_sim: activate', 'mode': None},
        {'kind': 'mode', 'node': 'controller', 't': None, 'label': 'mode dsmc_ltro',
         'mode': 'dsmc_ltro'}]
    assert view.take_events() == []
    # every marker has exactly the schema's fields
    schema = liveview.EVENTS_SCHEMA
    for m in got:
        assert set(m) == set(schema['properties']) == set(schema['required'])
        json.dumps(m, allow_nan=False)


@pytest.mark.parametrize('text', ['not json', '[1, 2]', '{"kind": "explode", "node": "c"}',
                                  '{"kind": "retune", "node": "c", "t": 1e999}',
                                  '{"kind": "retune", "node": "c", "t": "soon"}'])
def test_a_bad_change_log_message_is_refused_and_counted(text):
    view = liveview.LiveView(50.0)
    why = view.offer_event(text)
    assert why and 'change-log' in why
    assert (view.events_offered, view.events_refused) == (1, 1)
    assert view.take_events() == []


def test_at_most_max_pending_events_wait_the_oldest_dropped():
    from ndsmc_core import events
    view = liveview.LiveView(50.0)
    n = liveview.MAX_PENDING_EVENTS + 7
    for i in range(n):
        view.offer_event(events.encode({'kind': 'retune', 'node': 'controller',
                                        't': float(i), 'changes': {'smc.k': float(i)}}))
    got = view.take_events()
    assert len(got) == liveview.MAX_PENDING_EVENTS and view.events_dropped == 7
    assert [m['t'] for m in got] == [float(i) for i in range(7, n)]


def test_the_mode_is_asked_at_the_start_and_again_after_the_controller_configures():
    from ndsmc_core import events
    view = liveview.LiveView(50.0)
    assert view.mode_wanted
    view.offer_mode('dsmc')
    assert not view.mode_wanted

    def life(node, transition):
        return events.encode({'kind': 'lifecycle', 'node': node, 't': None,
                              'transition': transition, 'state': 'inactive'})
    view.offer_event(life('neural_observer', 'configure'))
    view.offer_event(life('controller', 'activate'))
    assert not view.mode_wanted
    view.offer_event(life('controller', 'configure'))     # e.g. a respawned controller
    assert view.mode_wanted
    assert liveview.EVENT_TOPICS == tuple(events.topic_of(n) for n in params.NODE_NAMES)
