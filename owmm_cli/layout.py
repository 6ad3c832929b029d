"""`owmm layout`: the viewer layouts that ship with the package, written to a file."""

from __future__ import annotations

from pathlib import Path

import typer

HELP = "\n\n".join([
    "Write a viewer layout for owmm logs to a file.",
    "--foxglove: the Foxglove layout (import it in the app: Layouts → Import from file), arranged like the "
    "`owmm view` Rerun blueprint: the head camera with the model's and the ground-truth boxes, the agent's text in "
    "tabs and the 3D world with the robot (from /robot_description), the targets and the scene-frame frusta on "
    "top; the scene frames, the depth image and joint positions below. Works with logs opened as files and with "
    "`owmm serve`.",
])


def layout_cmd(
    foxglove: bool = typer.Option(False, "--foxglove", help="The Foxglove layout (the only kind so far)."),
    output: Path = typer.Option(..., "-o", "--output", metavar="FILE", help="Where to write the layout (.json)."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Replace FILE if it exists."),
) -> int:
    """`owmm layout` (its help is `HELP`)."""
    from owmm_logs.errors import OwmmError
    from owmm_logs.files import atomic_output, refuse_output
    from replayers.serve.layout import shipped_layout

    if not foxglove:
        raise OwmmError("say which layout: --foxglove")
    refuse_output(output, overwrite=overwrite, what="layout")
    with atomic_output(output, overwrite=overwrite) as tmp:
        tmp.write_text(shipped_layout(), encoding="utf-8")
    typer.echo(f"{output}: Foxglove layout (import it in the app: Layouts → Import from file)")
    return 0
