"""A minimal Foxglove WebSocket client for tests: foxglove-sdk has no Python client, so this
speaks the protocol with `websockets`. It offers the subprotocol by both its names —
foxglove.websocket.v1 (the published spec) and foxglove.sdk.v1 (what foxglove-sdk ≥ 0.2x
servers select; the same messages) — and not v1.1 (schemas by table instead of inline).

JSON ops used: serverInfo, advertise (server); subscribe (client). Binary: message data
(server, opcode 1: subscription id u32, log time u64, payload), time (server, opcode 2:
timestamp u64), playback control request
(client, opcode 3: command u8 (0 play, 1 pause), speed f32, had_seek u8, seek time u64,
request id length u32 + UTF-8).
"""

from __future__ import annotations

import asyncio
import json
import struct
from dataclasses import dataclass, field
from typing import Any

SUBPROTOCOLS = ["foxglove.websocket.v1", "foxglove.sdk.v1"]
_MESSAGE_DATA = 1
_TIME = 2
_PLAYBACK_CONTROL = 3


@dataclass
class Received:
    server_info: dict[str, Any] = field(default_factory=dict)
    channels: dict[int, dict[str, Any]] = field(default_factory=dict)          # channel id → advertisement
    messages: list[tuple[str, int, bytes]] = field(default_factory=list)      # (topic, log time, payload)
    times: list[int] = field(default_factory=list)                            # the server's clock messages


def playback_request(play: bool, speed: float, seek_ns: int | None = None, request_id: str = "test") -> bytes:
    rid = request_id.encode()
    return (struct.pack("<BBfBQI", _PLAYBACK_CONTROL, 0 if play else 1, speed, seek_ns is not None, seek_ns or 0,
                        len(rid)) + rid)


class Client:
    def __init__(self, ws: Any) -> None:
        self.ws = ws
        self.got = Received()
        self._subs: dict[int, str] = {}

    async def _handle(self, raw: Any) -> None:
        if isinstance(raw, str):
            msg = json.loads(raw)
            if msg.get("op") == "serverInfo":
                self.got.server_info = msg
            elif msg.get("op") == "advertise":
                for ch in msg["channels"]:
                    self.got.channels[int(ch["id"])] = ch
            return
        if raw and raw[0] == _MESSAGE_DATA:
            sub, t = struct.unpack_from("<IQ", raw, 1)
            self.got.messages.append((self._subs[sub], t, bytes(raw[13:])))
        elif raw and raw[0] == _TIME:
            self.got.times.append(struct.unpack_from("<Q", raw, 1)[0])

    async def pump(self, until: Any, timeout: float) -> None:
        """Handle what the server sends until `until(received)` holds (TimeoutError if not)."""
        async def loop() -> None:
            while not until(self.got):
                await self._handle(await self.ws.recv())
        await asyncio.wait_for(loop(), timeout)

    async def subscribe_all(self) -> None:
        subs = [{"id": i, "channelId": cid} for i, cid in enumerate(sorted(self.got.channels))]
        self._subs = {s["id"]: self.got.channels[s["channelId"]]["topic"] for s in subs}
        await self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))

    async def control(self, play: bool, speed: float, seek_ns: int | None = None) -> None:
        await self.ws.send(playback_request(play, speed, seek_ns))
