"""
A Foxglove WebSocket protocol client for the tests of the live node (``websockets``).

It speaks the protocol as the app does: reads ``serverInfo`` and ``advertise``, subscribes to
every advertised channel, and decodes the binary message frames (opcode 1, uint32
subscription id, uint64 log time, payload). The subprotocol is ``foxglove.sdk.v1``: the
same protocol as ``foxglove.websocket.v1`` under the name the Foxglove SDK (and so
foxglove_bridge 3 and the app) uses since 2025; the SDK refuses the old name.
"""
from __future__ import annotations

import json
import struct
import threading
import time
from typing import Any

from websockets.exceptions import ConnectionClosed
from websockets.sync.client import ClientConnection, connect

SUBPROTOCOLS = ['foxglove.sdk.v1', 'foxglove.websocket.v1']
_MESSAGE_DATA = 0x01
_HEADER = struct.Struct('<BIQ')


def connect_when_up(url: str, timeout: float = 30.0) -> ClientConnection:
    """Connect to ``url``, retrying until the server listens."""
    deadline = time.monotonic() + timeout
    while True:
        try:
            # Entered by hand: the connection outlives this call, its owner closes it.
            return connect(url, subprotocols=SUBPROTOCOLS,  # type: ignore[arg-type]
                           open_timeout=5).__enter__()
        except OSError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.2)


class FoxgloveClient:
    """Subscribe to every advertised channel and keep the messages, on a thread of its own."""

    def __init__(self, url: str) -> None:
        self.ws = connect_when_up(url)
        self.server_info: dict[str, Any] = {}
        self.channels: dict[int, dict[str, Any]] = {}  # id -> advertised channel
        self.messages: dict[str, list[tuple[int, dict[str, Any]]]] = {}  # topic -> (log, msg)
        self._subscriptions: dict[int, int] = {}  # subscription id -> channel id
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        try:
            for frame in self.ws:
                if isinstance(frame, str):
                    self._on_text(json.loads(frame))
                else:
                    self._on_binary(frame)
        except ConnectionClosed:
            pass

    def _on_text(self, message: dict[str, Any]) -> None:
        if message['op'] == 'serverInfo':
            self.server_info = message
        elif message['op'] == 'advertise':
            subscribe = []
            with self._lock:
                for channel in message['channels']:
                    self.channels[channel['id']] = channel
                    sub_id = len(self._subscriptions) + 1
                    self._subscriptions[sub_id] = channel['id']
                    subscribe.append({'id': sub_id, 'channelId': channel['id']})
            self.ws.send(json.dumps({'op': 'subscribe', 'subscriptions': subscribe}))

    def _on_binary(self, frame: bytes) -> None:
        if frame[:1] != bytes([_MESSAGE_DATA]):
            return  # time (opcode 2), playback state and the like
        _, sub_id, log_ns = _HEADER.unpack_from(frame)
        with self._lock:
            topic = self.channels[self._subscriptions[sub_id]]['topic']
            self.messages.setdefault(topic, []).append(
                (log_ns, json.loads(frame[_HEADER.size:])))

    def topics(self) -> set[str]:
        """The topics advertised so far."""
        with self._lock:
            return {c['topic'] for c in self.channels.values()}

    def received(self, topic: str) -> list[dict[str, Any]]:
        """The messages received on ``topic`` so far."""
        with self._lock:
            return [m for _, m in self.messages.get(topic, [])]

    def close(self) -> None:
        """Close the connection."""
        self.ws.close()
        self._thread.join(5)
