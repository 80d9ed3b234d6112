"""The graph over three hosts: plant, observer+controller and recorder apart, on a network.

Three network namespaces stand for three computers, each with one veth interface on a
bridge (in a fourth namespace) that this test creates; only test addresses
(10.231.0.0/24), only in namespaces the test made, and everything is removed at the
end. In each "host" ``scripts/run_loop.sh --nodes ...`` starts its part of the graph
with ``--discovery-range SUBNET``; Fast DDS is held to UDP (FASTDDS_BUILTIN_TRANSPORTS)
so that every message crosses the veth network instead of shared memory. A lockstep
run over the three hosts is the same loop as on one: it converges, equals the offline
simulation, and the recorder's host holds every message.

Where network namespaces cannot be made (not root, no iproute2, a container without
CAP_NET_ADMIN), the test is skipped and says why.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import uuid

import numpy as np
import pytest

import graph_util
import rosgraph

pytestmark = [pytest.mark.graph, pytest.mark.slow]

DURATION = 5.0
SUBNET = '10.231.0'


def _ip(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(['ip', *args], capture_output=True, text=True, timeout=30)


class Hosts:
    """Network namespaces ``hosts[i]`` joined by a bridge; ``close()`` removes them all."""

    def __init__(self, n: int):
        tag = uuid.uuid4().hex[:6]
        self.bridge_ns = f'ndsmc-br-{tag}'
        self.hosts = [f'ndsmc-h{i}-{tag}' for i in range(1, n + 1)]
        self.addrs = [f'{SUBNET}.{i}' for i in range(1, n + 1)]
        self.made = []
        try:
            self._make(tag)
        except Exception:
            self.close()
            raise

    def _run(self, *args: str) -> None:
        res = _ip(*args)
        if res.returncode != 0:
            raise RuntimeError(f'ip {" ".join(args)}: {res.stderr.strip()}')

    def _make(self, tag: str) -> None:
        self._run('netns', 'add', self.bridge_ns)
        self.made.append(self.bridge_ns)
        self._run('-n', self.bridge_ns, 'link', 'add', 'br0', 'type', 'bridge',
                  'mcast_snooping', '0')
        self._run('-n', self.bridge_ns, 'link', 'set', 'br0', 'up')
        for i, (ns, addr) in enumerate(zip(self.hosts, self.addrs), start=1):
            self._run('netns', 'add', ns)
            self.made.append(ns)
            # the veth pair is made straight inside the two namespaces: nothing is
            # created in the namespace of the machine running the test
            self._run('link', 'add', 'eth0', 'netns', ns, 'type', 'veth',
                      'peer', 'name', f'port{i}', 'netns', self.bridge_ns)
            self._run('-n', self.bridge_ns, 'link', 'set', f'port{i}', 'master', 'br0', 'up')
            self._run('-n', ns, 'addr', 'add', f'{addr}/24', 'dev', 'eth0')
            self._run('-n', ns, 'link', 'set', 'lo', 'up')
            self._run('-n', ns, 'link', 'set', 'eth0', 'up')
            # DDS discovery is multicast; without a default route it needs this one
            self._run('-n', ns, 'route', 'add', '224.0.0.0/4', 'dev', 'eth0')

    def close(self) -> None:
        for ns in reversed(self.made):
            _ip('netns', 'del', ns)
        self.made = []


def _skip_reason():
    if shutil.which('ip') is None:
        return 'iproute2 (ip) is not installed'
    if os.geteuid() != 0:
        return 'network namespaces need root (CAP_NET_ADMIN); this test runs as uid ' \
               f'{os.geteuid()}'
    probe = f'ndsmc-probe-{uuid.uuid4().hex[:6]}'
    res = _ip('netns', 'add', probe)
    if res.returncode != 0:
        return f'cannot make a network namespace here: {res.stderr.strip()}'
    _ip('netns', 'del', probe)
    return None


@pytest.fixture
def hosts():
    reason = _skip_reason()
    if reason:
        print(f'test_graph_hosts skipped: {reason}')
        pytest.skip(reason)
    h = Hosts(3)
    try:
        yield h
    finally:
        h.close()
        left = _ip('netns', 'list').stdout
        assert not any(ns in left for ns in h.hosts + [h.bridge_ns]), left


def test_plant_observer_controller_and_recorder_on_three_hosts(hosts, tmp_path, ros_domain):
    env = rosgraph.ros_env(ros_domain, FASTDDS_BUILTIN_TRANSPORTS='UDPv4')
    env.pop('ROS_STATIC_PEERS', None)
    common = ['--mode', 'dsmc', '--timing', 'lockstep', '--domain-id', str(ros_domain),
              '--discovery-range', 'SUBNET', '--bag', 'hosts', *graph_util.NO_FIGURES]

    def loop(i, nodes, *args):
        cmd = ['ip', 'netns', 'exec', hosts.hosts[i], 'bash', str(graph_util.RUN_LOOP),
               *common, '--nodes', nodes, '--bags-dir', str(tmp_path / f'h{i + 1}'), *args]
        return graph_util.Spawned(cmd, env, tmp_path / 'test_logs', f'h{i + 1}')

    # the hosts without the plant run until told to stop (--duration 0: SIGTERM ends
    # them normally); the plant's host runs the 5 s and ends the loop
    with loop(2, 'recorder', '--duration', '0') as rec, \
            loop(1, 'neural_observer,controller', '--duration', '0') as ctl, \
            loop(0, 'plant_sim', '--duration', str(DURATION)) as plant:
        try:
            rc_plant = plant.wait(240)
        except subprocess.TimeoutExpired:
            rc_plant = None
        out = {name: sp for name, sp in (('plant', plant), ('observer+controller', ctl),
                                         ('recorder', rec))}
        assert rc_plant == 0, {n: (sp.stdout[-2000:], sp.stderr[-2000:]) for n, sp in out.items()}
        rcs = {}
        for name, sp in (('observer+controller', ctl), ('recorder', rec)):
            sp.proc.send_signal(signal.SIGTERM)
            try:
                rcs[name] = sp.wait(120)
            except subprocess.TimeoutExpired:
                rcs[name] = None
        assert rcs == {'observer+controller': 0, 'recorder': 0}, \
            {n: (sp.stdout[-2000:], sp.stderr[-2000:]) for n, sp in out.items()}
        assert 'on this host: plant_sim; discovery SUBNET' in plant.stdout, plant.stdout

    # the bag is on the recorder's host only
    bag = tmp_path / 'h3' / 'hosts'
    assert not (tmp_path / 'h1' / 'hosts').exists() and not (tmp_path / 'h2' / 'hosts').exists()
    m = graph_util.metrics(bag)
    assert m['samples'] == round(DURATION / 0.01), m
    assert m['messages_recorded'] == m['messages_expected'] > 0, m
    assert m['deadline_misses'] == 0, m

    # the same loop as on one machine: step for step the offline simulation
    graph = graph_util.read_signals(bag)
    offline = graph_util.offline_samples('dsmc', tmp_path / 'sim', duration=DURATION)
    assert len(graph['t']) == len(offline['t'])
    for c in ('t', 'x1', 'x2', 'x1hat', 'g1hat', 'u', 'v', 's1', 's2'):
        np.testing.assert_allclose(graph[c], offline[c], rtol=0, atol=1e-9, err_msg=c)
    # and it converges: |y| in the last second well below its start
    t, y = np.asarray(graph['t']), np.abs(np.asarray(graph['x1']))
    assert y[t >= DURATION - 1.0].max() < 0.05 * y[0], (y[0], y[t >= DURATION - 1.0].max())
