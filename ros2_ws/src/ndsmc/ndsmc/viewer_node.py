"""``viewer``: the loop's topics live over the Foxglove WebSocket protocol.

Started with a run (``run_loop.sh --view``) or beside one (``ros2 run ndsmc viewer``),
never part of it: it subscribes the ndsmc topics (``ndsmc_core.topics``) and serves
each as a JSON channel whose schema names the layout's fields, with the
``foxglove-sdk`` server, on ws://HOST:PORT (docs/viewer.md). The callbacks only keep
the last messages of each topic (``ndsmc_core.liveview.LiveView``); a steady timer
sends one of each topic, of one stamp where they have it, at most ``max_rate_hz``
times a second. Sending only
queues the message in the server, which drops a slow client's oldest messages, so no
client can slow the loop. A message with a non-finite value is refused and counted,
never sent.

The nodes' change logs (``/plant_sim/events``, ``/neural_observer/events``,
``/controller/events``) and the controller's mode (asked of its parameter service at
the start and after each configure of the controller) go out on one more channel,
``/ndsmc/events`` (``ndsmc_core.liveview.marker``), every one.

With ``http_port`` >= 0 it also serves a web page (share/ndsmc/web: the page, its
script and the vendored uPlot) on http://HOST:HTTP_PORT/ that plots y and its
estimate, v, s1 and s2 from the WebSocket (``ndsmc_core.liveview.PageServer``).

Parameters: ``ndsmc_core.params.VIEWER_SPECS`` (host, port, http_port, max_rate_hz,
topics), declared read-only and validated by the core like the recorder's; a bad
value, or a port that cannot be opened, ends the viewer with status 2.
"""

from __future__ import annotations

import pathlib
import time
from typing import Dict, Optional

from ament_index_python.packages import get_package_share_directory
import foxglove
from ndsmc import node_support, params_ros
from ndsmc_core import liveview, params
from rcl_interfaces.msg import ParameterType
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64MultiArray, String

NODE_NAME = params.VIEWER

#: The viewer only wants the newest message; best effort matches every publisher
#: (reliable or not) and never asks a publisher to resend for it.
_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                  reliability=ReliabilityPolicy.BEST_EFFORT,
                  durability=DurabilityPolicy.VOLATILE)
#: The change logs are reliable and transient-local (node_support.EventLog): a viewer
#: started late still gets every event.
_EVENTS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)


class ViewerNode(Node):
    """Serves the ndsmc topics over the Foxglove WebSocket protocol (module docstring)."""

    def __init__(self):
        super().__init__(NODE_NAME)
        st, origin = params_ros.declare_settings(self, NODE_NAME)
        self.settings = st
        self.view = liveview.LiveView(st.max_rate_hz, st.topics)
        self.fg_context = foxglove.Context()
        try:
            self.server = foxglove.start_server(
                name='ndsmc', host=st.host, port=st.port, context=self.fg_context)
        except Exception as exc:  # noqa: BLE001 - the SDK raises its own error types
            raise params_ros.ConfigError(
                f"{origin('port')}: parameters 'host' = '{st.host}', "
                f"'port' = {st.port}: the WebSocket server could not be opened ({exc})"
            ) from None
        self.page: Optional[liveview.PageServer] = None
        if st.http_port >= 0:
            web = pathlib.Path(get_package_share_directory('ndsmc')) / 'web'
            try:
                self.page = liveview.PageServer(st.host, st.http_port, web, self.server.port)
            except OSError as exc:
                self.server.stop()
                raise params_ros.ConfigError(
                    f"{origin('http_port')}: parameter 'http_port' = "
                    f'{st.http_port}: the web page could not be served ({exc})') from None
        self.channels: Dict[str, foxglove.Channel] = {}
        self._warned: set = set()
        self.subs = [
            self.create_subscription(Float64MultiArray, topic,
                                     lambda msg, topic=topic: self._on_msg(topic, msg), _QOS)
            for topic in self.view.topics]
        self.subs += [self.create_subscription(String, topic, self._on_event, _EVENTS_QOS)
                      for topic in liveview.EVENT_TOPICS]
        self.events_channel = foxglove.Channel(liveview.EVENTS_CHANNEL,
                                               schema=liveview.EVENTS_SCHEMA,
                                               context=self.fg_context)
        # the channels of the topics with one layout, before any client connects
        # (liveview.LiveView.announce); the others once their first message says which
        for layout in self.view.announce():
            self.channels[layout.topic] = foxglove.Channel(
                layout.topic, schema=liveview.json_schema(layout), context=self.fg_context)
        # the controller's mode, asked of its parameter service (liveview.mode_wanted)
        self._mode_client = AsyncParameterClient(self, liveview.CONTROLLER)
        self._asked_at: Optional[float] = None      # steady time of the pending ask
        self.timer = self.create_timer(self.view.rate.period, self._flush,
                                       clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(
            f'serving {len(self.view.topics)} topics on ws://{st.host}:{self.server.port} '
            f'(Foxglove WebSocket), at most {st.max_rate_hz:g} messages/s per topic')
        if self.page is not None:
            self.get_logger().info(f'web page on http://{st.host}:{self.page.port}/')

    def _on_msg(self, topic: str, msg: Float64MultiArray) -> None:
        dims = msg.layout.dim
        why = self.view.offer(topic, dims[0].label if dims else '', msg.data)
        if why is not None and topic not in self._warned:
            self._warned.add(topic)
            self.get_logger().warning(f'not served (and not the next ones alike): {why}')

    def _on_event(self, msg: String) -> None:
        why = self.view.offer_event(msg.data)
        if why is not None and 'events' not in self._warned:
            self._warned.add('events')
            self.get_logger().warning(f'change-log message not served (and not the next '
                                      f'ones alike): {why}')

    def _on_mode(self, future) -> None:
        self._asked_at = None
        try:
            values = future.result().values
        except Exception:  # noqa: BLE001 - the controller went away: asked again later
            return
        if values and values[0].type == ParameterType.PARAMETER_STRING:
            self.view.offer_mode(values[0].string_value)

    def _flush(self) -> None:
        now = time.monotonic()
        if (self.view.mode_wanted and (self._asked_at is None or now - self._asked_at > 2.0)
                and self._mode_client.services_are_ready()):
            self._asked_at = now       # an answer that never comes is asked again in 2 s
            self._mode_client.get_parameters(['mode'], callback=self._on_mode)
        for m in self.view.take_events():
            self.events_channel.log(m)
        for item in self.view.take(now):
            topic = item.layout.topic
            if item.new_layout:
                old = self.channels.pop(topic, None)
                if old is not None:
                    old.close()
                self.channels[topic] = foxglove.Channel(
                    topic, schema=liveview.json_schema(item.layout), context=self.fg_context)
            self.channels[topic].log(item.values)

    def close(self) -> None:
        """Stop the servers; log what was offered, refused and sent per topic."""
        if self.page is not None:
            self.page.close()
        self.server.stop()
        counts = ', '.join(f'{t} {self.view.offered[t]}/{self.view.refused[t]}/'
                           f'{self.view.sent[t]}' for t in self.view.topics)
        self.get_logger().info(f'stopped; offered/refused/sent: {counts}')
        v = self.view
        self.get_logger().info(f'change-log messages offered/refused/dropped: '
                               f'{v.events_offered}/{v.events_refused}/{v.events_dropped}')


ViewerNode.node_name = NODE_NAME


def main(args=None):
    node_support.run_node(ViewerNode, args)


if __name__ == '__main__':
    main()
