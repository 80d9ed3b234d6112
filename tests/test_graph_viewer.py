"""The viewer on the real node graph: a lockstep run of plant_sim, neural_observer and
controller (scripts/run_loop.sh, separate processes over DDS) with the viewer process
beside it, and a Foxglove WebSocket client (tests/foxglove_client.py) in this process.

- The client gets the advertisement of one JSON channel per topic of the contract whose
  schema names the layout's fields, subscribes, and receives messages whose values are
  those the run's bag holds for the same stamps; no more per topic than the rate allows.
- A client that subscribes and never reads does not stop the loop: the run completes
  with every state, recorded in full, and the viewer stops on SIGINT with status 0.
- A message with a non-finite value is never forwarded (the good ones around it are).
- SIGTERM (like SIGINT) stops the viewer with status 0 while a client is connected.
- A bad setting ends the viewer with status 2, naming it.
"""

from __future__ import annotations

import json
import math
import re
import signal
import threading
import time

import pytest

import foxglove_client
import graph_util
from ndsmc_bag import bagread
from ndsmc_core import liveview, topics
import rosgraph

pytestmark = pytest.mark.graph

#: The loop's topics of the contract that a lockstep run publishes and the bag records.
LOOP_TOPICS = (topics.STATE, topics.ESTIMATE, topics.COMMAND, topics.INTERNALS)
RATE_HZ = 20.0


def _start_viewer(env, log_dir, *params):
    """Start the viewer on a free port; return (Spawned, port) once it serves."""
    cmd = graph_util.node_cmd('viewer', '-p', 'port:=0', '-p', 'http_port:=-1', *params,
                              params=False)
    sp = graph_util.Spawned(cmd, env, log_dir, 'viewer').__enter__()
    end = time.monotonic() + 60
    while time.monotonic() < end:
        m = re.search(r'serving \d+ topics on ws://127\.0\.0\.1:(\d+)', sp.stderr + sp.stdout)
        if m:
            return sp, int(m.group(1))
        if sp.proc.poll() is not None:
            break
        time.sleep(0.1)
    sp.__exit__(None, None, None)
    raise AssertionError(f'the viewer did not start serving:\n{sp.err_path.read_text()[-3000:]}')


class _Reader(threading.Thread):
    """Reads the client until stopped, subscribing every channel as it is advertised."""

    def __init__(self, client):
        super().__init__(daemon=True)
        self.client = client
        self.stop = threading.Event()
        self.error = None

    def run(self):
        subscribed = set()
        try:
            while not self.stop.is_set():
                self.client.poll(0.1)
                new = sorted(set(self.client.channels) - subscribed)
                if new:
                    self.client.subscribe(new)
                    subscribed.update(new)
        except Exception as exc:  # noqa: BLE001 - reported by the test
            self.error = exc


def test_client_receives_named_fields_with_the_values_of_the_run(ros_domain, tmp_path):
    env = rosgraph.ros_env(ros_domain)
    sp, port = _start_viewer(env, tmp_path / 'viewer', '-p', f'max_rate_hz:={RATE_HZ}')
    try:
        client = foxglove_client.FoxgloveClient('127.0.0.1', port)
        assert client.subprotocol == foxglove_client.SUBPROTOCOL
        reader = _Reader(client)
        started = time.monotonic()
        reader.start()
        res = graph_util.run_loop(ros_domain, tmp_path, 'viewed', '--duration', '5',
                                  '--timing', 'lockstep')
        time.sleep(1.0)             # the last messages of the run reach the client
        reader.stop.set()
        reader.join(10)
        elapsed = time.monotonic() - started
        client.close()
    finally:
        rc = sp.stop()
        sp.__exit__(None, None, None)
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    assert reader.error is None, reader.error
    assert rc == 0, sp.err_path.read_text()[-3000:]

    # one JSON channel per topic of the contract, its schema naming the layout's fields,
    # and the change-log channel
    by_topic = {ch['topic']: ch for ch in client.channels.values()}
    assert set(by_topic) == set(topics.LAYOUTS) | {liveview.EVENTS_CHANNEL}
    assert json.loads(by_topic.pop(liveview.EVENTS_CHANNEL)['schema']) == liveview.EVENTS_SCHEMA
    for topic, ch in by_topic.items():
        layout = topics.LAYOUTS[topic]
        assert ch['encoding'] == 'json' and ch['schemaEncoding'] == 'jsonschema'
        schema = json.loads(ch['schema'])
        assert list(schema['properties']) == list(layout.fields), topic
        assert schema['required'] == list(layout.fields)

    # the change log: every loop node's activation, and the mode asked of the controller
    cid_of = {ch['topic']: cid for cid, ch in client.channels.items()}
    marks = [m for cid, _, m in client.messages if cid == cid_of[liveview.EVENTS_CHANNEL]]
    assert {'kind': 'mode', 'node': 'controller', 't': None, 'label': 'mode dsmc',
            'mode': 'dsmc'} in marks, marks
    activated = {m['node'] for m in marks
                 if m['kind'] == 'lifecycle' and m['label'].endswith(': activate')}
    assert activated == {'plant_sim', 'neural_observer', 'controller'}, marks

    # the values are the bag's for the same stamps, to the bit (JSON keeps a float's repr)
    bag = bagread.read_bag(tmp_path / 'viewed', [lay.topic for lay in LOOP_TOPICS])
    for layout in LOOP_TOPICS:
        rows = {float(r[0]): r for r in bag.topics[layout.topic].rows}
        assert len(rows) == 500
        got = [m for cid, _, m in client.messages if cid == cid_of[layout.topic]]
        assert len(got) >= 10, (layout.topic, len(got))
        # at most one message per slot of 1 / max_rate_hz while the client was connected
        assert len(got) <= RATE_HZ * elapsed + 2, (layout.topic, len(got), elapsed)
        stamps = [m['t'] for m in got]
        assert stamps == sorted(set(stamps)), layout.topic
        for m in got:
            assert list(m) == list(layout.fields)
            assert m['t'] in rows, (layout.topic, m['t'])
            assert [m[f] for f in layout.fields] == list(rows[m['t']]), (layout.topic, m)


def test_a_client_that_never_reads_does_not_stop_the_loop(ros_domain, tmp_path):
    env = rosgraph.ros_env(ros_domain)
    # every message is sent (a high rate), to a client whose receive buffer is tiny: a
    # 20 s run at dt = 5 ms is 4000 steps of 7 topics (the viewer sent 25600 messages).
    # The socket buffers (the sender's grows to 4 MB, net.ipv4.tcp_wmem) and the
    # server's queue for the client (1024 messages) held 19300-20700 of them: a 30 s run
    # at 10 ms (19400 sent) had about a hundred dropped, and now and then none
    sp, port = _start_viewer(env, tmp_path / 'viewer', '-p', 'max_rate_hz:=1000.0')
    results = []
    run = threading.Thread(target=lambda: results.append(graph_util.run_loop(
        ros_domain, tmp_path, 'stalled', '--duration', '20', '--dt', '0.005',
        '--timing', 'lockstep')))
    try:
        client = foxglove_client.FoxgloveClient('127.0.0.1', port, rcvbuf=4096)
        reader = _Reader(client)
        reader.start()
        run.start()
        # the channels are advertised with the run's first messages: subscribe them all,
        # then stop reading while the run goes on
        deadline = time.monotonic() + 60
        while (time.monotonic() < deadline and reader.is_alive()
               and len(client.subscriptions) < len(topics.LAYOUTS) + 1):
            time.sleep(0.01)
        reader.stop.set()
        reader.join(10)
        subscribed = len(client.subscriptions)
        run.join(300)
        alive = sp.proc.poll() is None
        # read again: what the server kept for the client arrives, the rest was dropped
        while True:
            before = len(client.messages)
            client.poll(2.0)
            if len(client.messages) == before:
                break
        received = len(client.messages)
        client.close()
    finally:
        rc = sp.stop()
        sp.__exit__(None, None, None)
    assert reader.error is None, reader.error
    assert subscribed == len(topics.LAYOUTS) + 1, subscribed    # and the change log
    assert results, 'run_loop.sh did not finish'
    res = results[0]
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    m = graph_util.metrics(tmp_path / 'stalled')
    assert m['samples'] == 4000
    assert m['messages_recorded'] == m['messages_expected']
    err = sp.err_path.read_text()
    assert alive and rc == 0, err[-3000:]
    # the viewer handed the server (nearly) every message; the stalled client got fewer
    counts = re.search(r'offered/refused/sent: (.*)', err).group(1)
    sent = sum(int(c.split('/')[-1]) for c in counts.split(', '))
    assert received < sent, (received, sent)


def test_non_finite_values_are_never_forwarded(ros_domain, tmp_path):
    from ndsmc import messages
    env = rosgraph.ros_env(ros_domain)
    sp, port = _start_viewer(env, tmp_path / 'viewer', '-p', 'max_rate_hz:=1000.0',
                             '-p', f"topics:=['{topics.STATE.topic}']")
    listener = graph_util.Listener(ros_domain, 'nan_publisher', topics=[])
    try:
        client = foxglove_client.FoxgloveClient('127.0.0.1', port)
        reader = _Reader(client)
        reader.start()
        pub = listener.publisher(topics.STATE.topic)
        sent = []
        for k in range(400):        # until matched, then 400 messages, one in 2 not finite
            data = [k * 0.01, math.nan if k % 4 == 1 else float(k),
                    -math.inf if k % 4 == 3 else 1.0]
            pub.publish(messages.to_msg(topics.STATE, data))
            if k % 2 == 0:
                sent.append(data)
            listener.spin_for(0.01)
            if k == 0:
                listener.spin_for(5.0, until=lambda: pub.get_subscription_count() > 0)
        listener.spin_for(1.0)
        reader.stop.set()
        reader.join(10)
        client.close()
    finally:
        listener.close()
        rc = sp.stop()
        sp.__exit__(None, None, None)
    assert rc == 0, sp.err_path.read_text()[-3000:]
    got = [m for _, _, m in client.messages]
    assert len(got) >= 50, len(got)
    good = {d[0]: d for d in sent}
    for m in got:
        assert all(math.isfinite(v) for v in m.values()), m
        assert [m['t'], m['x1'], m['x2']] == good[m['t']], m
    assert 'non-finite value' in sp.err_path.read_text()


def test_sigterm_stops_the_viewer_with_status_0_while_a_client_is_connected(ros_domain,
                                                                             tmp_path):
    env = rosgraph.ros_env(ros_domain)
    sp, port = _start_viewer(env, tmp_path / 'viewer')
    try:
        client = foxglove_client.FoxgloveClient('127.0.0.1', port)
        client.poll(0.5)
        assert client.server_info is not None and client.server_info['op'] == 'serverInfo'
        sp.proc.send_signal(signal.SIGTERM)
        rc = sp.wait(20)
        client.sock.close()
    finally:
        sp.stop()
        sp.__exit__(None, None, None)
    err = sp.err_path.read_text()
    assert rc == 0, err[-3000:]
    assert 'stopped; offered/refused/sent' in err, err[-3000:]


def test_a_bad_setting_ends_the_viewer_with_status_2_naming_it(ros_domain, tmp_path):
    env = rosgraph.ros_env(ros_domain)
    cmd = graph_util.node_cmd('viewer', '-p', 'max_rate_hz:=0.0', params=False)
    with graph_util.Spawned(cmd, env, tmp_path, 'viewer') as sp:
        rc = sp.wait(60)
        err = sp.stderr
    assert rc == 2, err
    assert "'max_rate_hz'" in err and '> 0' in err, err
