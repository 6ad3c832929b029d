"""`owmm replay`: re-run a model against logged episodes, score it, catch regressions."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import typer

from owmm_cli.loading import libraries
from owmm_logs.errors import OwmmError
from owmm_logs.printable import printable


def replay_cmd(
    logs: list[Path] | None = typer.Argument(None, help="Episode logs (.mcap) or folders of them.",
                                                show_default=False),
    dataset: Path | None = typer.Option(None, "--dataset", metavar="DATASET_DIR", help="Score the samples "
                                           "of an `owmm export-sft` dataset instead of logs."),
    model: str = typer.Option(..., "--model", "-m", help="Model spec: oracle, baseline:center, "
                              "baseline:random[?seed=N], baseline:random-frame[?seed=N], baseline:blob, "
                              "baseline:constant?fit=DIR, baseline:history?fit=DIR, openai:BASE_URL[#MODEL], hf:PATH, "
                              "cassette:DIR[?mode=…&model=SPEC]."),
    output: Path = typer.Option(..., "-o", "--output", help="Run folder (RUN_DIR) to write; must be new or "
                                "empty unless --resume."),
    baseline: Path | None = typer.Option(None, "--baseline", help="A finished run folder to compare with; "
                                            "exit 1 on regression."),
    workers: int = typer.Option(1, "--workers", "-j", help="Worker processes, each streaming its own logs."),
    ray: str | None = typer.Option(None, "--ray", metavar="ADDRESS", help="Run on a Ray cluster "
                                      "(ADDRESS, or 'local' to start one here), --workers tasks at a time (a served "
                                      "model's tasks reserve no CPU, so more than one per core); "
                                      "needs owmm-logs\\[ray] and the logs and RUN_DIR at the same paths on "
                                      "every node."),
    max_inflight: int | None = typer.Option(None, "--max-inflight", help="Most model requests in flight "
                                               "at once, over all workers (default: one per worker); "
                                               "fewer than --workers runs fewer workers."),
    resume: bool = typer.Option(False, "--resume", help="Continue an interrupted run in RUN_DIR: finished "
                                "steps are kept, errored ones asked again."),
    strict: bool = typer.Option(False, "--strict", help="Drifted input is an error (the step is not "
                                "replayed, exit 1); an unreadable log stops the run (exit 2)."),
    tolerance: list[str] = typer.Option([], "--tolerance", metavar="NAME=VALUE", help="Override a regression "
                                        "tolerance: decision_making, image_retrieval, grounding.object, "
                                        "grounding.receptacle, grounding.navigation (drops, default 0.01), "
                                        "errors (default 0) or box (step box-centre move, default 50 units)."),
    model_option: list[str] = typer.Option([], "--model-option", metavar="KEY=VALUE", help="Backend option, "
                                           "typed and checked before anything runs; every model: box_format=xywh|"
                                           "xyxy, the convention its answers' boxes are parsed in (default: the "
                                           "dataset's labels', a log's, else xyxy); openai: layout=auto|interleaved|"
                                           "placeholder, max_tokens, seed, connect_timeout_s, read_timeout_s, "
                                           "total_timeout_s, max_response_bytes, retries, backoff_s, max_backoff_s, "
                                           "max_retry_after_s, max_inflight, api_key_env, model; hf: max_new_tokens, "
                                           "device, dtype, name."),
    floor: bool = typer.Option(False, "--floor", help="Also replay the trivial baselines (baseline:center, "
                               "baseline:random, baseline:random-frame, baseline:blob) on the same inputs and "
                               "print their scores beside the model's (RUN_DIR/floor.json, RUN_DIR/floor/, the "
                               "'floor' section of summary.json)."),
    floor_fit: Path | None = typer.Option(None, "--floor-fit", metavar="TRAIN_DATASET", help="With --floor "
                                             "(implied): also the floors fitted on this `owmm export-sft` train "
                                             "set (baseline:constant, baseline:history ?fit=TRAIN_DATASET)."),
    max_consecutive_errors: int = typer.Option(5, "--max-consecutive-errors", min=0, metavar="K",
                                               help="Circuit breaker: end the run after K model errors in a "
                                               "row on a worker, with the reason (0: never); finished steps "
                                               "are kept for --resume."),
    allow_errors: bool = typer.Option(False, "--allow-errors", help="Exit 0 although some steps errored "
                                      "(by default any errored step makes the exit code 1)."),
    progress: bool = typer.Option(True, "--progress/--no-progress", help="Show a progress bar on stderr."),
    as_json: bool = typer.Option(False, "--json", help="Print summary.json instead of the table."),
) -> int:
    """Replay a model against logged episodes and score it with the paper's metrics.

    For every logged step the request is rebuilt from the log and checked against the
    logged input fingerprint (a drifted input is named; the logged prompt is sent
    unless --strict); the model's answer is parsed, back-projected and compared with
    the ground truth and the logged action. RUN_DIR gets steps.jsonl, summary.json,
    report.md, junit.xml, timings.jsonl and replay/EPISODE.mcap (the replay layer
    for `owmm view`). Exit 0, 1 on a regression against --baseline (or drift under
    --strict), or when any step errored (unless --allow-errors) or the circuit breaker
    stopped the run; 2 on bad input.
    """
    from rich.console import Console

    with libraries():
        from replayers.replay import ReplayOptions, parse_tolerances, replay

    from owmm_logs.vlm import parse_model_options

    tolerances, box = parse_tolerances(tolerance)
    opts = ReplayOptions(model=model, run_dir=output, model_options=parse_model_options(model, model_option),
                         baseline=baseline, workers=workers, ray_address=ray, max_inflight=max_inflight,
                         resume=resume, strict=strict, tolerances=tolerances, box_threshold=box,
                         progress=progress, dataset=dataset, max_consecutive_errors=max_consecutive_errors,
                         allow_errors=allow_errors)
    if not logs and dataset is None:
        raise OwmmError("Missing argument 'LOGS...': give episode logs or folders, or --dataset DATASET_DIR")
    floor = floor or floor_fit is not None
    if floor_fit is not None:                   # a bad train set fails before the model runs
        from replayers.replay.floor import check_fit
        check_fit(floor_fit)
    floor_table = None
    from owmm_cli.progress import REPLAY, ProgressBar
    try:
        with ProgressBar(REPLAY, enabled=progress) as bar:
            result = replay(logs or [], opts, progress=bar)
        if floor:
            from replayers.replay.floor import replay_floor
            floor_table = replay_floor(logs or [], opts, result.summary, fit=floor_fit,
                                       regression=result.regression)
    except KeyboardInterrupt:
        typer.echo(f"owmm: interrupted; finished steps are kept in {output} — rerun with --resume "
                   f"to continue", err=True)
        return 130
    if as_json:
        typer.echo(json.dumps(result.summary if floor_table is None else {**result.summary, "floor": floor_table},
                              indent=2, sort_keys=True))
    else:
        from replayers.replay.summary import print_table
        print_table(result.summary, Console(highlight=False, soft_wrap=True,
                                            width=None if sys.stdout.isatty() else 160))
        if result.regression is not None:
            verdict = "REGRESSION" if result.regression["regression"] else "no regression"
            s = result.regression["steps"]
            typer.echo(f"baseline {result.regression['baseline']['run']}: {verdict} "
                       f"({s['changed']} step(s) changed, {s['regressed']} regressed)")
        if floor_table is not None:
            from replayers.replay.floor import print_floor
            print_floor(floor_table, Console(highlight=False, soft_wrap=True,
                                             width=None if sys.stdout.isatty() else 160))
        typer.echo(f"wrote {output}/summary.json, steps.jsonl, report.md, junit.xml"
                   + (", floor.json" if floor_table is not None else ""))
    for line in result.problems + (floor_table["problems"] if floor_table is not None else []):
        typer.echo(f"owmm: {printable(line)}", err=True)
    return result.exit_code
