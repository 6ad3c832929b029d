"""Play a `Timeline` to a live Foxglove WebSocket server (foxglove-sdk), in log time × speed.

The server advertises every channel of the logs with its own ros2msg schema and CDR
encoding, and the messages go out as the logs hold them, byte for byte. It offers the
SDK's playback control: the Foxglove app's timeline plays, pauses, changes the speed and
seeks (a seek starts reading again at that time through the MCAP index). A client that
joins — or seeks — after a latched message (the robot description, the scene frames,
/tf_static, the map) gets it again, as a ROS subscriber of a transient-local topic would.

It starts paused (press play in the app) unless `play` is set, and stays up after the end,
so the timeline can be played again, until it is stopped (Ctrl-C).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from typing import Any

from replayers.serve.errors import ServeError
from replayers.serve.timeline import Message, Timeline

# Outgoing messages buffered per client: a whole step of a large log fits.
BACKLOG = 8192
_TIME_EVERY_NS = 50_000_000        # the server's clock message, at most this often (log time)
_IDLE_S = 0.01
_MAX_WAIT_S = 0.02                 # sleep granularity while waiting for the next message


def _sdk() -> Any:
    try:
        import foxglove
    except ImportError:
        raise ServeError("`owmm serve` needs foxglove-sdk, an optional extra: "
                         "pip install 'owmm-logs[foxglove]'") from None
    return foxglove


class Player:
    """One server playing one timeline. `run()` blocks until `stop()` (or Ctrl-C)."""

    def __init__(self, timeline: Timeline, *, host: str = "127.0.0.1", port: int = 8765, speed: float = 1.0,
                 play: bool = False, name: str = "owmm") -> None:
        if not speed > 0:
            raise ServeError(f"--speed must be positive, not {speed}")
        fg = _sdk()
        from foxglove.websocket import Capability, PlaybackState, PlaybackStatus
        self._State, self._Status = PlaybackState, PlaybackStatus
        self.timeline = timeline
        self._lock = threading.Lock()
        # Held only to add to or take `_joined`, never while calling the SDK: a subscription
        # callback then never waits on the playing thread, whatever the SDK holds meanwhile.
        self._join_lock = threading.Lock()
        self._stopped = threading.Event()
        self._speed = float(speed)
        self._status = PlaybackStatus.Playing if play else PlaybackStatus.Paused
        self._clock = timeline.start                 # playback time while paused / at the anchor
        self._anchor = time.monotonic()
        self._iter: Iterator[Message] = timeline.messages()
        self._next: Message | None = None
        self._seek: int | None = None
        self._joined: set[str] = set()
        self._last_time = -1
        self._sent = timeline.start - 1              # the time of the last message sent
        self._context = fg.Context()
        self._channels = {
            topic: fg.Channel(topic, schema=fg.Schema(name=spec.schema_name, encoding=spec.schema_encoding,
                                                      data=spec.schema),
                              message_encoding=spec.message_encoding, metadata=spec.metadata, context=self._context)
            for topic, spec in sorted(timeline.channels.items())}
        self._by_id = {ch.id(): topic for topic, ch in self._channels.items()}
        try:
            self.server = fg.start_server(
                name=name, host=host, port=port, context=self._context, server_listener=_listener(self),
                capabilities=[Capability.PlaybackControl, Capability.Time],
                playback_time_range=(timeline.start, timeline.end), message_backlog_size=BACKLOG)
        except Exception as e:  # noqa: BLE001 - the SDK raises its own error types for a busy or bad address
            raise ServeError(f"cannot serve on {host}:{port}: {e}") from None

    # --- state (under the lock) ---------------------------------------------------
    def _now(self) -> int:
        """The playback time: frozen while paused, running at `speed` while playing."""
        if self._status != self._Status.Playing:
            return self._clock
        return self._clock + int((time.monotonic() - self._anchor) * self._speed * 1e9)

    def _set_clock(self, t: int) -> None:
        self._clock, self._anchor = t, time.monotonic()

    def state(self, did_seek: bool = False, request_id: str | None = None) -> Any:
        return self._State(status=self._status, current_time=int(self._now()), playback_speed=self._speed,
                           did_seek=did_seek, request_id=request_id)

    def control(self, play: bool, speed: float, seek: int | None, request_id: str | None) -> Any:
        """A client's playback request: seek, speed, play or pause; the new state."""
        with self._lock:
            now = self._now()
            if speed > 0:
                self._speed = float(speed)
            if seek is not None:
                t = min(max(int(seek), self.timeline.start), self.timeline.end)
                self._seek, now = t, t
            elif play and self._status == self._Status.Ended:
                self._seek, now = self.timeline.start, self.timeline.start   # play again from the start
            self._status = self._Status.Playing if play else self._Status.Paused
            self._set_clock(now)
            return self.state(did_seek=seek is not None, request_id=request_id)

    def joined(self, channel_id: int) -> None:
        topic = self._by_id.get(channel_id)
        if topic is not None and self.timeline.channels[topic].latched:
            with self._join_lock:
                self._joined.add(topic)

    # --- the loop -------------------------------------------------------------------
    def _send(self, m: Message) -> None:
        self._channels[m.topic].log(m.data, log_time=m.time)

    def _step(self) -> float:
        """Do what is due; the seconds to sleep before the next call."""
        with self._lock:
            if self._seek is not None:
                t, self._seek = self._seek, None
                self._iter, self._next = self.timeline.messages(t), None
                with self._join_lock:          # the latched messages go out again to everyone
                    self._joined.clear()
                for m in self.timeline.latched_before(t):
                    self._send(m)
                self._sent = t - 1
                self._last_time = -1                 # the clock restarts from the seek, backwards too
            with self._join_lock:
                topics, self._joined = self._joined, set()
            if topics:
                for m in self.timeline.latched_before(self._sent + 1, topics):
                    self._send(m)
            if self._status != self._Status.Playing:
                return _IDLE_S
            if self._next is None:
                self._next = next(self._iter, None)
                if self._next is None:
                    self._status = self._Status.Ended
                    self._set_clock(self.timeline.end)
                    self.server.broadcast_playback_state(self.state())
                    return _IDLE_S
            now = self._now()
            m = self._next
            if m.time > now:
                return min((m.time - now) / self._speed / 1e9, _MAX_WAIT_S)
            self._send(m)
            self._next, self._sent = None, m.time
            if m.time - self._last_time >= _TIME_EVERY_NS:
                self.server.broadcast_time(m.time)
                self._last_time = m.time
            return 0.0

    def run(self) -> None:
        try:
            while not self._stopped.is_set():
                wait = self._step()
                if wait > 0:
                    self._stopped.wait(wait)
        finally:
            self.server.stop()

    def stop(self) -> None:
        self._stopped.set()

    @property
    def port(self) -> int:
        return int(self.server.port)


def _listener(player: Player) -> Any:
    """The SDK's ServerListener (its defaults for what is not played here): playback
    control and subscriptions go to `player`."""
    from foxglove.websocket import PlaybackCommand, ServerListener

    class Listener(ServerListener):
        def on_playback_control_request(self, request: Any) -> Any:
            return player.control(request.playback_command == PlaybackCommand.Play, request.playback_speed,
                                  request.seek_time, request.request_id)

        def on_subscribe(self, client: Any, channel: Any) -> None:
            player.joined(channel.id)

    return Listener()
