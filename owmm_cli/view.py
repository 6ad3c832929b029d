"""`owmm view`: an episode (and a replay of it) in Rerun, step by step."""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

import typer

from owmm_cli.loading import libraries
from owmm_logs.printable import printable

if TYPE_CHECKING:   # replayers.view (and rerun) load only when the command runs
    from replayers.view import Sink, ViewOptions, ViewReport


HELP = "\n\n".join([
    "Look at an episode in Rerun: what the robot saw, what the model said, what happened.",
    "On the timelines `step` and `sim_time`: the head camera with the action's box and back-projected target "
    "(with --replay, the replayed model's box too, labelled with its model id), the depth image, the scene frames "
    "with their frustums (the retrieved one highlighted), the 3D world (the Fetch robot posed from joint states and "
    "tf, its trajectory so far, the planned base path and arm trajectory, the targets), the prompt, raw answer, "
    "reasoning, summarization and step record, and the model latency and per-step scores.",
    "Default: save LOG.rrd next to the log, with a default layout, a recording id derived from the episode id, and "
    "rerun's footer (`rerun rrd verify` passes; two exports of one log compare equal with `rerun rrd compare`). "
    "Parts a log lacks (e.g. a converted rosbag without agent topics) are skipped with one warning line.",
])


def view_cmd(
    log: Path = typer.Argument(..., help="An episode log (.mcap): recorded, converted from a rosbag, or synthetic."),
    replay: Path | None = typer.Option(
        None, "--replay", metavar="RUN_DIR",
        help="Overlay a replay run (`owmm replay` output): its model's box, target and answer on every step."),
    save: Path | None = typer.Option(
        None, "--save", metavar="OUT.rrd", help="Write the recording here (default: LOG.rrd next to the log)."),
    serve_web: bool = typer.Option(False, "--serve-web", help="Serve a web viewer instead of saving (until Ctrl-C)."),
    web_port: int = typer.Option(9090, "--web-port", min=0, max=65535,
                                 help="With --serve-web: the web viewer's HTTP port (0: any free port, "
                                      "shown in the printed address)."),
    grpc_port: int = typer.Option(9876, "--grpc-port", min=0, max=65535,
                                  help="With --serve-web: the gRPC port the viewer streams the recording from "
                                       "(0: any free port, shown in the printed address)."),
    bind: str = typer.Option("127.0.0.1", "--bind", metavar="ADDRESS",
                             help="With --serve-web: the address both ports listen on (0.0.0.0: every interface)."),
    spawn: bool = typer.Option(False, "--spawn", help="Open a native Rerun viewer instead of saving."),
    urdf: Path | None = typer.Option(
        None, "--urdf", help="Robot model to draw (default: the project's fetch.urdf)."),
    footer: bool = typer.Option(
        True, "--footer", hidden=True,
        help="Kept for older scripts: every saved recording carries rerun's footer."),
) -> int:
    """`owmm view` (its help is `HELP`): pick the sink, export, report."""
    with libraries():
        from replayers.view import (
            FileSink,
            SpawnSink,
            ViewOptions,
            WebSink,
            default_output,
        )
        from replayers.view.errors import ViewError

    if sum((save is not None, serve_web, spawn)) > 1:
        raise ViewError("choose one of --save, --serve-web, --spawn")
    sink: FileSink | SpawnSink | WebSink
    if serve_web:
        sink = WebSink(web_port=web_port, grpc_port=grpc_port, bind=bind)
    elif spawn:
        sink = SpawnSink()
    else:
        sink = FileSink(save if save is not None else default_output(log), inputs=(log,))

    report = _run(log, sink, ViewOptions(replay=replay, urdf=urdf))
    warning = report.warning()
    if warning is not None:
        typer.echo(f"owmm: warning: {printable(warning)}", err=True)
    if isinstance(sink, FileSink):
        typer.echo(f"{sink.path}: {report.steps} steps, recording {report.recording_id!r}")
        return 0
    if isinstance(sink, WebSink):
        typer.echo(f"serving {report.recording_id!r} at {sink.url} — Ctrl-C to stop")
        try:
            while True:
                time.sleep(3600)
        except KeyboardInterrupt:
            return 0
        finally:
            sink.stop()
    typer.echo(f"sent {report.steps} steps of {report.recording_id!r} to the viewer")
    return 0


def _run(log: Path, sink: Sink, options: ViewOptions) -> ViewReport:
    """Export with a progress bar on stderr (shown only on a terminal)."""
    from replayers.view import export

    if not sys.stderr.isatty():       # no bar to draw: do not load rich for it
        return export(log, sink, options)
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeRemainingColumn,
    )

    console = Console(stderr=True)
    with Progress(TextColumn("[bold]view[/bold] {task.description}"), BarColumn(), MofNCompleteColumn(),
                  TimeRemainingColumn(), console=console, transient=True,
                  disable=not console.is_terminal) as progress:
        task = progress.add_task(log.name, total=None)
        return export(log, sink, options,
                      on_step=lambda done, total: progress.update(task, completed=done, total=total))
