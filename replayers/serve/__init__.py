"""`owmm serve`: episode logs (and a replay run's answers) played live to Foxglove over
its WebSocket protocol, with the app's timeline controls (play, pause, speed, seek).

`Timeline` lays the logs out and reads them; `Player` serves it (foxglove-sdk, the
`foxglove` extra, imported only when a server starts).
"""

from replayers.serve.errors import ServeError
from replayers.serve.player import Player
from replayers.serve.timeline import GAP_NS, ChannelSpec, Message, Timeline

__all__ = ["GAP_NS", "ChannelSpec", "Message", "Player", "ServeError", "Timeline"]
