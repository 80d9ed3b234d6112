"""The viewer's web page in a real headless chromium, beside a real-time run.

The viewer serves its page (http_port) next to its WebSocket server; chromium (Debian's,
``make test`` installs it with apt-get; not in the container image: marked ``browser``) loads it with no network but
localhost, the page connects to the WebSocket, and a real-time run of the real graph
(scripts/run_loop.sh) with a mode switch at 2 s goes by. Read through the DevTools
protocol: the page plotted y and its estimate, v, s1, s2 and the estimate errors, every
plotted value is the bag's for its stamp (an error: the difference of the bag's two
values), it showed the mode the controller reported and then the one it switched to,
and it got the switch with its stamp; a screenshot is taken (kept in the test's folder).
"""

from __future__ import annotations

import base64
import json
import re
import shutil
import time
import urllib.request

import pytest

import foxglove_client
import graph_util
from ndsmc_bag import bagread
from ndsmc_core import topics
import rosgraph

pytestmark = [pytest.mark.graph, pytest.mark.browser]

CHROMIUM_FLAGS = ('--headless', '--no-sandbox', '--disable-gpu', '--disable-quic',
                  '--no-first-run', '--disable-background-networking',
                  '--disable-component-update', '--disable-sync',
                  '--remote-debugging-port=0', '--window-size=1000,1400')

#: plot index -> the (topic, field) of each of its series, as web/viewer.js plots them;
#: a series of two pairs is their difference (the estimate errors)
PLOTS = [[((topics.STATE.topic, 'x1'),), ((topics.ESTIMATE.topic, 'x1hat'),)],
         [((topics.COMMAND.topic, 'v'),)],
         [((topics.INTERNALS.topic, 's1'),), ((topics.INTERNALS.topic, 's2'),)],
         [((topics.STATE.topic, 'x1'), (topics.ESTIMATE.topic, 'x1hat')),
          ((topics.STATE.topic, 'x2'), (topics.ESTIMATE.topic, 'x2hat'))]]
SWITCH_AT = 2.0


def _wait_for(what, until, timeout=60.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        got = until()
        if got:
            return got
        time.sleep(0.1)
    raise AssertionError(f'timed out waiting for {what}')


def test_page_plots_the_runs_values_in_headless_chromium(ros_domain, tmp_path):
    chromium = shutil.which('chromium')
    assert chromium, 'chromium is not installed (apt-get install chromium; .ci/run does)'
    env = rosgraph.ros_env(ros_domain)
    cmd = graph_util.node_cmd('viewer', '-p', 'port:=0', '-p', 'http_port:=0', params=False)
    with graph_util.Spawned(cmd, env, tmp_path / 'viewer', 'viewer') as viewer:
        m = _wait_for('the viewer', lambda: re.search(
            r'web page on http://127\.0\.0\.1:(\d+)/', viewer.stderr + viewer.stdout))
        url = f'http://127.0.0.1:{m.group(1)}/'
        profile = tmp_path / 'chromium-profile'
        with graph_util.Spawned([chromium, *CHROMIUM_FLAGS, f'--user-data-dir={profile}', url],
                                env, tmp_path / 'chromium', 'chromium') as browser:
            active = profile / 'DevToolsActivePort'
            _wait_for('chromium', lambda: active.is_file() and active.read_text().strip())
            dport = int(active.read_text().split()[0])

            def page_target():
                with urllib.request.urlopen(f'http://127.0.0.1:{dport}/json/list',
                                            timeout=10) as r:
                    pages = [t for t in json.load(r)
                             if t['type'] == 'page' and t['url'].startswith(url)]
                return pages[0] if pages else None
            target = _wait_for('the page', page_target)
            path = re.sub(r'^ws://[^/]+', '', target['webSocketDebuggerUrl'])
            page = foxglove_client.DevTools('127.0.0.1', dport, path)
            _wait_for('the page to connect', lambda: page.evaluate(
                'Boolean(window.ndsmcView && window.ndsmcView.connected)'))
            # the plant starts once this viewer (started here, not by run_loop) subscribes
            # its state too, so that the page can see the run from its first step (the
            # page's missing y on a loaded machine was the viewer's channels, advertised
            # while the page was connected: liveview.LiveView.announce)
            res = graph_util.run_loop(
                ros_domain, tmp_path, 'paged', '--duration', '4', '--timing', 'real_time',
                '--param', f"controller:schedule:=['{SWITCH_AT}: mode=smc']",
                '--param', "plant_sim:wait_for:=['neural_observer', 'controller', "
                           "'recorder', 'viewer']")
            time.sleep(1.5)                 # the last messages, and a redraw (5 Hz)
            marks = page.evaluate('JSON.stringify(window.ndsmcView.events)')
            mode = page.evaluate('window.ndsmcView.mode')
            shown = page.evaluate("document.getElementById('mode').textContent")
            rows = page.evaluate('JSON.stringify(window.ndsmcView.rows.map('
                                 '(m) => Array.from(m.entries())))')
            plotted = page.evaluate('window.ndsmcView.plots.map((u) => u.data[0].length)')
            refused = page.evaluate('window.ndsmcView.refused')
            shot = page.call('Page.captureScreenshot', format='png')
            page.close()
            alive = browser.proc.poll() is None
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    assert alive, browser.err_path.read_text()[-3000:]
    png = base64.b64decode(shot['data'])
    (tmp_path / 'page.png').write_bytes(png)
    assert png[:8] == b'\x89PNG\r\n\x1a\n' and len(png) > 10_000, len(png)

    bag = bagread.read_bag(tmp_path / 'paged', [topics.STATE.topic, topics.ESTIMATE.topic,
                                               topics.COMMAND.topic, topics.INTERNALS.topic])
    layouts = {lay.topic: lay for lay in (topics.STATE, topics.ESTIMATE, topics.COMMAND,
                                          topics.INTERNALS)}
    by_t = {tp: {float(r[0]): r for r in bag.topics[tp].rows} for tp in layouts}
    assert refused == 0
    for i, (series, plot_rows) in enumerate(zip(PLOTS, json.loads(rows))):
        assert plotted[i] == len(plot_rows) >= 10, (i, plotted[i], len(plot_rows))
        for j, pairs in enumerate(series):
            values = [(t, row[j]) for t, row in plot_rows if row[j] is not None]
            assert len(values) >= 10, (pairs, len(values))
            for t, v in values:
                got = [by_t[tp][t][layouts[tp].index(f)] for tp, f in pairs]
                assert v == (got[0] if len(got) == 1 else got[0] - got[1]), (pairs, t, v)

    # the mode the controller reported, then the switch at its stamp, shown and marked
    marks = json.loads(marks)
    kinds = [(m['kind'], m['mode']) for m in marks if m['mode']]
    assert kinds[:1] == [('mode', 'dsmc')] and ('switch', 'smc') in kinds, marks
    (switch,) = [m for m in marks if m['kind'] == 'switch']
    assert switch['label'] == '-> smc' and SWITCH_AT <= switch['t'] < SWITCH_AT + 0.05
    assert mode == shown == 'smc'
