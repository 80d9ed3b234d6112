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


def test_take_hands_out_the_newest_message_of_each_topic_at_the_limited_rate():
    view = liveview.LiveView(10.0)          # period 0.1 s
    for k in range(5):
        assert view.offer(topics.STATE.topic, topics.STATE.label, _state(k * 0.01, k)) is None
    view.offer(topics.COMMAND.topic, topics.COMMAND.label, [0.03, -4.5])
    out = view.take(100.0)
    assert [o.layout for o in out] == [topics.STATE, topics.COMMAND]   # topics' order
    assert out[0].values == {'t': 0.04, 'x1': 4.0, 'x2': 2.0}         # the newest only
    assert out[1].values == {'t': 0.03, 'v': -4.5}
    assert all(o.new_layout for o in out)                             # first on its topic
    # within the period: nothing, even with a new message; it waits for the next period
    view.offer(topics.STATE.topic, topics.STATE.label, _state(0.05))
    assert view.take(100.03) == []
    out = view.take(100.1)
    assert [(o.layout, o.values['t'], o.new_layout) for o in out] == [
        (topics.STATE, 0.05, False)]
    # nothing new: nothing sent, however long it has been
    assert view.take(200.0) == []
    assert view.offered[topics.STATE.topic] == 6 and view.sent[topics.STATE.topic] == 2
    assert view.sent[topics.COMMAND.topic] == 1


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
