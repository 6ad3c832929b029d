"""`owmm demo`: record one episode and show it."""

from __future__ import annotations

from pathlib import Path

import typer

from owmm_cli.logs import log_info, print_info


def demo_cmd(output: Path = typer.Option(Path("out/demo"), "-o", "--output", help="Folder for the episode log."),
             name: str = typer.Option("demo_episode", help="File name of the log (without .mcap)."),
             seed: int = typer.Option(0, min=0, help="Scene seed: the same seed gives the same file."),
             split: str = typer.Option("test", help="Scene and object split: train or test."),
             synthetic: bool = typer.Option(False, "--synthetic",
                                            help="Write a drawn synthetic episode instead of simulating one."),
             steps: int = typer.Option(8, min=1, help="Steps of a --synthetic episode."),
             rgb_format: str = typer.Option("png", "--rgb-format", metavar="png|jpeg",
                                            help="How camera frames are stored (as for `owmm record`).")) -> int:
    """Record one episode in the PyBullet Fetch simulator with the oracle policy, and
    print its `owmm info`."""
    path = output / f"{name}.mcap"
    if synthetic:
        from recorders.synthetic import SyntheticSpec, write_synthetic_episode
        write_synthetic_episode(path, SyntheticSpec(episode_id=f"{name}-{seed:04d}", seed=seed, steps=steps))
    else:
        from owmm_logs.contract import RGB_FORMATS
        from owmm_logs.errors import OwmmError
        from owmm_logs.vlm import load_model
        from recorders.choices import SPLITS, spoken
        from recorders.pybullet_fetch.agent_loop import record_episode
        if split not in SPLITS:
            raise OwmmError(f"--split must be {spoken(SPLITS)}, not {split!r}")
        if rgb_format not in RGB_FORMATS:
            raise OwmmError(f"--rgb-format must be {spoken(RGB_FORMATS)}, not {rgb_format!r}")
        record_episode(split, seed, load_model("oracle"), path, rgb_format=rgb_format)
    print_info(log_info(path))
    return 0
