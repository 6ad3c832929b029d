"""`owmm convert`: real robot recordings (ROS 1 / ROS 2 bags) → episode logs."""

from __future__ import annotations

from pathlib import Path

import typer

from owmm_cli.loading import libraries
from owmm_cli.output import print_report
from owmm_logs.printable import printable

HELP = (
    "Convert a real robot recording into an episode log that `owmm check`, `replay` and `view` take.\n\n"
    "Each step is one head-camera frame with the nearest depth image, the camera info, the tf tree "
    "interpolated at the image stamp and the nearest joint state. A bag that lacks some contract topics "
    "converts what it has and warns; a bag without a camera has nothing to convert (exit 2).\n\n"
    "An owmm log — the MCAP itself, or the ROS 1 bag or rosbag2 directory `rosbags-convert` or "
    "`ros2 bag` made of it — is restored instead: its episode record (/owmm/episode), steps and every "
    "message of the contract's topics at full rate, so that replay scores it as the original "
    "(--steps, --scene-frames, --labels or --map ask for a sampled conversion instead).\n\n"
    "The report lists the topics left out. The output is checked like `owmm check`: exit 1 when it "
    "fails (the file is kept)."
)


def convert_cmd(
    inputs: list[Path] = typer.Argument(..., metavar="INPUT",
                                        help="ROS 1 .bag file(s) of one recording, or a ROS 2 bag directory "
                                             "or .db3 / .mcap file."),
    output: Path = typer.Option(..., "-o", "--output", help="The episode log to write (OUT.mcap)."),
    profile: str = typer.Option("fetch", "--profile", help="Built-in topic map (robot profile)."),
    topic_map: Path | None = typer.Option(None, "--map", metavar="MAP.toml",
                                          help="TOML file overriding the profile's topics and frames."),
    steps: str = typer.Option("auto", "--steps", metavar="SPEC",
                              help="auto | agent | every:SECONDS | times:FILE. Steps from the robot's /owmm/agent/* "
                                   "topics (auto uses them when present, else every:2), keyframes every N "
                                   "seconds, or at the times listed in FILE (seconds from the start of the "
                                   "recording, or bag times with an 'ns' suffix)."),
    scene_frames: str = typer.Option("auto", "--scene-frames", metavar="SPEC",
                                     help="auto | spread:N | every:SECONDS | times:FILE. Scene frames chosen from the "
                                          "tour (auto: the robot's recorded /owmm/scene_frames/* when present, "
                                          "else spread:8, 8 frames spread over the recording)."),
    labels: Path | None = typer.Option(None, "--labels", metavar="FILE",
                                       help="Ground truth per step (action, box, frame index) and the task, "
                                            "from a JSON or TOML sidecar, for `owmm replay` scoring."),
    task: str | None = typer.Option(None, "--task", help="The task instruction (overrides the labels file's)."),
    episode_id: str | None = typer.Option(None, "--episode-id", help="Episode id (default: the input's name)."),
    scene: str | None = typer.Option(None, "--scene", help="Scene name (default: 'real')."),
    depth_tolerance: float = typer.Option(0.05, "--depth-tolerance", metavar="SECONDS",
                                          help="Most time between a frame and its depth image before it "
                                               "counts as a violation."),
    tf_tolerance: float = typer.Option(0.1, "--tf-tolerance", metavar="SECONDS",
                                       help="Most time a frame may lie outside the tf data (extrapolation) "
                                            "before it counts as a violation."),
    strict: bool = typer.Option(False, "--strict",
                                help="Fail (exit 2, nothing written) on any warning: missing topics, "
                                     "tolerance violations, undecodable frames."),
    as_json: bool = typer.Option(False, "--json", help="Print the conversion report as JSON."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Replace OUT.mcap if it exists."),
) -> int:
    """Convert bags into one episode log (see HELP)."""
    with libraries():
        from recorders.rosbag import ConvertOptions, convert

    from owmm_cli.progress import CONVERT, ProgressBar
    with ProgressBar(CONVERT) as bar:
        report = convert(list(inputs), output, ConvertOptions(
            profile=profile, topic_map=topic_map, steps=steps, scene_frames=scene_frames, labels=labels,
            task=task, episode_id=episode_id, scene=scene, depth_tolerance_s=depth_tolerance,
            tf_tolerance_s=tf_tolerance, strict=strict, overwrite=overwrite), progress=bar)
    for w in report.warnings:
        typer.echo(f"owmm: warning: {printable(w)}", err=True)
    print_report(report, as_json)
    if report.check:      # the output was written, but it is not a conforming log
        for v in report.check:
            typer.echo(f"owmm: {printable(str(output))}: check: {printable(v)}", err=True)
        return 1
    return 0
