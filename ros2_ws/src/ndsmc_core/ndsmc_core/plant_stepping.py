"""plant_sim's stepping decisions, ROS-free: when the plant steps and with which command.

The plant side of the loop: ``ndsmc.plant_sim_node`` and the simulated plant of
``ndsmc_core.simgraph`` hand their messages and the graph to these classes and act on
the answer. The input pipeline of the controller and the observer is
:mod:`ndsmc_core.inputs`.

- :class:`LockstepScheduler` -- lockstep: step k+1 once the command stamped t_k (and
  the ``lockstep_sync`` topics) are in.
- :class:`RealTimeCommands` -- real time: which command is held, and whether it is
  stale.
- :class:`StartGate` -- start-up: is the graph ready for step 0.

Times named ``now`` are steady (monotonic) seconds supplied by the caller; stamps are
the message's ``t`` (element 0, seconds of the plant's clock).
"""

from __future__ import annotations

from collections import deque
from typing import Deque, Dict, FrozenSet, Iterable, List, Optional, Sequence, Set, Tuple

from . import topics

__all__ = ['LockstepScheduler', 'RealTimeCommands', 'StartGate']


class LockstepScheduler:
    """plant_sim lockstep: step k+1 once step k's command and sync messages are in.

    Step k+1 follows once the command stamped t_k and every sync topic's message
    stamped t_k have arrived.

    Parameters
    ----------
    sync_topics : iterable of str
        Topics besides the command that must reach t_k (``lockstep_sync``).
    """

    def __init__(self, sync_topics: Iterable[str] = ()):
        self.sync_topics = tuple(sync_topics)
        self.sync_stamp: Dict[str, float] = {}
        self.pending: Optional[Tuple[float, float, float]] = None
        self.unexpected = 0

    def command(self, stamp: float, v: float, arrival: float, t_k: Optional[float]) -> bool:
        """Offer the command; True if it is the one step k waits for (else counted)."""
        if t_k is None or stamp != t_k:
            self.unexpected += 1
            return False
        self.pending = (stamp, v, arrival)
        return True

    def sync(self, topic: str, stamp: float) -> None:
        """Record that a message of a ``lockstep_sync`` topic stamped ``stamp`` arrived."""
        self.sync_stamp[topic] = stamp

    def ready(self, t_k: float) -> Optional[Tuple[float, float, float]]:
        """``(stamp, v, arrival)`` of step k if everything is in (and take it), else None."""
        if self.pending is None or any(self.sync_stamp.get(tp) != t_k
                                       for tp in self.sync_topics):
            return None
        out, self.pending = self.pending, None
        return out


class RealTimeCommands:
    """plant_sim real time: which command is held, and whether it is stale.

    A command is accepted only if it is stamped with a state stamp the plant published
    (among the last ``history`` ones) and newer than the held one: a far-future or
    replayed stamp can never become the held command.

    Parameters
    ----------
    timeout : float
        A held command older (in stamps) than this is stale [s] (``command_timeout_s``).
    stale_command : {'hold', 'zero'}
        What a stale step applies: the held command or v = 0.
    history : int
        How many published stamps are remembered (bounded memory).
    """

    def __init__(self, timeout: float, stale_command: str = 'hold', history: int = 1000):
        self.timeout = float(timeout)
        self.stale_command = stale_command
        self.held_v: Optional[float] = None
        self.held_stamp = float('nan')
        self._published: Deque[float] = deque(maxlen=int(history))
        self._published_set: Set[float] = set()
        self.arrival: Dict[float, float] = {}
        self.unexpected = 0
        self.unknown_stamp = 0
        self.stale_steps = 0

    def published(self, t: float) -> None:
        """Record that the plant published the state stamped t."""
        if len(self._published) == self._published.maxlen:
            self._published_set.discard(self._published[0])
        self._published.append(t)
        self._published_set.add(t)

    def command(self, stamp: float, v: float, arrival: float) -> bool:
        """Offer a command; True if it is now the held one."""
        if stamp not in self._published_set:
            self.unknown_stamp += 1
            return False
        if self.held_v is not None and stamp <= self.held_stamp:
            self.unexpected += 1
            return False
        self.held_v, self.held_stamp = float(v), stamp
        self.arrival[stamp] = arrival
        return True

    def take_arrival(self, t_prev: float) -> Optional[float]:
        """Take the wall arrival of the command stamped t_prev (None: a deadline miss).

        The arrivals before t_prev are forgotten.
        """
        a = self.arrival.pop(t_prev, None)
        for s in [s for s in self.arrival if s < t_prev]:
            del self.arrival[s]
        return a

    def for_step(self, t_prev: float) -> Tuple[float, bool]:
        """``(v, stale)`` to apply from t_prev: the held command, or by the stale rule."""
        v = self.held_v
        stale = v is None or t_prev - self.held_stamp > self.timeout + 1e-12
        if stale:
            self.stale_steps += 1
            if v is None or self.stale_command == 'zero':
                v = 0.0
        return v, stale


class StartGate:
    """plant_sim start-up: tell whether the graph is ready for step 0.

    Parameters
    ----------
    wait_for : sequence of str
        Nodes that must subscribe the state topic.
    recorder : str
        A record-everything node that must subscribe every published topic ('' none).
    settle : float
        The graph must be unchanged this long [s].
    state_topic : str
    """

    def __init__(self, wait_for: Sequence[str], recorder: str = '', settle: float = 1.5,
                 state_topic: str = topics.STATE.topic):
        self.wait_for = list(wait_for)
        self.recorder = recorder
        self.settle = float(settle)
        self.state_topic = state_topic
        self._prev = None
        self.since = 0.0

    def evaluate(self, names: FrozenSet[str], endpoints: FrozenSet[Tuple[str, str, str]],
                 own_matches: Dict[str, int], now: float,
                 lifecycle: Optional[Dict[str, str]] = None
                 ) -> Tuple[bool, List[str], List[str]]:
        """Judge one snapshot of the graph.

        Parameters
        ----------
        names : frozenset of str
            Node names in the graph.
        endpoints : frozenset of (topic, 'pub' | 'sub', node name)
        own_matches : dict
            Topic of each own publisher -> its matched subscription count.
        now : float
            Steady time [s].
        lifecycle : dict, optional
            Managed node of ``wait_for`` -> its lifecycle state (``active``,
            ``inactive``, ``unconfigured``, ``unknown`` ...). Such a node is there only
            once it is ``active`` (an operator may configure and activate the nodes in
            any order, run_loop.sh --manual-lifecycle); a node not in it (not managed)
            is judged by the graph alone.

        Returns
        -------
        (ready, missing, unmatched)
            ``ready``: the graph part is ready (the recorder service is asked after);
            ``missing``: what is not there yet; ``unmatched``: own topics whose
            discovered subscribers are not all matched yet.
        """
        states = lifecycle or {}
        missing = [n if (self.state_topic, 'sub', n) not in endpoints else f'{n} ({states[n]})'
                   for n in self.wait_for
                   if (self.state_topic, 'sub', n) not in endpoints
                   or states.get(n, 'active') != 'active']
        if self.recorder and not missing:
            published = {t for t, k, _n in endpoints if k == 'pub'}
            recorded = {t for t, k, n in endpoints if k == 'sub' and n == self.recorder}
            if published - recorded:
                missing = [f'{self.recorder} on {sorted(published - recorded)}']
        unmatched = [tp for tp, count in own_matches.items()
                     if count < sum(1 for t, k, _n in endpoints if t == tp and k == 'sub')]
        snapshot = (frozenset(names), endpoints)
        if snapshot != self._prev:
            self._prev, self.since = snapshot, now
        ready = not missing and not unmatched and now - self.since >= self.settle
        return ready, missing, unmatched
