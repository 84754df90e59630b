"""
live node: the plant and its estimators on a Foxglove WebSocket server, for the Foxglove app.

Subscribes (raw CDR) to the plant's input, measurement and true state (``plant/...``) and
to each estimator's estimate, prediction, covariance and innovation (parameter
``estimators``, default ``[kalman, observer]``: node names, relative, so ``-r __ns:=/robot``
moves them all, and each topic is remappable), and to ``/diagnostics``. Serves them on
``ws://host:port`` (default ``ws://127.0.0.1:8765``, loopback) with JSON schemas: one
channel per topic under its resolved name, plus each estimator's estimate +- 2 sigma band
and NIS with its gate, and the diagnostics as a table (:mod:`sysid.view.channels`). The
viewer needs no ROS: the Foxglove app connects to the address and loads the layout shipped
in ``share/estimation_nodes/foxglove/estimators.json``.

``live --bag BAG`` (or ``-p bag:=BAG``) serves a recorded bag instead, with the app's play,
pause, speed and seek (``rate`` is the starting speed, ``paused`` starts paused). Message
times sent are log (receive) times: the app's timeline is the recording's.
"""
from __future__ import annotations

import json
import sys
import time
from typing import Any, Sequence

import foxglove
from foxglove.websocket import PlaybackCommand, PlaybackState, PlaybackStatus, ServerListener
from rclpy.node import Node

from estimation_nodes.params import check_overrides, declare_all, params_files_from_args, Spec
from estimation_nodes.qos import DATA_QOS
from estimation_nodes.runner import fail_start, run
from sysid.bag.datatypes import absolute_topic, RawMessage
from sysid.bag.playing import playable
from sysid.bag.reading import read_raw_messages
from sysid.checks import as_positive
from sysid.errors import BagError, ConfigError
from sysid.view.channels import ChannelSpec, EstimatorTopics, LiveView, PlantTopics
from sysid.view.decoding import (
    decode,
    DecodedDiagnostics,
    DecodedJointState,
    DIAGNOSTIC_ARRAY,
    JOINT_STATE,
)
from sysid.view.player import PlayerState, RatedPlayer

__all__ = ['LIVE', 'LiveNode', 'main']

LIVE = (
    Spec('estimators', ['kalman', 'observer'], 'estimator node names whose outputs are '
         'served (relative names: under the node namespace)'),
    Spec('plant', 'plant', 'namespace of the plant topics input, measurement and state '
         '(relative); empty: serve no plant topic'),
    Spec('host', '127.0.0.1', 'address the WebSocket server binds to (loopback by default; '
         '0.0.0.0 serves every interface)'),
    Spec('port', 8765, 'WebSocket port; 0: any free port (logged)', low=0, high=65535),
    Spec('bag', '', 'serve this recorded bag (rosbag2 folder or .mcap file) instead of the '
         'live topics'),
    Spec('rate', 1.0, 'bag: starting playback speed (2.0: twice as fast)', low=0.0),
    Spec('paused', False, 'bag: start paused (play from the app)'),
    Spec('allow_damaged', False, 'bag: play what can be read of a damaged bag (as replay does)'),
)
#: How often the bag player sends the messages that fell due [s].
PLAY_PERIOD_S = 0.01


def _bag_argument(argv: Sequence[str]) -> tuple[str | None, list[str]]:
    """Take ``--bag BAG`` (before any ``--ros-args``) out of the command line."""
    args = list(argv)
    end = args.index('--ros-args') if '--ros-args' in args else len(args)
    for i, arg in enumerate(args[:end]):
        if arg == '--bag':
            if i + 1 >= end:
                raise ConfigError('--bag needs a bag: live --bag BAG')
            return args[i + 1], args[:i] + args[i + 2:]
        if arg.startswith('--bag='):
            return arg.split('=', 1)[1], args[:i] + args[i + 1:]
    return None, args


class LiveNode(Node):
    """Subscribe to the plant and estimators (or play a bag) and serve them over Foxglove."""

    def __init__(self, argv: Sequence[str] = ()) -> None:
        super().__init__('live')
        bag_arg, argv = _bag_argument(argv)
        files = params_files_from_args(argv, self.get_fully_qualified_name())
        self.finished = False
        self.exit_code = 0
        params = declare_all(self, LIVE)
        check_overrides(self, LIVE, files)
        self.view = self._make_view(params)
        self.bag = bag_arg or str(params['bag'] or '')
        self.player: RatedPlayer | None = None
        self._types: dict[str, str] = {}
        self._channels: dict[str, Any] = {}
        if self.bag and not self._load_bag(params):
            return
        self.fox_context = foxglove.Context()
        if not self._start_server(params):
            return
        if self.bag:
            self.create_timer(PLAY_PERIOD_S, self._play)
        else:
            self._subscribe_all()

    def _make_view(self, params: dict[str, Any]) -> LiveView:
        names = params['estimators'] or []
        if not all(isinstance(n, str) and n for n in names):
            raise ConfigError('estimators must list node names, without empty names')
        plant = str(params['plant'] or '')
        resolve = self.resolve_topic_name
        plant_topics = PlantTopics(*(resolve(f'{plant}/{t}') if plant else ''
                                     for t in ('input', 'measurement', 'state')))
        estimators = [EstimatorTopics(n.rsplit('/', 1)[-1], resolve(n), resolve(f'{n}/estimate'),
                                      resolve(f'{n}/prediction'), resolve(f'{n}/covariance'),
                                      resolve(f'{n}/innovation')) for n in dict.fromkeys(names)]
        return LiveView(plant_topics, estimators)

    def _load_bag(self, params: dict[str, Any]) -> bool:
        """Read the bag's served topics into a player; False (and fail) when it cannot."""
        rate = as_positive('rate', params['rate'])
        try:
            messages, info = read_raw_messages(self.bag)
            messages, notes = playable(messages, info, rate, bool(params['allow_damaged']))
        except BagError as err:
            fail_start(self, 'live', str(err))
            return False
        for note in notes:
            self.get_logger().warning(note)
        wanted = set(self.view.topics()) | {'/diagnostics'}
        served = [m for m in messages if absolute_topic(m.topic) in wanted]
        if not served:
            fail_start(self, 'live', f'bag {self.bag} has none of the topics the view serves '
                       f'({", ".join(sorted(wanted))}); remap them or set plant/estimators')
            return False
        self.player = RatedPlayer(served, rate, playing=not params['paused'],
                                  now=time.monotonic())
        return True

    def _start_server(self, params: dict[str, Any]) -> bool:
        capabilities = [foxglove.Capability.Time]
        time_range = None
        if self.player is not None:
            time_range = (self.player.start_ns, self.player.end_ns)
        try:
            self.server = foxglove.start_server(
                name=f'estimation_nodes live {self.get_fully_qualified_name()}',
                host=str(params['host']), port=int(params['port']), context=self.fox_context,
                capabilities=capabilities, playback_time_range=time_range,
                server_listener=_PlaybackListener(self) if self.player else None)
        except Exception as err:  # noqa: BLE001 - the SDK raises RuntimeError for a bind failure
            fail_start(self, 'live', f'cannot serve on {params["host"]}:{params["port"]}: '
                       f'{" ".join(str(err).split())}; choose another host or port')
            return False
        self.get_logger().info(
            f'serving on ws://{params["host"]}:{self.server.port} '
            f'({"bag " + self.bag if self.bag else "topics " + ", ".join(self.view.topics())})')
        return True

    def _subscribe_all(self) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from sensor_msgs.msg import JointState
        for topic in self.view.topics():
            self._subscribe(JointState, JOINT_STATE, topic)
        self._subscribe(DiagnosticArray, DIAGNOSTIC_ARRAY, '/diagnostics')

    def _subscribe(self, cls: Any, msgtype: str, topic: str) -> None:
        def on_message(data: bytes) -> None:
            self.serve(topic, msgtype, data, self.get_clock().now().nanoseconds)
        self.create_subscription(cls, topic, on_message, DATA_QOS, raw=True)

    def serve(self, topic: str, msgtype: str, data: bytes, log_ns: int) -> None:
        """Decode one message and log what the view makes of it; skip what does not decode."""
        decoded = decode(msgtype, data)
        if isinstance(decoded, DecodedJointState):
            pairs = self.view.joint_state(topic, decoded.stamp_ns, decoded.names,
                                          decoded.values)
        elif isinstance(decoded, DecodedDiagnostics):
            pairs = self.view.diagnostics(decoded.stamp_ns, decoded.statuses)
        else:
            return
        for spec, message in pairs:
            self._channel(spec).log(json.dumps(message, allow_nan=False).encode(),
                                    log_time=log_ns)
        self.server.broadcast_time(log_ns)

    def _channel(self, spec: ChannelSpec) -> Any:
        channel = self._channels.get(spec.topic)
        if channel is None:
            schema = foxglove.Schema(name=spec.schema_name, encoding='jsonschema',
                                     data=json.dumps(spec.schema).encode())
            channel = self._channels[spec.topic] = foxglove.Channel(
                spec.topic, schema=schema, message_encoding='json', context=self.fox_context)
        return channel

    def _play(self) -> None:
        assert self.player is not None
        for message in self.player.due(time.monotonic()):
            self._serve_recorded(message)

    def _serve_recorded(self, message: RawMessage) -> None:
        self.serve(absolute_topic(message.topic), message.msgtype, message.data,
                   message.log_time_ns)

    def destroy_node(self) -> None:
        """Stop the server (clients see the connection close), then destroy the node."""
        server = getattr(self, 'server', None)
        if server is not None:
            server.stop()
        super().destroy_node()


class _PlaybackListener(ServerListener):
    """The server's playback requests (play, pause, speed, seek) applied to the bag player."""

    def __init__(self, node: LiveNode) -> None:
        self.node = node

    def on_playback_control_request(self, request: Any) -> PlaybackState:
        player = self.node.player
        assert player is not None
        playing = request.playback_command == PlaybackCommand.Play
        speed = request.playback_speed if request.playback_speed > 0 else None
        state = player.control(time.monotonic(), playing, speed, request.seek_time)
        return _playback_state(state, request.seek_time is not None, request.request_id)


def _playback_state(state: PlayerState, did_seek: bool, request_id: str) -> PlaybackState:
    status = PlaybackStatus.Ended if state.ended else \
        (PlaybackStatus.Playing if state.playing else PlaybackStatus.Paused)
    return PlaybackState(status=status, current_time=state.current_ns,
                         playback_speed=state.rate, did_seek=did_seek, request_id=request_id)


def main(args: Sequence[str] | None = None) -> int:
    """Run the live view until SIGINT/SIGTERM."""
    argv = list(sys.argv if args is None else args)
    try:
        _bag_argument(argv)
    except ConfigError as err:
        print(f'live: error: {err}', file=sys.stderr)
        return 2
    return run('live', LiveNode, argv)


if __name__ == '__main__':
    sys.exit(main())
