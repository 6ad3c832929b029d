"""`owmm record`: simulated episodes with a policy in the loop."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import typer

from owmm_cli.loading import libraries
from recorders.hops import MAX_HOP_M, MIN_HOP_M

if TYPE_CHECKING:   # rich loads when a table is printed
    from rich.console import Console


def print_episodic(table: dict, console: Console) -> None:
    from rich.table import Table

    from recorders.record import table_rows
    t = Table(title=f"episodic metrics · {table['policy']} · {table['split']} · "
                    f"{table['rates']['episodes']} episodes", show_edge=False)
    t.add_column("metric")
    t.add_column("strict", justify="right")
    t.add_column("lenient", justify="right")
    for row in table_rows(table):
        t.add_row(*row)
    console.print(t)
    for e in table["episodes"]:
        if e["outcome"] != "success":
            console.print(f"  {e['episode_id']}: {e['outcome']} — {e['reason']}")
        if e["check"] != "ok":
            console.print(f"  {e['episode_id']}: owmm check found {len(e['check'])} violation(s)")


def record_cmd(
    policy: str = typer.Option("oracle", "--policy", help="Model spec driving the robot: oracle, "
                               "baseline:center, baseline:random[?seed=N], openai:BASE_URL[#MODEL], hf:PATH, "
                               "cassette:DIR."),
    split: str = typer.Option("test", "--split", help="Scene and object split: train or test."),
    scene_seed: int = typer.Option(0, "--scene-seed", min=0, help="Seed of the first episode's scene."),
    episodes: int = typer.Option(1, "--episodes", min=1, help="Episodes to record (seeds N, N+1, …)."),
    output: Path = typer.Option(..., "-o", "--output", help="Folder for the logs and episodic.json."),
    max_steps: int = typer.Option(30, "--max-steps", min=1, help="Step limit per episode."),
    width: int = typer.Option(512, min=16, max=4096, help="Head-camera width (px)."),
    height: int = typer.Option(512, min=16, max=4096, help="Head-camera height (px)."),
    hfov: float = typer.Option(90.0, min=1.0, max=170.0, help="Head-camera horizontal field of view (degrees)."),
    max_hop: float = typer.Option(MAX_HOP_M, "--max-hop", min=MIN_HOP_M, max=10.0, metavar="METRES",
                                  help="Recorded with each log; the expert's approach no longer depends on it "
                                  "(navigation samples lie 40 ± 3 Habitat frames apart along its trajectory, "
                                  "as the authors')."),
    arm_workspace: bool = typer.Option(False, "--arm-workspace", help="The authors' second image variant: the "
                                       "model sees the arm's reachable points drawn green on its view, and the "
                                       "prompt's paragraph about them (every log records the points anyway)."),
    rgb_format: str = typer.Option("png", "--rgb-format", metavar="png|jpeg", help="How camera frames are "
                                   "stored: png, lossless (the authors' frames), or jpeg at quality 90, as a "
                                   "robot's compressed image topic (textured frames ~8× smaller). The model "
                                   "sees the stored bytes."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Replace logs of the same episodes already in OUTPUT."),
    model_option: list[str] = typer.Option([], "--model-option", metavar="KEY=VALUE", help="Option of the policy's "
                                           "model backend, as for `owmm replay` (e.g. layout=interleaved, "
                                           "max_tokens=512, read_timeout_s=30, retries=1, device=cpu)."),
    workers: int = typer.Option(1, "--workers", min=1, max=256, help="Record episodes in N processes (each loads "
                                "its own model); with --ray, the most episodes in flight (default: the cluster's "
                                "CPUs). Logs are byte-identical whatever N."),
    ray_address: str | None = typer.Option(None, "--ray", metavar="ADDRESS", help="Run the episodes on a Ray "
                                              "cluster: 'local' starts one on this machine, HOST:PORT joins one "
                                              "(needs the 'ray' extra)."),
    resume: bool = typer.Option(False, "--resume", help="Keep the logs in OUTPUT that are complete and valid "
                                "for these options (pass `owmm check`, have their result, were recorded by this "
                                "policy's model with these --model-option values, this camera, hop, renderer "
                                "when named, and a step limit "
                                "that ends them the same) and record the others (a killed run's .partial files "
                                "are redone)."),
    renderer: str = typer.Option("auto", "--renderer", metavar="auto|tiny|egl", help="Head-camera renderer: auto "
                                 "takes EGL (where its plugin loads) on a GPU render device, else TinyRenderer; "
                                 "egl on a CPU is Mesa's software path (less CPU at 512², episodes not yet "
                                 "validated). The pixels differ; the log records which one drew them."),
) -> int:
    """Record simulated episodes: the policy answers each step, our planners execute it,
    and every step is logged. Prints the episodic metrics table (strict and lenient) and
    writes it to OUTPUT/episodic.json. Exit 1 when a log fails `owmm check` or the model
    stopped answering (an episode ends after 3 model errors in a row)."""
    from owmm_logs.contract import RGB_FORMATS
    from owmm_logs.errors import OwmmError
    from owmm_logs.vlm import parse_model_options
    from recorders.choices import RENDERERS, SPLITS, spoken

    options = parse_model_options(policy, model_option)   # a mistyped option fails before the simulator loads
    if split not in SPLITS:
        raise OwmmError(f"--split must be {spoken(SPLITS)}, not {split!r}")
    if output.exists() and not output.is_dir():
        raise OwmmError(f"{output}: exists and is not a folder")
    if rgb_format not in RGB_FORMATS:
        raise OwmmError(f"--rgb-format must be {spoken(RGB_FORMATS)}, not {rgb_format!r}")
    if renderer not in RENDERERS:
        raise OwmmError(f"--renderer must be {spoken(RENDERERS)}, not {renderer!r}")
    with libraries():
        from recorders.record import (  # loads the simulator
            EPISODIC_JSON,
            RecordSpec,
            record_episodes,
        )
    spec = RecordSpec(policy, split, scene_seed, episodes, max_steps, width, height, hfov, max_hop, renderer=renderer,
                      model_options=options, arm_workspace=arm_workspace, rgb_format=rgb_format)
    from owmm_cli.progress import RECORD, ProgressBar
    with ProgressBar(RECORD) as bar:
        table = record_episodes(spec, output, progress=bar, overwrite=overwrite, workers=workers, ray=ray_address,
                                resume=resume)
    from rich.console import Console
    console = Console(highlight=False, width=None if __import__("sys").stdout.isatty() else 120)
    print_episodic(table, console)
    console.print(f"logs and {EPISODIC_JSON} in {output}")
    failed = [e for e in table["episodes"] if e["check"] != "ok" or e["outcome"] == "model_unavailable"]
    return 1 if failed else 0
