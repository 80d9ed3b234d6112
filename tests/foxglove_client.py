"""Minimal WebSocket clients for the tests, on the standard library: Foxglove, DevTools.

Just what the viewer's tests need of RFC 6455 and of ``foxglove.websocket.v1``: the
opening handshake with the subprotocol, text frames (JSON ops: serverInfo, advertise,
subscribe) and binary frames (opcode 1: messageData = subscription id, log time,
payload), pings answered, frames from the client masked. No extensions.
"""

from __future__ import annotations

import base64
import hashlib
import json
import os
import socket
import struct
import time
from typing import Dict, List, Optional, Tuple

SUBPROTOCOL = 'foxglove.sdk.v1'
_GUID = '258EAFA5-E914-47DA-95CA-C5AB0DC85B11'


class WebSocket:
    """One client connection (RFC 6455): the handshake and the frames."""

    def __init__(self, host: str, port: int, timeout: float = 10.0,
                 rcvbuf: Optional[int] = None, path: str = '/',
                 subprotocol: Optional[str] = None):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        if rcvbuf is not None:      # before connecting, so that the TCP window follows it
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf)
        self.sock.settimeout(timeout)
        self.sock.connect((host, port))
        key = base64.b64encode(os.urandom(16)).decode()
        proto = f'Sec-WebSocket-Protocol: {subprotocol}\r\n' if subprotocol else ''
        self.sock.sendall((
            f'GET {path} HTTP/1.1\r\nHost: {host}:{port}\r\nUpgrade: websocket\r\n'
            f'Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\n'
            f'Sec-WebSocket-Version: 13\r\n{proto}\r\n'
        ).encode())
        head = b''
        while b'\r\n\r\n' not in head:
            chunk = self.sock.recv(4096)
            if not chunk:
                raise ConnectionError(f'handshake: connection closed after {head!r}')
            head += chunk
        head, self._buf = head.split(b'\r\n\r\n', 1)
        lines = head.decode('latin-1').split('\r\n')
        if ' 101 ' not in lines[0] + ' ':
            raise ConnectionError(f'handshake refused: {lines[0]}')
        headers = {k.strip().lower(): v.strip()
                   for k, _, v in (line.partition(':') for line in lines[1:])}
        want = base64.b64encode(hashlib.sha1((key + _GUID).encode()).digest()).decode()
        if headers.get('sec-websocket-accept') != want:
            raise ConnectionError('handshake: wrong Sec-WebSocket-Accept')
        self.subprotocol = headers.get('sec-websocket-protocol')

    # --- frames
    def _read_exact(self, n: int) -> bytes:
        while len(self._buf) < n:
            chunk = self.sock.recv(65536)
            if not chunk:
                raise ConnectionError('connection closed')
            self._buf += chunk
        out, self._buf = self._buf[:n], self._buf[n:]
        return out

    def _send_frame(self, opcode: int, payload: bytes) -> None:
        mask = os.urandom(4)
        n = len(payload)
        if n < 126:
            head = struct.pack('!BB', 0x80 | opcode, 0x80 | n)
        elif n < 65536:
            head = struct.pack('!BBH', 0x80 | opcode, 0x80 | 126, n)
        else:
            head = struct.pack('!BBQ', 0x80 | opcode, 0x80 | 127, n)
        masked = bytes(b ^ mask[i % 4] for i, b in enumerate(payload))
        self.sock.sendall(head + mask + masked)

    def _read_frame(self) -> Tuple[int, bytes]:
        """Return the next complete message (opcode, payload); pings are answered."""
        opcode, parts = None, []
        while True:
            b0, b1 = self._read_exact(2)
            n = b1 & 0x7F
            if n == 126:
                n = struct.unpack('!H', self._read_exact(2))[0]
            elif n == 127:
                n = struct.unpack('!Q', self._read_exact(8))[0]
            mask = self._read_exact(4) if b1 & 0x80 else None
            data = self._read_exact(n)
            if mask:
                data = bytes(b ^ mask[i % 4] for i, b in enumerate(data))
            op = b0 & 0x0F
            if op == 0x9:                   # ping
                self._send_frame(0xA, data)
                continue
            if op == 0xA:                   # pong
                continue
            if op == 0x8:
                raise ConnectionError('closed by the server')
            if op != 0x0:
                opcode = op
            parts.append(data)
            if b0 & 0x80:
                return opcode, b''.join(parts)

    def send_json(self, obj: dict) -> None:
        self._send_frame(0x1, json.dumps(obj).encode())

    def close(self) -> None:
        try:
            self._send_frame(0x8, b'')
        except OSError:
            pass
        self.sock.close()


class FoxgloveClient(WebSocket):
    """One connection to a Foxglove WebSocket server."""

    def __init__(self, host: str, port: int, timeout: float = 10.0,
                 rcvbuf: Optional[int] = None):
        super().__init__(host, port, timeout, rcvbuf, subprotocol=SUBPROTOCOL)
        self.server_info: Optional[dict] = None
        #: channel id -> the channel's advertisement (topic, encoding, schemaName, schema)
        self.channels: Dict[int, dict] = {}
        #: subscription id -> channel id
        self.subscriptions: Dict[int, int] = {}
        #: (channel id, log time ns, decoded JSON payload), in arrival order
        self.messages: List[Tuple[int, int, dict]] = []

    def subscribe(self, channel_ids) -> None:
        subs = []
        for cid in channel_ids:
            sid = len(self.subscriptions) + 1
            self.subscriptions[sid] = cid
            subs.append({'id': sid, 'channelId': cid})
        self.send_json({'op': 'subscribe', 'subscriptions': subs})

    def poll(self, seconds: float) -> None:
        """Read and dispatch frames for about ``seconds``."""
        end = time.monotonic() + seconds
        while True:
            left = end - time.monotonic()
            if left <= 0:
                return
            self.sock.settimeout(left)
            try:
                opcode, data = self._read_frame()
            except socket.timeout:
                return
            self._dispatch(opcode, data)

    def _dispatch(self, opcode: int, data: bytes) -> None:
        if opcode == 0x1:
            msg = json.loads(data)
            if msg.get('op') == 'serverInfo':
                self.server_info = msg
            elif msg.get('op') == 'advertise':
                for ch in msg['channels']:
                    self.channels[int(ch['id'])] = ch
            elif msg.get('op') == 'unadvertise':
                for cid in msg['channelIds']:
                    self.channels.pop(int(cid), None)
        elif opcode == 0x2 and data[:1] == b'\x01':     # messageData
            sid, log_ns = struct.unpack_from('<IQ', data, 1)
            cid = self.subscriptions.get(sid)
            if cid is not None:
                self.messages.append((cid, log_ns, json.loads(data[13:])))

    def topic_of(self, cid: int) -> str:
        return self.channels[cid]['topic']



class DevTools(WebSocket):
    """The Chrome DevTools protocol over one target's WebSocket: commands, results."""

    def __init__(self, host: str, port: int, path: str, timeout: float = 30.0):
        super().__init__(host, port, timeout, path=path)
        self._id = 0

    def call(self, method: str, **params) -> dict:
        """Send a command and return its result (events in between are skipped)."""
        self._id += 1
        self.send_json({'id': self._id, 'method': method, 'params': params})
        while True:
            opcode, data = self._read_frame()
            if opcode != 0x1:
                continue
            msg = json.loads(data)
            if msg.get('id') == self._id:
                if 'error' in msg:
                    raise RuntimeError(f'{method}: {msg["error"]}')
                return msg['result']

    def evaluate(self, expression: str):
        """Return the value of a JavaScript expression in the page."""
        res = self.call('Runtime.evaluate', expression=expression, returnByValue=True)
        if 'exceptionDetails' in res:
            raise RuntimeError(f'{expression}: {res["exceptionDetails"]}')
        return res['result'].get('value')
