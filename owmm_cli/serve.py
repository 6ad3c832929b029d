"""`owmm serve`: play episode logs live to Foxglove over its WebSocket protocol."""

from __future__ import annotations

import signal
import sys
from pathlib import Path
from typing import Any

import typer

HELP = "\n\n".join([
    "Play episode logs live to Foxglove (app.foxglove.dev or the desktop app: Open connection → "
    "Foxglove WebSocket → ws://127.0.0.1:8765), with the app's timeline controls: play, pause, speed, seek.",
    "Every channel of the logs is served with its own ros2msg schema, the messages byte for byte as logged, "
    "in log time × --speed. Several logs play one after another. With --replay, a replay run's answers "
    "(/owmm/replay/*) are served beside each log they replayed. Latched topics (the robot description, the "
    "scene frames, /tf_static) are sent again to a client that joins or seeks after them.",
    "Starts paused (press play in the app; --play starts at once) and stays up until Ctrl-C. Listens on "
    "127.0.0.1 only unless --bind says otherwise. Needs the foxglove extra: pip install 'owmm-logs[foxglove]'. "
    "Lay the app out with `owmm layout --foxglove -o owmm.json` (Import layout).",
])


def serve_cmd(
    logs: list[Path] = typer.Argument(..., metavar="LOG...", help="Episode logs (.mcap), played in this order."),
    port: int = typer.Option(8765, "--port", min=0, max=65535, help="WebSocket port (0: any free port, printed)."),
    speed: float = typer.Option(1.0, "--speed", min=0.001, help="Playback speed, × log time (the app may change it)."),
    bind: str = typer.Option("127.0.0.1", "--bind", metavar="ADDRESS",
                             help="The address to listen on (0.0.0.0: every interface)."),
    replay: Path | None = typer.Option(None, "--replay", metavar="RUN_DIR",
                                       help="A run directory of `owmm replay`: serve its answers too."),
    play: bool = typer.Option(False, "--play", help="Start playing at once instead of paused."),
) -> int:
    """`owmm serve` (its help is `HELP`)."""
    from owmm_logs.printable import printable
    from replayers.serve import Player, Timeline

    with Timeline(list(logs), replay) as timeline:
        for w in timeline.warnings:
            typer.echo(f"owmm: warning: {printable(w)}", err=True)
        player = Player(timeline, host=bind, port=port, speed=speed, play=play)

        def stop(*_: Any) -> None:
            player.stop()
        signal.signal(signal.SIGTERM, stop)
        span = (timeline.end - timeline.start) / 1e9
        typer.echo(f"serving {len(logs)} log(s), {len(timeline.channels)} channels, {span:.1f} s at "
                   f"ws://{bind}:{player.port} — {'playing' if play else 'paused: press play'}; Ctrl-C to stop")
        sys.stdout.flush()
        try:
            player.run()
        except KeyboardInterrupt:
            player.stop()
    return 0
